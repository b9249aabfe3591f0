"""granbounds: effective elastic moduli and micromechanical bounds of granular assemblies.

The pipeline, one module a step: :mod:`cell` (periodic geometry) -> :mod:`assembly` (the data
object and its file) -> :mod:`faces` (polygons on the torus) -> :mod:`network` (the one
primal/dual network form) -> :mod:`moduli` (exact moduli and bounds).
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
from .lattice import honeycomb_lattice, square_lattice, triangular_lattice
from .moduli import ESTIMATES, LOADINGS, Analysis, Estimates, Fields, analyze, solve_fields
from .network import Network, contact_matrices
from .triangulation import periodic_triangulation, random_network

__all__ = [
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
    "honeycomb_lattice",
    "periodic_triangulation",
    "polygons",
    "random_network",
    "solve_fields",
    "square_lattice",
    "triangular_lattice",
]
