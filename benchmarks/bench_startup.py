"""Start-up cost of the command line and of ``import granbounds``, and numba's first run.

Measures, each in fresh processes (median of ``--repeat`` rounds, all in this one run; with
``--baseline-src`` the two checkouts alternate run by run), wall time and CPU time (user +
system, all threads; steadier than wall time on a loaded machine):

* ``granbounds --version`` and ``granbounds --help`` (targets: under 0.3 s),
* ``import granbounds`` (target: under 0.5 s), beside the bare interpreter (``python -c pass``),
* ``granbounds analyze FILE`` of a 50,000-particle packing against, in a warm process (imports
  done, one analysis run before), ``analyze(a)`` alone (the issue's baseline; target: within
  1.3x) and ``Assembly.load`` + ``analyze``; also the first ``analyze`` of a fresh process
  after its imports,
* the first run of ``granbounds generate`` (and, with ``--first-run-demo``, of ``granbounds
  demo``) with an empty numba cache (every kernel compiled) against a second run with the
  cache filled.

Byte code: the children cache it in a temporary ``PYTHONPYCACHEPREFIX`` (one untimed round
fills it), as an installed package has its ``.pyc`` files from ``pip install``, also where the
environment sets ``PYTHONDONTWRITEBYTECODE`` (``--no-bytecode`` keeps that setting: then every
run compiles granbounds' own modules from source, about 0.1 s more).

The console script is run as ``python -c "from granbounds.cli import main; main()"``, which
is what the installed ``granbounds`` script does, without a shell wrapper (pyenv shims add
about 0.1 s).  Run from a checkout with ``PYTHONPATH=src python benchmarks/bench_startup.py``;
``--file`` reuses a packing instead of generating one (about 25 s); ``--baseline-src`` times
another checkout in the same run.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

CONSOLE = "import sys; from granbounds.cli import main; sys.exit(main())"
SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")


def wall(cmd, env):
    """(wall, CPU) seconds of running ``cmd`` (a list) once; CPU = user + system."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return elapsed, cpu


def cli(*args):
    return [sys.executable, "-c", CONSOLE, *args]


IN_PROCESS = """
import sys, time
import granbounds as gb
gb.Assembly, gb.analyze
import scipy.sparse.csgraph  # everything analyze imports, before the first clock
def clocks():
    return time.perf_counter(), time.process_time()
def since(t):
    now = clocks()
    return [now[0] - t[0], now[1] - t[1]]
t = clocks(); a = gb.Assembly.load(sys.argv[1]); load1 = since(t)
t = clocks(); gb.analyze(a); first = since(t)
t = clocks(); a = gb.Assembly.load(sys.argv[1]); load2 = since(t)
t = clocks(); gb.analyze(a); warm = since(t)
print(*first, *(l + w for l, w in zip(load2, warm)), *warm)
"""


def in_process_analyze(path, env):
    """(wall, CPU) of ``analyze`` in one fresh process: first call, warm load + analyze and
    warm call alone (after a first one)."""
    out = subprocess.run(
        [sys.executable, "-c", IN_PROCESS, path],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    v = [float(x) for x in out.stdout.split()[-6:]]
    return {
        "analyze, first call in a process": (v[0], v[1]),
        "load + analyze in a warm process": (v[2], v[3]),
        "analyze in a warm process": (v[4], v[5]),
    }


def measurements(path, tmp, args):
    """name -> function(env) -> {name: (wall, CPU)}, each run once per round."""
    gen = cli("generate", "--n", str(args.first_run_n), "--gamma", "4.5", "--seed", "3", "-q")

    def one(name, cmd):
        return lambda env: {name: wall(cmd, env)}

    return [
        one("python -c pass", [sys.executable, "-c", "pass"]),
        one("granbounds --version", cli("--version")),
        one("granbounds --help", cli("--help")),
        one("import granbounds", [sys.executable, "-c", "import granbounds"]),
        one("generate, cache filled", [*gen, "-o", os.path.join(tmp, "w.npz")]),
        *(
            [one("demo, cache filled", cli("demo", "--out", os.path.join(tmp, "demo"), "-q"))]
            if args.first_run_demo
            else []
        ),
        lambda env: in_process_analyze(path, env),
        one("granbounds analyze (new process)", cli("analyze", path, "-q")),
    ]


def child_env(src, tmp, args):
    """Environment of one checkout's children: its sources, an empty numba cache and, unless
    ``--no-bytecode``, a byte-code cache of its own."""
    env = dict(
        os.environ,
        PYTHONPATH=src,
        NUMBA_CACHE_DIR=tempfile.mkdtemp(dir=tmp, prefix="numba-cache-"),
    )
    if not args.no_bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = tempfile.mkdtemp(dir=tmp, prefix="pycache-")
    return env


def measure_all(sources, path, tmp, args):
    """label -> name -> (median wall, median CPU); the checkouts alternate run by run, so
    that a change of load on the machine affects them alike."""
    envs = {label: child_env(src, tmp, args) for label, src in sources.items()}
    times = {label: {} for label in sources}
    # numba's first run: each checkout's empty cache directory forces every kernel to
    # compile (byte code is cached first, so that only numba's compilation differs)
    gen = cli("generate", "--n", str(args.first_run_n), "--gamma", "4.5", "--seed", "3", "-q")
    for label, env in envs.items():
        wall([sys.executable, "-c", "import granbounds.cli.demo, granbounds.cli.analyze"], env)
        times[label]["generate, empty numba cache"] = [
            wall([*gen, "-o", os.path.join(tmp, "cold.npz")], env)
        ]
        if args.first_run_demo:  # a cache of its own: generate's run above filled env's
            fresh = dict(env, NUMBA_CACHE_DIR=tempfile.mkdtemp(dir=tmp, prefix="numba-demo-"))
            cold = cli("demo", "--out", os.path.join(tmp, "demo-cold"), "-q")
            times[label]["demo, empty numba cache"] = [wall(cold, fresh)]
    runs = measurements(path, tmp, args)
    for env in envs.values():  # untimed: byte code, file cache
        for run in runs:
            run(env)
    for _ in range(args.repeat):
        for run in runs:
            for label, env in envs.items():
                for name, value in run(env).items():
                    times[label].setdefault(name, []).append(value)
    return {
        label: {
            name: tuple(statistics.median(x[i] for x in v) for i in range(2))
            for name, v in t.items()
        }
        for label, t in times.items()
    }


TARGETS = {"granbounds --version": 0.3, "granbounds --help": 0.3, "import granbounds": 0.5}
CLI = "granbounds analyze (new process)"


def ratio_lines(t):
    """(text, wall ratio, CPU ratio) of the ratios the issue asks about."""
    pairs = [
        (f"{CLI} / analyze in a warm process (target <= 1.3)", CLI, "analyze in a warm process"),
        (f"{CLI} / load + analyze in a warm process", CLI, "load + analyze in a warm process"),
        (f"{CLI} / first analyze in a process", CLI, "analyze, first call in a process"),
        ("import granbounds / bare interpreter", "import granbounds", "python -c pass"),
        (
            "generate: first run / cached run (numba compilation)",
            "generate, empty numba cache",
            "generate, cache filled",
        ),
        ("demo: first run / cached run", "demo, empty numba cache", "demo, cache filled"),
    ]
    return [
        (text, t[a][0] / t[b][0], t[a][1] / t[b][1]) for text, a, b in pairs if a in t and b in t
    ]


def report(label, t):
    print(f"\n{label}")
    width = max(len(k) for k in t)
    print(f"  {'':<{width}}  {'wall':>8}    {'CPU':>8}")
    for name, (w, c) in t.items():
        target = TARGETS.get(name)
        mark = (
            "" if target is None else f"target < {target:g} s: {'ok' if w < target else 'MISSED'}"
        )
        print(f"  {name:<{width}}  {w:8.3f} s  {c:8.3f} s  {mark}")
    print("  ratios (wall, CPU)")
    for text, rw, rc in ratio_lines(t):
        print(f"    {text}: {rw:.2f}, {rc:.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", help="a packing to analyse (default: generate one)")
    ap.add_argument("--n", type=int, default=50_000, help="particles of the generated packing")
    ap.add_argument("--repeat", type=int, default=5, help="runs per measurement (median)")
    ap.add_argument(
        "--first-run-n", type=int, default=2000, help="particles for the numba first-run test"
    )
    ap.add_argument(
        "--first-run-demo",
        action="store_true",
        help="also time granbounds demo with an empty numba cache and a filled one (slow)",
    )
    ap.add_argument(
        "--no-bytecode",
        action="store_true",
        help="keep the environment's PYTHONDONTWRITEBYTECODE (granbounds compiled every run)",
    )
    ap.add_argument(
        "--baseline-src",
        metavar="DIR",
        help="also measure another checkout's src/ (e.g. of main) in the same run, and print "
        "the ratios baseline / this one",
    )
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="bench_startup_")
    path = args.file
    if path is None:
        path = os.path.join(tmp, f"packing{args.n}.npz")
        print(f"generating {args.n} particles ...", file=sys.stderr)
        subprocess.run(
            cli("generate", "--n", str(args.n), "--gamma", "5", "--seed", "1", "-q", "-o", path),
            check=True,
            stdout=subprocess.DEVNULL,
            env=dict(os.environ, PYTHONPATH=SRC),
        )
    sources = {"this checkout": SRC}
    if args.baseline_src:
        sources = {"baseline": os.path.abspath(args.baseline_src), **sources}
    results = measure_all(sources, path, tmp, args)
    for label, src in sources.items():
        report(f"{label} ({src})", results[label])
    if args.baseline_src:
        print("\nspeed-up baseline / this checkout (wall, CPU)")
        for name, (w, c) in results["this checkout"].items():
            bw, bc = results["baseline"][name]
            print(f"  {name:<40} {bw / w:6.2f}x  {bc / c:6.2f}x")


if __name__ == "__main__":
    main()
