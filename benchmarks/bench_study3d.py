"""How long do the 3D study's parts take, against the 2D ones measured in the same run?

1. one sweep point (packing + ``analyze_point``) in 3D and in 2D at the same N: the ratio;
2. ``reproduce --dim 3 --quick`` end to end (target: well under a minute on 2 cores);
3. the 3D displacement correlation (:func:`granbounds.study.report.displacement_correlation`)
   at a few N, with its pair count;
4. the 3D group averages (:func:`granbounds.analysis.stats.group_averages`, Fig. 6 in 3D) at
   the same N, against the correlation run.

Timings on a shared machine are noisy: the load average is printed; rerun on an idle machine
for numbers to quote.

    python benchmarks/bench_study3d.py            # about a minute
    python benchmarks/bench_study3d.py --n 4000   # the point comparison at another N
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from granbounds.analysis.stats import group_averages
from granbounds.cli import main
from granbounds.study import sweep
from granbounds.study.report import displacement_correlation


def timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def main_(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="particles of the point comparison")
    ap.add_argument("--corr-n", default="1000,4000,12000", help="N of the correlation runs")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    sweep.analyze_point(sweep.make_assembly(200, 5.0), 0.5)  # warm-up: imports, kernels
    sweep.analyze_point(sweep.make_assembly(200, 6.0, dim=3), 0.5)
    a2, tp2 = timed(sweep.make_assembly, args.n, 5.0)
    _, ta2 = timed(sweep.analyze_point, a2, 0.5)
    a3, tp3 = timed(sweep.make_assembly, args.n, 6.0, dim=3)
    _, ta3 = timed(sweep.analyze_point, a3, 0.5)
    print(f"N = {args.n}: packing 2D {tp2:.2f} s, 3D {tp3:.2f} s (3D/2D {tp3 / tp2:.2f})")
    print(f"N = {args.n}: point   2D {ta2:.2f} s, 3D {ta3:.2f} s (3D/2D {ta3 / ta2:.2f})")
    with tempfile.TemporaryDirectory() as out:
        _, tq = timed(main, ["reproduce", "--dim", "3", "--quick", "--quiet", "--out", out + "/q"])
    print(
        f"reproduce --dim 3 --quick: {tq:.1f} s (ratio to one 2D point at N = {args.n}: "
        f"{tq / ta2:.1f})"
    )
    for n in (int(v) for v in args.corr_n.split(",")):
        a = sweep.make_assembly(n, 6.0, dim=3)
        c, tc = timed(displacement_correlation, a, 1.0, 0.5)
        print(f"L_u at N = {n}: {tc:.2f} s, {c['n_pairs']:,} pairs, L_u = {c['L_u']:.2f} R_avg")
        ga, tg = timed(group_averages, a.with_stiffness(kn=1.0, kt=0.5), "G_axial", 12)
        print(
            f"group averages at N = {n}: {tg:.2f} s ({tg / tc:.2f} of the L_u run), "
            f"zeta_n {ga.zeta['exact']['n']:.3f}, xi_n {ga.xi['exact']['n']:.3f}"
        )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main_()
