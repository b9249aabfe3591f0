"""granbounds: effective elastic moduli and micromechanical bounds of granular assemblies.

The pipeline, one module a step: :mod:`cell` (periodic geometry) -> :mod:`assembly` (the data
object and its file) -> :mod:`packing` (generation) and :mod:`exchange` (other formats) ->
:mod:`faces` (polygons on the torus) -> :mod:`network` (the one primal/dual network form) ->
:mod:`moduli` (exact moduli and the paper's bounds), :mod:`bounds` (certified bounds),
:mod:`rotation` and :mod:`dem` (rotating particles, explicit dynamics) -> :mod:`stats`
(group averages, correlations) -> :mod:`sweep` (many runs, local or distributed) ->
:mod:`plot`, :mod:`cli`.  The heavier modules load on first use.
"""

__version__ = "0.1.0"

from .assembly import Assembly, Removal
from .errors import (
    AssemblyError,
    AssemblyFileError,
    BoundChainError,
    FloppyNetworkError,
    GranboundsError,
    SolverError,
    TopologyError,
)
from .faces import Polygons, polygons
from .lattice import (
    cubic_lattice,
    fcc_lattice,
    honeycomb_lattice,
    random_network_3d,
    square_lattice,
    triangular_lattice,
)
from .moduli import ESTIMATES, LOADINGS, Analysis, Estimates, Fields, analyze, solve_fields
from .network import Network, contact_matrices
from .triangulation import periodic_triangulation, random_network

#: public names that load their module on first use (numba kernels, matplotlib, dask)
_LAZY = {
    "generate_packing": "packing",
    "read_assembly": "exchange",
    "write_assembly": "exchange",
    "certified_bounds": "bounds",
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


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'granbounds' has no attribute {name!r}")


__all__ = [
    *_LAZY,
    "Analysis",
    "Assembly",
    "AssemblyError",
    "AssemblyFileError",
    "BoundChainError",
    "ESTIMATES",
    "Estimates",
    "Fields",
    "FloppyNetworkError",
    "GranboundsError",
    "LOADINGS",
    "Network",
    "Polygons",
    "Removal",
    "SolverError",
    "TopologyError",
    "analyze",
    "contact_matrices",
    "cubic_lattice",
    "fcc_lattice",
    "honeycomb_lattice",
    "random_network_3d",
    "periodic_triangulation",
    "polygons",
    "random_network",
    "solve_fields",
    "square_lattice",
    "triangular_lattice",
]
