"""``granbounds generate``: a jammed lognormal disk packing with a chosen coordination number."""

from __future__ import annotations

import math
import time

from ..planar.packing import DEFAULT_CV, GAMMA_RANGE, generate_packing
from . import CommandError
from ._inputs import check_output_paths
from ._progress import add_quiet_argument, reporter_from_args


def add_parser(sub):
    p = sub.add_parser(
        "generate",
        help="generate an isotropic jammed packing of lognormal disks or spheres (.npz)",
        description="Jam N frictionless lognormal disks in a periodic rectangle (with --dim "
        "3: spheres in a periodic cube) by FIRE energy minimisation just above jamming, "
        "remove the rattlers and bond the network to coordination number GAMMA (bridging "
        "near-contacts of the power triangulation to raise it, unbonding the weakest contacts "
        "to lower it).",
    )
    p.add_argument(
        "--n",
        type=int,
        required=True,
        help="number of disks placed, >= 10 (spheres with --dim 3, >= 20)",
    )
    p.add_argument(
        "--gamma",
        type=float,
        required=True,
        help="coordination number 2M/N, in [3, 6] ([4, 10] with --dim 3)",
    )
    p.add_argument(
        "--cv",
        type=float,
        default=DEFAULT_CV,
        help="coefficient of variation of the lognormal radii",
    )
    p.add_argument(
        "--aspect", type=float, default=1.0, help="cell aspect ratio Lx/Ly (2D; --dim 3: a cube)"
    )
    p.add_argument(
        "--dim",
        type=int,
        default=2,
        help="2: disks in a periodic rectangle; 3: spheres in a periodic cube, --gamma in [4, 10]",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz", help="output file")
    add_quiet_argument(p)
    p.set_defaults(run=run)


def check_packing_arguments(args):
    """The one-line complaints about --n, --gamma and --seed (generate and demo)."""
    dim = getattr(args, "dim", 2)
    if dim not in (2, 3):
        raise CommandError(f"--dim must be 2 or 3, got {dim}")
    n_min, (lo, hi) = 10, GAMMA_RANGE
    if dim == 3:  # the 3D generator (and its numba kernels) loads only for a 3D packing
        from ..spatial.packing3d import GAMMA_RANGE as GAMMA_RANGE_3D
        from ..spatial.packing3d import MIN_N as MIN_N_3D

        n_min, (lo, hi) = MIN_N_3D, GAMMA_RANGE_3D
    if args.n < n_min:
        raise CommandError(f"--n must be >= {n_min}, got {args.n}")
    if not (math.isfinite(args.gamma) and lo <= args.gamma <= hi):
        where = "" if dim == 2 else " in 3D"
        raise CommandError(f"--gamma must be in [{lo:g}, {hi:g}]{where}, got {args.gamma}")
    if args.seed < 0:
        raise CommandError(f"--seed must be >= 0, got {args.seed}")


def check_arguments(args):
    """The one-line complaints about bad generator arguments."""
    check_packing_arguments(args)
    if not (math.isfinite(args.cv) and args.cv >= 0):
        raise CommandError(f"--cv must be >= 0, got {args.cv}")
    if not (math.isfinite(args.aspect) and args.aspect > 0):
        raise CommandError(f"--aspect must be > 0, got {args.aspect}")
    if args.dim == 3 and args.aspect != 1.0:
        raise CommandError(f"--aspect must be 1 with --dim 3 (a cubic cell), got {args.aspect}")


def summary(assembly, seconds=None):
    """One line describing a generated assembly from its ``meta``."""
    m = assembly.meta
    relation = f" (relation {m['eta_relation']:.4f})" if "eta_relation" in m else ""
    line = (
        f"{m['n_particles']} {'spheres' if m.get('dim') == 3 else 'disks'} "
        f"({m['rattlers_removed']} rattlers removed), "
        f"{m['n_contacts']} bonds (+{m['bonds_added']} -{m['bonds_removed']}), "
        f"Gamma {m['coordination_number']:.4f} (target {m['gamma']:g}), "
        f"eta {m['eta']:.4f}{relation}, "
        f"fabric anisotropy {m['fabric_anisotropy']:.4f}, "
        f"p {m['pressure']:.2e}, mean overlap {m['overlap']['mean']:.1e}"
    )
    if seconds is not None:
        line += f", {seconds:.1f} s"
    return line


def run(args):
    check_arguments(args)
    check_output_paths([args.output])
    t0 = time.perf_counter()
    assembly = generate_packing(
        args.n,
        args.gamma,
        cv=args.cv,
        aspect=args.aspect,
        seed=args.seed,
        progress=reporter_from_args(args),
        dim=args.dim,
    )
    assembly.save(args.output)
    print(f"wrote {args.output}: {summary(assembly, time.perf_counter() - t0)}")
    return 0
