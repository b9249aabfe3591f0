"""Sub-modules of a package as attributes, imported on first use."""

import importlib


def lazy_submodules(package, names):
    """``__getattr__`` and ``__dir__`` for a package whose sub-modules ``names`` load lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : tuple of str
        Its public sub-modules.
    """

    def __getattr__(name):
        if name in names:
            return importlib.import_module(f".{name}", package)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(names)

    return __getattr__, __dir__
