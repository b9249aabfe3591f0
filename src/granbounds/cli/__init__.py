"""The ``granbounds`` command line.

Each sub-command lives in its own module of this package with ``add_parser(subparsers)``
and ``run(args) -> int``; this module only dispatches and turns every expected error into
one readable line on standard error and a non-zero exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import GranboundsError

#: sub-command name -> module in this package
COMMANDS = {
    "analyze": "analyze",
    "generate": "generate",
    "demo": "demo",
    "convert": "convert",
    "rotation": "rotation",
    "dem": "dem",
    "sweep": "sweep",
    "reproduce": "reproduce",
}

EXIT_USAGE = 2
EXIT_INPUT = 1


class CommandError(GranboundsError):
    """A sub-command's own complaint about its arguments or files (one line)."""


def build_parser():
    parser = argparse.ArgumentParser(
        prog="granbounds",
        description="Effective elastic moduli and micromechanical bounds of bonded granular "
        "assemblies (Kruyt & Rothenburg, IJSS 39, 2002).",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"granbounds {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS.values():
        try:
            mod = importlib.import_module(f".{module}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"cli.{module}"):
                continue  # sub-command not installed in this build
            raise
        mod.add_parser(sub)
    return parser


def main(argv=None):
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.run(args) or 0)
    except GranboundsError as exc:
        print(f"granbounds {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"granbounds {args.command}: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except MemoryError as exc:  # an allocation no estimate foresaw
        detail = f" ({_one_line(exc)})" if str(exc) else ""
        print(f"granbounds {args.command}: error: out of memory{detail}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"granbounds {args.command}: interrupted", file=sys.stderr)
        return 130


def _one_line(exc):
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
