"""The ``granbounds`` command line.

Each sub-command lives in its own module of this package with ``add_parser(subparsers)``
and ``run(args) -> int``; this module only dispatches and turns every expected error into
one readable line on standard error and a non-zero exit code.

Start-up is kept short: ``granbounds --help`` and ``--version`` import no sub-command (the
one-line summaries below stand in for them), and ``granbounds COMMAND`` imports only that
command's module, inside the handler that turns Ctrl-C into a quiet exit with status 130.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

from ..errors import GranboundsError

#: sub-command name -> (module in this package, one-line summary for ``granbounds --help``)
COMMANDS = {
    "analyze": (
        "analyze",
        "exact moduli and the uniform and local-adjustment bounds of an assembly",
    ),
    "generate": (
        "generate",
        "generate an isotropic jammed packing of lognormal disks or spheres (.npz)",
    ),
    "demo": ("demo", "generate a 5,000-disk packing, analyse it and draw its force chains"),
    "convert": (
        "convert",
        "convert an assembly between .npz, LAMMPS, YADE, CSV and VTK (.vtu) files",
    ),
    "rotation": (
        "rotation",
        "moduli of rotating particles against the couple stiffness (Fig. 3)",
    ),
    "dem": (
        "dem",
        "moduli of a 2D assembly (disks) from an explicit DEM simulation, vs the exact solve",
    ),
    "sweep": (
        "sweep",
        "moduli and bounds over a grid of coordination numbers and stiffness ratios",
    ),
    "reproduce": ("reproduce", "the paper's whole study (Figs. 5-7, findings) to DIR/report.md"),
}

#: optional dependency (top-level import name) -> the extra of granbounds that installs it
EXTRAS = {
    "dask": "distributed",
    "distributed": "distributed",
    "meshio": "vtk",
    "sksparse": "cholmod",
}

EXIT_USAGE = 2
EXIT_INPUT = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE


class CommandError(GranboundsError):
    """A sub-command's own complaint about its arguments or files (one line)."""


def display_path(path):
    """A file name (or any text) that prints on any terminal: bad bytes as ``\\xNN``.

    Command-line arguments that are not valid in the file-system encoding reach Python as
    lone surrogates (PEP 383); they are shown as the bytes they stand for.
    """
    name = os.fspath(path)
    if isinstance(name, bytes):
        return name.decode("utf-8", "backslashreplace")
    try:
        name.encode("utf-8")
        return name
    except UnicodeEncodeError:
        pass
    try:
        raw = name.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError:  # surrogates that stand for no byte
        return name.encode("utf-8", "backslashreplace").decode("ascii")
    return raw.decode("utf-8", "backslashreplace")


def default_text(value):
    """A default as the help shows it: ``1e-04``, ``10000``, ``0.5`` (``%`` escaped)."""
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return text.replace("%", "%%")


def _help_formatter():
    import argparse

    class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
        """Every option's default in its help, unless the help states it already.

        Options without a value (``None``: "absent" has its meaning in the help) and flags
        are left as written.
        """

        def _get_help_string(self, action):
            text = action.help or ""
            default = action.default
            if (
                "default" in text
                or default is None
                or default is False
                or default is argparse.SUPPRESS
                or not action.option_strings
                or action.nargs == 0  # a flag: its help says what it switches
            ):
                return text
            return f"{text} (default: {default_text(default)})"

    return HelpFormatter


def build_parser(load=None):
    """The argument parser.

    Parameters
    ----------
    load : iterable of str, optional
        Sub-commands whose module is imported and whose full parser is built; the others
        appear with their one-line summary only (enough for ``--help``).  Default: all.
    """
    import argparse
    import importlib

    formatter = _help_formatter()
    parser = argparse.ArgumentParser(
        prog="granbounds",
        description="Effective elastic moduli and micromechanical bounds of bonded granular "
        "assemblies (Kruyt & Rothenburg, IJSS 39, 2002).",
        epilog="'granbounds COMMAND --help' describes a command and its options.",
        formatter_class=formatter,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"granbounds {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add = sub.add_parser

    def add_parser(name, **kwargs):
        kwargs.setdefault("formatter_class", formatter)
        return add(name, **kwargs)

    sub.add_parser = add_parser
    load = set(COMMANDS) if load is None else set(load)
    for name, (module, summary) in COMMANDS.items():
        if name in load:
            try:
                mod = importlib.import_module(f".{module}", __name__)
            except ModuleNotFoundError as exc:
                if exc.name and exc.name.endswith(f"cli.{module}"):
                    continue  # sub-command not installed in this build
                raise
            mod.add_parser(sub)
        else:
            add_parser(name, help=summary, add_help=False)
    return parser


def _command_of(argv):
    """The sub-command named in ``argv`` (the first word that is not an option), or None."""
    for word in argv:
        if not word.startswith("-"):
            return word
        if word == "--":
            break
    return None


def _safe_streams():
    """Standard output and error escape what their encoding cannot hold, never fail on it."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a text file, or detached
            pass


#: glibc ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: blocks from this size up are mapped afresh each time (glibc's largest allowed value on
#: 64-bit systems); free memory at the top of the heap beyond twice that goes back to the OS
MMAP_THRESHOLD = 32 << 20
#: the environment variables through which a user sets these himself (then left alone)
MALLOC_VARIABLES = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_")


def tune_malloc():
    """Let glibc's allocator reuse the memory of freed arrays instead of mapping new pages.

    By default glibc maps every block of 128 KiB and more afresh and returns it to the system
    when freed; it raises that threshold only as such blocks are freed, so a command's first
    analysis pays a page fault for every page of every large temporary array (0.1-0.5 s
    of system time on 50,000 particles, which a second analysis in the same process does not
    pay).  The command line (:func:`main` without ``argv``) runs in a process of its own: it
    sets the threshold at once, as a warm process has it.  Nothing is done off glibc or when
    the user sets ``MALLOC_*_`` variables.

    Returns
    -------
    bool
        Whether the allocator was tuned.
    """
    if not sys.platform.startswith("linux") or any(v in os.environ for v in MALLOC_VARIABLES):
        return False
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return False
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError, ValueError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD)
    )


#: Modules no command uses that a dependency imports anyway: SciPy's array-API layer runs
#: ``from numpy import *``, which imports NumPy's lazy sub-packages ``numpy.f2py`` (the
#: Fortran wrapper generator, and through it charset_normalizer: about 0.2 s of every command
#: that uses SciPy), ``numpy.testing`` (with unittest, importlib.metadata and email: 0.03 s)
#: and ``numpy.polynomial``.  (``numpy.random``, ``numpy.fft`` and ``numpy.ma`` are used on
#: the way, by SciPy's own imports and by ``np.median``: deferring them would gain nothing.)
UNUSED_MODULES = ("numpy.f2py", "numpy.testing", "numpy.polynomial")


def defer_unused_modules():
    """Register :data:`UNUSED_MODULES` as lazy modules: their code runs on first attribute use.

    For the command line's own process only (like :func:`tune_malloc`), before anything
    imports NumPy's users.  A module already imported, or not found, is left alone; one
    that is deferred is also set as the attribute of its package (``numpy.f2py``), so that
    the package's own lazy ``__getattr__`` finds it.  A caller that does use it gets it in
    full: ``importlib.util.LazyLoader`` executes the module on first attribute access.

    Returns
    -------
    list of str
        The modules deferred.
    """
    import importlib
    import importlib.util

    done = []
    for name in UNUSED_MODULES:
        if name in sys.modules:
            continue
        parent, _, leaf = name.rpartition(".")
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is None or spec.loader is None:
            continue
        spec.loader = importlib.util.LazyLoader(spec.loader)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        setattr(importlib.import_module(parent), leaf, module)
        done.append(name)
    return done


def _missing_dependency(exc):
    """The extra that provides the module of a ModuleNotFoundError, or None."""
    root = (exc.name or "").split(".")[0]
    return EXTRAS.get(root)


def install_hint(extra):
    """How to install the optional ``extra``, in the README's words (checkout, then index)."""
    system = "apt-get install libsuitesparse-dev, then " if extra == "cholmod" else ""
    return (
        f"{system}pip install '.[{extra}]' in a checkout of granbounds, or "
        f"pip install 'granbounds[{extra}]' from a package index"
    )


#: extra -> the module it installs that a feature imports
EXTRA_MODULES = {"vtk": "meshio", "distributed": "distributed", "cholmod": "sksparse.cholmod"}


def _importable(module):
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, or broken
        return False


def require_extra(extra, what):
    """Refuse, before any work, a feature whose optional extra is not installed.

    Parameters
    ----------
    extra : str
        A key of :data:`EXTRA_MODULES` (``"vtk"``).
    what : str
        The feature, for the message (``"a .vtu output"``).

    Raises
    ------
    CommandError
        Naming the missing package and how to install it (:func:`install_hint`).
    """
    module = EXTRA_MODULES[extra]
    if not _importable(module):
        raise CommandError(
            f"{what} needs the optional package '{module.split('.')[0]}', which is not "
            f"installed: {install_hint(extra)}"
        )


def _missing_line(prefix, exc):
    return (
        f"{prefix} this needs the optional package '{exc.name}', which is not installed: "
        f"{install_hint(_missing_dependency(exc))}"
    )


class _Interrupts:
    """Whether Ctrl-C (SIGINT) reached :func:`main` (see :func:`watch_interrupts`)."""

    received = False


def _on_interrupt(signum, frame):
    _Interrupts.received = True
    if (
        frame is not None
        and frame.f_code.co_name == "cb"
        and "importlib" in (frame.f_code.co_filename)
    ):
        # importlib's module-lock weakref callback: an exception raised there is "ignored"
        # with a traceback printed and the import goes on; the recorded interrupt is
        # raised by the next check_interrupted() instead
        return
    raise KeyboardInterrupt


def interrupted():
    """Whether Ctrl-C arrived since :func:`main` started."""
    return _Interrupts.received


def check_interrupted():
    """Raise KeyboardInterrupt if Ctrl-C arrived, even if an import swallowed it."""
    if _Interrupts.received:
        raise KeyboardInterrupt


@contextlib.contextmanager
def watch_interrupts():
    """Record every Ctrl-C while the command runs, then restore the previous handler.

    Ctrl-C still raises KeyboardInterrupt, but an extension module's import does not always
    let it through: interrupted during NumPy's first import, the C extension turns it into an
    ImportError (through ``PyCapsule_Import``, with no KeyboardInterrupt in the chain), and
    every later ``import numpy`` fails with "cannot load module more than once per
    process".  With the interrupt recorded, :func:`main` knows that whatever error follows is
    its consequence.  Only Python's default handler is replaced, in the main thread (a
    program that set its own keeps it).
    """
    _Interrupts.received = False
    previous = None
    try:
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            previous = signal.signal(signal.SIGINT, _on_interrupt)
    except (ValueError, OSError):  # no signals here (an embedded interpreter)
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            try:
                signal.signal(signal.SIGINT, previous)
            except (ValueError, OSError):
                pass


def main(argv=None):
    """Run the command line; returns the exit code (130 after Ctrl-C, silently)."""
    try:
        with watch_interrupts():
            return _run_main(argv)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def _run_main(argv):
    try:
        _safe_streams()
        if argv is None and _command_of(sys.argv[1:]) is not None:
            defer_unused_modules()  # a command will import NumPy; --help, --version do not
            check_interrupted()
        return _main(sys.argv[1:] if argv is None else list(argv), own_process=argv is None)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (``| head``): stop quietly, as cat does
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_BROKEN_PIPE
    except ModuleNotFoundError as exc:  # an optional package a command's module imports
        if interrupted():
            return EXIT_INTERRUPTED
        if _missing_dependency(exc) is None:
            raise
        print(_missing_line("granbounds: error:", exc), file=sys.stderr)
        return EXIT_INPUT
    except Exception:
        if interrupted():  # an error Ctrl-C caused (a module interrupted while it loaded)
            return EXIT_INTERRUPTED
        raise


def _main(argv, own_process=False):
    command = _command_of(argv)
    parser = build_parser(load=[command] if command in COMMANDS else ())
    check_interrupted()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    prefix = f"granbounds {args.command}: error:"
    if own_process:  # the command line itself, not main() called from a Python program
        tune_malloc()
    try:
        try:
            code = int(args.run(args) or 0)
            check_interrupted()  # a Ctrl-C an import's callback deferred (_on_interrupt)
            return code
        except Exception:
            if interrupted():  # not "not installed" when Ctrl-C stopped an import
                raise KeyboardInterrupt from None
            raise
    except GranboundsError as exc:
        print(f"{prefix} {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except ModuleNotFoundError as exc:
        if _missing_dependency(exc) is None:
            raise
        print(_missing_line(prefix, exc), file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:
        raise
    except OSError as exc:
        where = f" {display_path(exc.filename)}:" if getattr(exc, "filename", None) else ""
        print(f"{prefix}{where} {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except MemoryError as exc:  # an allocation no estimate foresaw
        detail = f" ({_one_line(exc)})" if str(exc) else ""
        print(f"{prefix} out of memory{detail}", file=sys.stderr)
        return EXIT_INPUT


def _one_line(exc):
    return display_path(" ".join(str(exc).split()))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
