"""Contact-law options of the commands: ``--contact-law`` and its parameters."""

from __future__ import annotations

import math

from . import CommandError


def add_law_arguments(parser, choices, title, law_help):
    """``--contact-law`` (one of ``choices``), ``--young``, ``--poisson``, ``--epsilon``."""
    group = parser.add_argument_group(title)
    group.add_argument("--contact-law", choices=choices, help=law_help)
    group.add_argument("--young", type=float, metavar="E", help="Young's modulus (hertz laws)")
    group.add_argument("--poisson", type=float, metavar="NU", help="Poisson's ratio (hertz laws)")
    group.add_argument(
        "--epsilon", type=float, help="energy scale of the harmonic law (default 1)"
    )
    return group


def check_positive(option, value):
    if not (math.isfinite(value) and value > 0):
        raise CommandError(f"{option} must be a finite number > 0, got {value}")


def check_law_arguments(args, dim, default=None):
    """The law's name and parameters from ``args``, with the one-line complaints.

    Returns
    -------
    str or None, dict
        The law's name (``default`` when ``--contact-law`` is absent) and its parameters.
    """
    name = args.contact_law or default
    if name is None:
        for option in ("young", "poisson", "epsilon"):
            if getattr(args, option) is not None:
                raise CommandError(f"--{option} goes with --contact-law")
        return None, {}
    if name != "harmonic" and args.epsilon is not None:
        raise CommandError(f"--epsilon is a parameter of the harmonic law, not {name}")
    if name in ("harmonic", "linear"):
        for option in ("young", "poisson"):
            if getattr(args, option) is not None:
                raise CommandError(f"--{option} is a parameter of the hertz laws, not {name}")
        if args.epsilon is not None:
            check_positive("--epsilon", args.epsilon)
        return name, ({} if args.epsilon is None else {"epsilon": args.epsilon})
    for option in ("young", "poisson"):
        if getattr(args, option) is None:
            raise CommandError(f"--contact-law {name} needs --young and --poisson")
    check_positive("--young", args.young)
    if not (math.isfinite(args.poisson) and -1.0 < args.poisson < 0.5):
        raise CommandError(f"--poisson must be in (-1, 0.5), got {args.poisson}")
    if name == "hertz-mindlin" and dim != 3:
        raise CommandError(
            "--contact-law hertz-mindlin is a law of spheres: use --dim 3 (or hertz in 2D)"
        )
    return name, {"young": args.young, "poisson": args.poisson}
