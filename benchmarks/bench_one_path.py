"""The one analysis path against an earlier version of the code, side by side in one run.

Every case runs the real public entry point (``analyze``, ``analyze_3d``,
``analyze_rotating``, ``analyze_rotating_3d``, ``certified_bounds``) on the same input file,
once with this checkout's ``src`` and once with the ``src`` of ``--baseline`` (a git revision,
exported with ``git archive`` into a temporary directory).  Each measurement is a fresh
subprocess (imports and numba's cached kernels loaded by a small warm-up call first); the
two versions alternate round by round so that a drift of the machine hits both, and the
best wall time of all rounds is kept.  The exact moduli of the two versions are compared as
well: a refactoring must not change them.

    python benchmarks/bench_one_path.py                      # against 17a32f1
    python benchmarks/bench_one_path.py --baseline HEAD~3 --rounds 3 --cases analyze_2d

Run it on an idle machine: timings under load are not figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: case -> (input, statement timed; ``a`` is the assembly, ``r`` the result)
CASES = {
    "analyze_2d": ("packing_2d", "r = gb.analyze(a)"),
    "analyze_3d": ("network_3d", "r = gb.analyze_3d(a)"),
    "rotating_2d": ("packing_2d", "r = gb.analyze_rotating(a, kw(a))"),
    "rotating_3d": ("network_3d", "r = gb.analyze_rotating_3d(a, kw(a))"),
    "certified_3d": ("network_3d_large", "r = gb.certified_bounds(a, gap=1e-3, rings=())"),
}

#: input -> statement making ``a`` with this checkout's generators (sizes: --scale)
INPUTS = {
    "packing_2d": "gb.generate_packing(int(50_000 * s), 5.0, seed=1)",
    "network_3d": "gb.random_network_3d(int(10_000 * s), 8.0, seed=1)",
    "network_3d_large": "gb.random_network_3d(int(30_000 * s), 8.0, seed=1)",
}

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore", DeprecationWarning)
import numpy as np
import granbounds as gb
path, statement, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
def kw(a):  # a couple stiffness of order kn R^2: the rotation matters
    return float(np.mean(a.kn) * np.mean(a.r) ** 2)
a = gb.Assembly.load(path)
w = gb.random_network(300, 5.0, seed=1) if a.dim == 2 else gb.random_network_3d(300, seed=1)
exec(statement, {"gb": gb, "kw": kw, "a": w})  # warm-up
best = float("inf")
for _ in range(repeats):
    t = time.perf_counter()
    scope = {"gb": gb, "kw": kw, "a": a}
    exec(statement, scope)
    best = min(best, time.perf_counter() - t)
r = scope["r"]
exact = {}
for name, m in r.moduli.items():
    for key in ("exact_strain", "certified_upper", "certified_lower"):
        value = m.get(key) if isinstance(m, dict) else getattr(m, key, None)
        if value is not None:
            exact[f"{name}.{key}"] = float(value)
print(json.dumps({"seconds": best, "moduli": exact}))
"""


def export(revision, into):
    """The ``src`` tree of git ``revision`` under ``into`` (returned)."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", revision, "src"], capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return Path(into) / "src"


def child(src, path, statement, repeats):
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(Path(src).parent)}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), statement, str(repeats)],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    if proc.returncode:
        sys.exit(f"{statement} with {src} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.splitlines()[-1])


def make_inputs(names, scale, into):
    """The input files, written once with this checkout's generators."""
    paths = {}
    for name in names:
        path = Path(into) / f"{name}.npz"
        code = (
            "import granbounds as gb; s = float(__import__('sys').argv[1]); "
            f"{INPUTS[name]}.save(__import__('sys').argv[2])"
        )
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
        subprocess.run([sys.executable, "-c", code, str(scale), str(path)], check=True, env=env)
        paths[name] = path
    return paths


def largest_difference(a, b):
    """Largest relative difference of the moduli both versions report."""
    keys = a.keys() & b.keys()
    return max((abs(a[k] - b[k]) / max(abs(b[k]), 1e-300) for k in keys), default=float("nan"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="17a32f1", help="git revision to compare against")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds per version")
    ap.add_argument("--repeats", type=int, default=2, help="timed calls per subprocess")
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies every input size")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="granbounds-bench-") as tmp:
        old = export(args.baseline, Path(tmp, "baseline").mkdir() or Path(tmp, "baseline"))
        new = ROOT / "src"
        paths = make_inputs({CASES[c][0] for c in args.cases}, args.scale, tmp)
        print(
            f"{'case':<14} {'baseline s':>10} {'this s':>8} {'this/base':>9} "
            f"{'moduli rel diff':>16}"
            f"   (baseline {args.baseline}, best of {args.rounds} x {args.repeats})"
        )
        for case in args.cases:
            source, statement = CASES[case]
            runs = {"old": [], "new": []}
            for _ in range(args.rounds):
                for key, src in (("old", old), ("new", new)):
                    runs[key].append(child(src, paths[source], statement, args.repeats))
            t_old = min(r["seconds"] for r in runs["old"])
            t_new = min(r["seconds"] for r in runs["new"])
            diff = largest_difference(runs["new"][-1]["moduli"], runs["old"][-1]["moduli"])
            print(f"{case:<14} {t_old:>10.3f} {t_new:>8.3f} {t_new / t_old:>9.2f} {diff:>16.1e}")


if __name__ == "__main__":
    main()
