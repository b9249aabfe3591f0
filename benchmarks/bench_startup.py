"""Start-up cost of the command line and of ``import granbounds``, and numba's first run.

Measures, each in fresh processes (median of ``--repeat`` rounds, all in this one run; with
``--baseline-src`` the two checkouts alternate run by run):

* ``granbounds --version`` and ``granbounds --help`` (targets: under 0.3 s),
* ``import granbounds`` (target: under 0.5 s), beside the bare interpreter (``python -c pass``),
* ``granbounds analyze FILE`` of a 50,000-particle packing against ``analyze`` of the same
  file inside a warm process (target: within 1.3x),
* the first run of ``granbounds generate`` with an empty numba cache (every kernel compiled)
  against a second run with the cache filled.

The console script is run as ``python -c "from granbounds.cli import main; main()"``, which
is what the installed ``granbounds`` script does, without a shell wrapper (pyenv shims add
about 0.1 s).  Run from a checkout with ``PYTHONPATH=src python benchmarks/bench_startup.py``;
``--file`` reuses a packing instead of generating one (about 25 s); ``--baseline-src`` times
another checkout in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

CONSOLE = "import sys; from granbounds.cli import main; sys.exit(main())"
SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")


def wall(cmd, env):
    """Wall time in seconds of running ``cmd`` (a list) once."""
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def cli(*args):
    return [sys.executable, "-c", CONSOLE, *args]


def in_process_analyze(path, env):
    """Time of ``analyze(Assembly.load(path))`` in a warm process (after one run)."""
    code = (
        "import sys, time\n"
        "import granbounds as gb\n"
        "gb.analyze(gb.Assembly.load(sys.argv[1]))\n"
        "t = time.perf_counter()\n"
        "gb.analyze(gb.Assembly.load(sys.argv[1]))\n"
        "print(time.perf_counter() - t)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, path], check=True, capture_output=True, text=True, env=env
    )
    return float(out.stdout.split()[-1])


def measurements(path, tmp, args):
    """name -> function(env) -> seconds, each run once per round."""
    gen = cli("generate", "--n", str(args.first_run_n), "--gamma", "4.5", "--seed", "3", "-q")
    return {
        "python -c pass": lambda env: wall([sys.executable, "-c", "pass"], env),
        "granbounds --version": lambda env: wall(cli("--version"), env),
        "granbounds --help": lambda env: wall(cli("--help"), env),
        "import granbounds": lambda env: wall([sys.executable, "-c", "import granbounds"], env),
        "generate, cache filled": lambda env: wall([*gen, "-o", os.path.join(tmp, "w.npz")], env),
        "analyze in a warm process": lambda env: in_process_analyze(path, env),
        "granbounds analyze (new process)": lambda env: wall(cli("analyze", path), env),
    }


def measure_all(sources, path, tmp, args):
    """label -> name -> median seconds; the checkouts alternate run by run, so that a change
    of load on the machine affects them alike."""
    envs = {}
    times = {label: {} for label in sources}
    for label, src in sources.items():
        cache = tempfile.mkdtemp(dir=tmp, prefix="numba-cache-")
        envs[label] = dict(os.environ, PYTHONPATH=src, NUMBA_CACHE_DIR=cache)
    # numba's first run: each checkout's empty cache directory forces every kernel to compile
    gen = cli("generate", "--n", str(args.first_run_n), "--gamma", "4.5", "--seed", "3", "-q")
    for label, env in envs.items():
        cold = wall([*gen, "-o", os.path.join(tmp, "cold.npz")], env)
        times[label]["generate, empty numba cache"] = [cold]
    for _ in range(args.repeat):
        for name, run in measurements(path, tmp, args).items():
            for label, env in envs.items():
                times[label].setdefault(name, []).append(run(env))
    return {
        label: {name: statistics.median(v) for name, v in t.items()} for label, t in times.items()
    }


TARGETS = {"granbounds --version": 0.3, "granbounds --help": 0.3, "import granbounds": 0.5}


def report(label, t):
    print(f"\n{label}")
    width = max(len(k) for k in t)
    for name, v in t.items():
        target = TARGETS.get(name)
        mark = (
            "" if target is None else f"target < {target:g} s: {'ok' if v < target else 'MISSED'}"
        )
        print(f"  {name:<{width}}  {v:8.3f} s  {mark}")
    ratio = t["granbounds analyze (new process)"] / t["analyze in a warm process"]
    print(f"  ratio CLI analyze / in-process analyze: {ratio:.2f} (target <= 1.3)")
    bare = t["import granbounds"] / t["python -c pass"]
    print(f"  ratio import granbounds / bare interpreter: {bare:.2f}")
    first = t["generate, empty numba cache"] / t["generate, cache filled"]
    print(f"  ratio first run / cached run of generate (numba compilation): {first:.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", help="a packing to analyse (default: generate one)")
    ap.add_argument("--n", type=int, default=50_000, help="particles of the generated packing")
    ap.add_argument("--repeat", type=int, default=5, help="runs per measurement (median)")
    ap.add_argument(
        "--first-run-n", type=int, default=2000, help="particles for the numba first-run test"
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
        print("\nspeed-up baseline / this checkout")
        for name in results["this checkout"]:
            print(
                f"  {name:<34} {results['baseline'][name] / results['this checkout'][name]:6.2f}x"
            )


if __name__ == "__main__":
    main()
