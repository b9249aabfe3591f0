"""One analysis problem: an assembly prepared for analysis, and its kinematics.

:class:`Problem` does what every analysis needs before any field is built, the same way in
every case:

1. the stiffness overrides;
2. units: lengths and stiffnesses scaled by powers of two so that the cell's longer side and
   the largest ``kn`` lie in [1, 2) (:meth:`~granbounds.core.assembly.Assembly.in_units`,
   exact): the numerics never see the scale of the input, and the moduli are scaled back
   exactly (:attr:`Problem.modulus_scale`);
3. rattlers and detached clusters removed (:meth:`~granbounds.core.assembly.Assembly.
   without_rattlers`);
4. the topology, which depends on the dimension: in 2D the polygons of the planar network
   (:func:`granbounds.planar.faces.polygons`; not planar or not spanning: TopologyError); in
   3D particles that central springs alone cannot hold removed
   (:func:`granbounds.network.rigidity.prune_floppy`) and the spanning checked;
5. the contact forces, where the assembly carries them (:mod:`granbounds.core.prestress`):
   their balance checked, their stress, and their geometric stiffness in the springs
   (``kt - fn/|l|`` without rotation; the centre part of the network with rotation);
6. the particle network (:func:`granbounds.network.particles.particle_network`, with
   rotations where particles rotate) and the loadings of the moduli
   (:func:`granbounds.core.tensors.energy_loadings`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..core import prestress as forces
from ..core.limits import check_k_omega_range, couple_stiffness_unit
from ..core.tensors import energy_loadings
from ..errors import GranboundsError
from ..network.particles import check_contact_point, particle_network
from ..network.rigidity import check_spanning, prune_floppy


def check_k_omega(k_omega):
    """``k_omega`` as a float ``>= 0`` (or inf), else GranboundsError."""
    try:
        k = float(k_omega)
    except (TypeError, ValueError):
        raise GranboundsError(f"k_omega must be a number >= 0 or inf, got {k_omega!r}") from None
    if not k >= 0:  # also catches NaN
        raise GranboundsError(f"k_omega must be >= 0 (or inf), got {k_omega!r}")
    return k


def modulus_scale(d, k, j):
    """``2^(-j - (2 - d) k)``: a modulus of the input per one in the units of the analysis
    (lengths ``x 2^k``, stiffnesses ``x 2^j``), or GranboundsError where it is outside the
    range of doubles (``kn / L^(d-2)`` beyond about 1e+-308: no double holds the moduli)."""
    e = -j - (2 - d) * k
    if not -1022 <= e <= 1023:
        raise GranboundsError(
            f"the moduli scale as kn / L^{d - 2} = 2^{e} (about 1e{e * math.log10(2):+.0f}), "
            "outside the floating-point range: give the lengths or the stiffnesses in other "
            "units"
        )
    return math.ldexp(1.0, e)


def couple_in_units(k_omega, k, j):
    """A couple stiffness (``kn L^2``) in units where lengths are ``x 2^k`` and stiffnesses
    ``x 2^j``: ``2^(j + 2k) k_omega`` (0 and inf unchanged; beyond the doubles: inf, which
    is answered at ``k_omega = inf``)."""
    if not math.isfinite(k_omega) or k_omega == 0:
        return k_omega
    try:
        return math.ldexp(k_omega, j + 2 * k)
    except OverflowError:
        return math.inf


class Problem:
    """An assembly prepared for analysis (module docstring), shared between couple
    stiffnesses.

    Parameters
    ----------
    assembly : Assembly
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses of the assembly.
    check_planar : bool
        2D: run the geometric crossing test on the contacts.
    rotating : bool
        Particles rotate (a couple stiffness is given per analysis).
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    lower_side : {"polygons", "projection", None}
        The source of the admissible fields (:mod:`granbounds.analysis.lower`); None: the
        polygons in 2D, the projection in 3D.
    prestress : bool
        Include the geometric stiffness of the contact forces (``assembly.fn``) where there
        are any; False analyses the springs alone.
    allow_unbalanced : bool
        Analyse forces out of balance by more than
        :data:`~granbounds.core.prestress.IMBALANCE_REFUSE` (else UnbalancedError).
    allow_long_bonds : bool
        3D: analyse bonds longer than 3 times the sum of their radii (else AssemblyError;
        :mod:`granbounds.core.bond_lengths`).
    contact_point : {"radius-ratio", "mid-gap"}
        With rotation, the shared contact point of every network and field
        (:func:`granbounds.network.particles.contact_fraction`).

    Attributes
    ----------
    loaded : Assembly
        The analysed assembly with its springs and forces, in the units of the analysis.
    pruned : Assembly
        What the networks are built from: :attr:`loaded`, with the tangential springs
        ``kt - fn/|l|`` of the prestress where particles do not rotate.
    prestressed : bool
        The geometric stiffness of contact forces is in the analysis.
    forces : dict
        With forces: ``stress`` (d, d, tension positive) and ``pressure`` in the units of
        the analysis, the ``imbalance`` and its ``warning``, the count of
        ``indefinite_contacts`` (``kt - fn/|l| <= 0``).
    removal : Removal
    n_networks : int
        Connected networks analysed together (more than one: interpenetrating 3D networks,
        each spanning the cell; :mod:`granbounds.core.clusters`).
    faces : Polygons or None
    floppy : (k,) int array
        3D: particles removed as floppy (indices of the assembly without rattlers).
    primal : Network
    modulus_scale : float
        A modulus of the input is ``modulus_scale`` times one computed on ``pruned``.
    """

    def __init__(
        self, assembly, kn=None, kt=None, check_planar=True, rotating=False, solver="auto",
        lower_side=None, prestress=True, allow_unbalanced=False, allow_long_bonds=False,
        contact_point="radius-ratio",
    ):  # fmt: skip
        from ..planar.faces import polygons

        t0 = time.perf_counter()
        if kn is not None or kt is not None:
            assembly = assembly.with_stiffness(kn=kn, kt=kt)
        d = assembly.dim
        self.dim = d
        self.solver = solver
        self.rotating = bool(rotating)
        self.contact_point = check_contact_point(contact_point)
        scaled, k, j = assembly.in_units()
        self.length_exponent, self.stiffness_exponent = k, j
        self.modulus_scale = modulus_scale(d, k, j)
        self.pruned, self.removal = scaled.without_rattlers(check_planar, allow_long_bonds)
        self.floppy = np.zeros(0, np.int64)
        if d == 3:
            self.pruned, self.floppy = prune_floppy(self.pruned)
            check_spanning(self.pruned)
        self.faces = polygons(self.pruned, check_planar=check_planar) if d == 2 else None
        if lower_side is None:
            lower_side = "polygons" if d == 2 else "projection"
        if lower_side not in ("polygons", "projection"):
            raise GranboundsError(
                f"lower_side must be 'polygons' or 'projection', got {lower_side!r}"
            )
        if lower_side == "polygons" and d != 2:
            raise GranboundsError("the polygon lower side exists in 2D only")
        self.lower_side = lower_side
        self._take_forces(prestress, allow_unbalanced)
        self.kn, self.kt = self.pruned.contact_stiffness()
        self.rigid_tangent = bool((self.kt > 0).all())
        self.primal = particle_network(
            self.pruned, rotating=self.rotating, contact_point=self.contact_point
        )
        # interpenetrating 3D networks (core.clusters): every one spans the cell
        self.n_networks = len(self.primal.component_roots)
        L, spec = energy_loadings(d)
        self.loadings, self.spec = L, spec
        Lb = L[spec["basis"]]
        self.basis = Lb.reshape(-1, d, d)
        self.basis_norms = (Lb * Lb).sum(axis=1)
        self.basis_inverse = Lb.T / self.basis_norms  # rows of L in the basis: L @ this
        # the loadings of the moduli in the basis (None: the basis is all of them)
        same = L.shape == Lb.shape and bool((L == Lb).all())
        self.in_basis = None if same else L @ self.basis_inverse
        self._statics = None
        self.lower_bounds_requested = True
        self.setup_seconds = time.perf_counter() - t0

    def _take_forces(self, prestress, allow_unbalanced):
        """:attr:`loaded`, :attr:`pruned`, :attr:`prestressed` and :attr:`forces`."""
        loaded = self.pruned
        self.prestressed = bool(prestress) and forces.has_forces(loaded)
        self.forces = {}
        if not self.prestressed:
            if loaded.fn is not None:  # forces dropped (prestress=False) or all zero
                loaded = forces.without_forces(loaded)
            self.loaded = self.pruned = loaded
            return
        forces.check_geometry(loaded)
        imbalance, warning = forces.check_balance(loaded, allow_unbalanced)
        kt_eff = loaded.contact_stiffness()[1] - forces.geometric_stiffness(loaded)
        self.forces = {
            "stress": forces.force_stress(loaded),
            "pressure": forces.pressure(loaded),
            "imbalance": imbalance,
            "warning": warning,
            "indefinite_contacts": int((kt_eff <= 0).sum()),
        }
        self.loaded = loaded
        self.pruned = loaded if self.rotating else forces.tangent_assembly(loaded)

    # -- units -----------------------------------------------------------------------------
    def input_stiffness(self, k):
        """A contact stiffness of the analysis (scalar or (M,)) in the units of the input."""
        return np.ldexp(np.asarray(k, dtype=float), -self.stiffness_exponent)

    def input_length(self, x):
        """A length of the analysis in the units of the input."""
        return np.ldexp(np.asarray(x, dtype=float), -self.length_exponent)

    def couple_stiffness(self, k_omega):
        """``k_omega`` of the input in the units of the analysis (``2^(j + 2k)`` times)."""
        return couple_in_units(k_omega, self.length_exponent, self.stiffness_exponent)

    def couple_unit(self):
        """``kn R_avg^2`` in the units of the analysis."""
        return couple_stiffness_unit(self.pruned)

    def check_k_omega(self, k_omega):
        check_k_omega_range(self.pruned, self.couple_stiffness(k_omega))

    # -- the lower side ----------------------------------------------------------------------
    def statics(self):
        """The lower-side strategy (:mod:`granbounds.analysis.lower`), built once."""
        from .lower import PolygonStatics, ProjectedStatics

        if self._statics is None:
            if self.lower_side == "polygons":
                self._statics = PolygonStatics(
                    self.pruned, self.faces, self.rotating, self.solver, self.contact_point
                )
            else:
                self._statics = ProjectedStatics(
                    self.pruned, self.rotating, self.solver, self.contact_point
                )
        return self._statics

    def analyze(self, k_omega=None, dual_exact=True):
        """The :class:`~granbounds.analysis.results.Analysis` at couple stiffness ``k_omega``
        (None without rotation); see :func:`granbounds.analysis.moduli.analyze`."""
        from .pipeline import run

        return run(self, k_omega, dual_exact)
