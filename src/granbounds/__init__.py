"""granbounds: effective elastic moduli and micromechanical bounds of granular assemblies.

The pipeline, one sub-package a step:

- :mod:`.core`: periodic cell, the assembly object and its file, lattices;
- :mod:`.exchange`: other formats (LAMMPS, YADE, CSV, VTK);
- :mod:`.network`: the one primal/dual network form in any dimension, its solvers, rigidity,
  equilibrated forces by projection;
- :mod:`.planar`: what exists only in 2D (polygons, force and moment potentials, disk
  packings, rotating disks, DEM);
- :mod:`.spatial`: 3D (sphere packings, exact moduli, certified bounds, rotating spheres);
- :mod:`.analysis`: what users ask for in either dimension (moduli and bounds, certified
  bounds, statistics);
- :mod:`.study`: sweeps and their reports; then :mod:`.plot` and :mod:`.cli`.

``import granbounds`` loads only the exceptions: every other public name (and every
sub-package) loads its module on first use, so that the command line and scripts that need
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
    OutputFileError,
    SolverError,
    TopologyError,
)

#: public name -> the module that defines it, loaded on first use
_LAZY = {
    "Assembly": "core.assembly",
    "Removal": "core.assembly",
    "Polygons": "planar.faces",
    "polygons": "planar.faces",
    "honeycomb_lattice": "core.lattice",
    "square_lattice": "core.lattice",
    "triangular_lattice": "core.lattice",
    "random_network_3d": "core.lattice",
    "cubic_lattice": "core.lattice",
    "fcc_lattice": "core.lattice",
    "ESTIMATES": "analysis.moduli",
    "LOADINGS": "analysis.moduli",
    "Analysis": "analysis.moduli",
    "Estimates": "analysis.moduli",
    "Fields": "analysis.moduli",
    "analyze": "analysis.moduli",
    "solve_fields": "analysis.moduli",
    "Network": "network.form",
    "contact_matrices": "network.form",
    "periodic_triangulation": "planar.triangulation",
    "random_network": "planar.triangulation",
    "generate_packing": "planar.packing",
    "generate_packing3d": "spatial.packing3d",
    "generate_pressurised": "core.pressurised",
    "contact_law": "core.contact_laws",
    "read_assembly": "exchange",
    "read_any": "exchange",
    "write_assembly": "exchange",
    "certified_bounds": "analysis.bounds",
    "CertifiedBounds": "analysis.bounds",
    "analyze_rotating": "analysis.rotation",
    "analyze_3d": "analysis.moduli",
    "analyze_rotating_3d": "analysis.rotation",
    "EquilibriumProjector": "network.statics",
    "run_dem": "planar.dem",
    "dem_moduli": "planar.dem",
    "group_averages": "analysis.stats",
    "correlations": "analysis.stats",
    "finite_size_study": "analysis.stats",
    "run_sweep": "study.sweep",
}

#: sub-packages reachable as attributes (``granbounds.analysis``) without an explicit import
_SUBMODULES = (
    "analysis",
    "cli",
    "core",
    "errors",
    "exchange",
    "network",
    "planar",
    "plot",
    "progress",
    "spatial",
    "study",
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
    "OutputFileError",
    "SolverError",
    "TopologyError",
]
