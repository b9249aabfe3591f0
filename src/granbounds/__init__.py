"""granbounds: effective elastic moduli and micromechanical bounds of granular assemblies.

The pipeline, one module a step: :mod:`cell` (periodic geometry) -> :mod:`assembly` (the data
object and its file) -> :mod:`packing` (generation) and :mod:`exchange` (other formats) ->
:mod:`faces` (polygons on the torus) -> :mod:`network` (the one primal/dual network form) ->
:mod:`moduli` (exact moduli and the paper's bounds), :mod:`bounds` (certified bounds),
:mod:`rotation` and :mod:`dem` (rotating particles, explicit dynamics) -> :mod:`stats`
(group averages, correlations) -> :mod:`sweep` (many runs, local or distributed) ->
:mod:`plot`, :mod:`cli`.

``import granbounds`` loads only the exceptions: every other public name (and every
sub-module) loads its module on first use, so that the command line and scripts that need
one function do not pay for NumPy, SciPy and numba up front.  ``dir(granbounds)`` lists them
all.
"""

__version__ = "0.1.0"

import importlib as _importlib

from .errors import (
    AssemblyError,
    AssemblyFileError,
    BoundChainError,
    FloppyNetworkError,
    GranboundsError,
    MemoryLimitError,
    SolverError,
    TopologyError,
)

#: public name -> the module that defines it, loaded on first use
_LAZY = {
    "Assembly": "assembly",
    "Removal": "assembly",
    "Polygons": "faces",
    "polygons": "faces",
    "honeycomb_lattice": "lattice",
    "square_lattice": "lattice",
    "triangular_lattice": "lattice",
    "random_network_3d": "lattice",
    "cubic_lattice": "lattice",
    "fcc_lattice": "lattice",
    "ESTIMATES": "moduli",
    "LOADINGS": "moduli",
    "Analysis": "moduli",
    "Estimates": "moduli",
    "Fields": "moduli",
    "analyze": "moduli",
    "solve_fields": "moduli",
    "Network": "network",
    "contact_matrices": "network",
    "periodic_triangulation": "triangulation",
    "random_network": "triangulation",
    "generate_packing": "packing",
    "generate_packing3d": "packing3d",
    "read_assembly": "exchange",
    "read_any": "exchange",
    "write_assembly": "exchange",
    "certified_bounds": "bounds",
    "CertifiedBounds": "bounds",
    "analyze_rotating": "rotation",
    "analyze_3d": "moduli3d",
    "analyze_rotating_3d": "rotation3d",
    "EquilibriumProjector": "statics",
    "run_dem": "dem",
    "dem_moduli": "dem",
    "group_averages": "stats",
    "correlations": "stats",
    "finite_size_study": "stats",
    "run_sweep": "sweep",
}

#: sub-modules reachable as attributes (``granbounds.moduli``) without an explicit import
_SUBMODULES = (
    "assembly",
    "bounds",
    "bounds3d",
    "cell",
    "cli",
    "dem",
    "errors",
    "exchange",
    "faces",
    "lattice",
    "moduli",
    "moduli3d",
    "network",
    "packing",
    "packing3d",
    "plot",
    "report",
    "rigidity",
    "rotation",
    "rotation3d",
    "solve",
    "statics",
    "stats",
    "sweep",
    "triangulation",
    "weak",
)


def __getattr__(name):
    if name in _LAZY:
        value = getattr(_importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # later look-ups skip this hook
        return value
    if name in _SUBMODULES:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'granbounds' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_LAZY, *_SUBMODULES} - {"_importlib"})


__all__ = [
    *_LAZY,
    "AssemblyError",
    "AssemblyFileError",
    "BoundChainError",
    "FloppyNetworkError",
    "GranboundsError",
    "MemoryLimitError",
    "SolverError",
    "TopologyError",
]
