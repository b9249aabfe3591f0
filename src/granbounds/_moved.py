"""Deprecated module paths: names that moved, resolved on access with a DeprecationWarning.

A module whose contents moved keeps only ``__getattr__ = moved(__name__, {name: new_module})``:
it imports nothing when loaded, and each old name is looked up in its new module the first
time it is used, with a warning naming the new place.  Kept for one release.
"""

import importlib
import warnings


def moved(module, names):
    """``__getattr__`` and ``__dir__`` for the deprecated ``module`` whose ``names`` (name ->
    new module, relative to the package ``granbounds``) moved."""

    def __getattr__(name):
        if name not in names:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        target = names[name]
        new_name = name
        if ":" in target:
            target, new_name = target.split(":")
        warnings.warn(
            f"{module}.{name} moved to granbounds.{target}.{new_name}; the old path will be "
            "removed in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(f"granbounds.{target}"), new_name)

    def __dir__():
        return sorted(names)

    return __getattr__, __dir__
