"""Exceptions raised by granbounds.

Every error that bad input can cause is one of these, so that callers (and the CLI) can turn
it into one readable line.  They derive from :class:`ValueError` where the cause is a value
the caller supplied.
"""


class GranboundsError(Exception):
    """Base class of every error granbounds raises on purpose."""


class AssemblyError(GranboundsError, ValueError):
    """An assembly (arrays or file) is malformed: wrong shape, dtype, value or index."""


class AssemblyFileError(AssemblyError):
    """A file could not be read or written as an assembly."""


class OutputFileError(GranboundsError, OSError):
    """An output could not be written, or cannot be: the message names the path as given.

    Raised before the work when the output is a directory, lies in a missing or read-only
    directory, or is a socket; and when a write fails (a full disk, a closed pipe).

    Attributes
    ----------
    filename : str
        The output as the caller named it (not a temporary file, not a link's target).
    strerror : str
        What is wrong with it.
    errno : int or None
        The system's error number, where a system call failed.
    """

    def __init__(self, path, reason, errno=None):
        super().__init__(errno, reason, path)

    def __str__(self):
        return f"{self.filename}: {self.strerror}"


class TopologyError(GranboundsError, ValueError):
    """The contact network is not a planar network that spans the periodic cell."""


class FloppyNetworkError(GranboundsError, ValueError):
    """The network has zero-energy (floppy) modes besides the rigid translations.

    Attributes
    ----------
    n_floppy : int
        Number of zero-energy modes found (a lower bound when ``at_least`` is true).
    """

    def __init__(self, message, n_floppy, at_least=False):
        super().__init__(message)
        self.n_floppy = int(n_floppy)
        self.at_least = bool(at_least)


class UnstableError(GranboundsError, ValueError):
    """A prestressed network has negative-energy modes: the packing is mechanically unstable.

    Attributes
    ----------
    n_negative : int
        Negative eigenvalues of the stiffness (Hessian) of the fluctuations.
    """

    def __init__(self, message, n_negative):
        super().__init__(message)
        self.n_negative = int(n_negative)


class UnbalancedError(GranboundsError, ValueError):
    """The contact forces of an assembly are not in equilibrium."""


class PrestressError(GranboundsError, ValueError):
    """Contact forces that the analysis cannot take into account."""


class SolverError(GranboundsError, RuntimeError):
    """A linear solve failed or did not reach its tolerance."""


class MemoryLimitError(GranboundsError, MemoryError):
    """An input asks for more memory than is available (the message gives both)."""


class BoundChainError(GranboundsError, RuntimeError):
    """The bound chain (docs/theory/moduli.rst) was violated (a bug, never bad input)."""


class AssemblyWarning(UserWarning):
    """Something in an input file was dropped or reinterpreted while reading it.

    For example the z coordinates of a 3D file read as a 2D assembly, or a contacts file
    without entries; the CLI prints each one as a ``warning:`` line.
    """
