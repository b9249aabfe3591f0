"""The lower side of an analysis: statically admissible fields and their complementary energies.

A statically admissible field is a set of contact forces (and couples, where particles rotate)
in force (and moment) balance at every particle with the prescribed average stress; its
complementary energy bounds the stress-controlled stiffness from below (eq. 8, minimum
complementary energy).  Two sources of such fields, behind one interface
(:class:`LowerSide`, :meth:`~PolygonStatics.estimates`):

:class:`PolygonStatics` (2D only, the paper's construction)
    Force potentials on the polygons of the planar contact network (eqs. 11, 22-24) and,
    with rotation, moment potentials (:mod:`granbounds.planar.potentials`): every choice of
    potentials is admissible, so the polygon network of the one network form gives
    ``uniform_stress`` (eq. 10), ``local_lower`` (eq. 24) and, solved exactly, the exact
    stress-controlled solution with its duality check.
:class:`ProjectedStatics` (any dimension, with or without couples)
    The equilibrium projection of forces or wrenches (:mod:`granbounds.network.statics`,
    :mod:`granbounds.network.wrenches`): ``uniform_stress`` is the minimum-norm admissible
    field (weights ``I/kn``, and ``I/k_omega`` on couples), ``local_lower`` projects the
    forces of the particle network's local-adjustment fields onto the self-equilibrated
    ones and Ritz-combines them with it; ``exact_stress`` then comes by duality.

Energies are returned for the fields of every loading of the analysis (the rows of its
energy loadings), so each modulus is the energy of its own field
(:func:`granbounds.core.tensors.energy_loadings`).  With rotation the admissible stresses are
symmetric: the fields of a loading are those of its symmetric part, zero for a rotation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import FloppyNetworkError, SolverError
from ..network.exact import exact_solution
from ..network.springs import contact_matrices, spring_energy
from .upper import ritz_coefficients, span_energies

#: Why the lower bounds are refused, by cause.
REFUSED_KT = (
    "kt = 0 on some contacts: the contact compliance 1/kt is infinite, so no "
    "equilibrated force field has finite complementary energy (eq. 8)"
)
REFUSED_K_OMEGA_2D = (
    "k_omega = 0: a contact couple has infinite compliance 1/k_omega, so an "
    "admissible field needs forces alone in moment balance, which uniform force "
    "potentials do not give; any k_omega > 0 has both lower bounds"
)
REFUSED_K_OMEGA = (
    "k_omega = 0: no contact carries a couple, so the forces alone must balance the moments, "
    "and the exact correction to round-off (a wrench carried along a spanning tree) needs a "
    "couple on every tree contact; no field is provably in moment balance (the bounds tend "
    "to positive values as k_omega -> 0+)"
)


def refused_rotating_networks(n_networks):
    """Why the lower bounds with rotation are refused on interpenetrating networks."""
    return (
        f"{n_networks} interpenetrating networks with rotating particles: the exact "
        "correction of the wrench projection balances the moments along one spanning tree, "
        "and is not written for a forest of them (the exact and upper estimates are the "
        "sums over the networks)"
    )


REFUSED_PRESTRESS_ROTATING = (
    "contact forces with rotating particles: the geometric stiffness acts on the centres' "
    "relative displacement, not on the contact point's, so the contact blocks of the "
    "springs and the prestress have no common compliance, and no admissible field is known "
    "to bound the stiffness from below"
)


def refused_prestress(n_indefinite, n_contacts):
    """Why the lower bounds are refused where contact forces make contact blocks indefinite."""
    return (
        f"the contact forces make {n_indefinite} of {n_contacts} contact stiffnesses "
        "indefinite (kt - fn/|l| <= 0): the complementary energy (eq. 8) needs the compliance "
        "of kn nn + (kt - fn/|l|)(I - nn), positive definite on every contact (never so "
        "for frictionless contacts)"
    )


@dataclass
class LowerSide:
    """The lower-side estimates of one analysis.

    Attributes
    ----------
    energies : dict
        ``uniform_stress``, ``local_lower`` (and ``exact_stress`` where solved) -> (k, k)
        complementary energy tensors over the loadings of the analysis.
    strain : (kb, d^2) array or None
        Average strain of the exact field of each basis stress (the polygon network solved
        exactly), for the compliance tensor and the duality check.
    diagnostics : dict
    """

    energies: dict
    strain: np.ndarray | None = None
    diagnostics: dict = field(default_factory=dict)


def combine(c, fields):
    """Fields of the loadings ``c @ basis`` from the (kb, ...) fields of the basis loadings."""
    if c is None:
        return fields
    return np.einsum("lk,k...->l...", c, fields)


def symmetric_part(loadings):
    return 0.5 * (loadings + loadings.transpose(0, 2, 1))


def _ritz_if_worse(net, weight, Lb, c, uniform, step, E, diagnostics):
    """With rotation: where the adjusted field of some loading is worse than the uniform one,
    the best field in the span of the two and the local corrections (a Ritz step) instead,
    said in ``diagnostics["local_lower_field"]``."""
    diagnostics["local_lower_field"] = "adjusted"
    worse = np.diag(E["local_lower"]) > np.diag(E["uniform_stress"])
    if not worse.any():
        return
    d_base = net.edge_values(Lb, uniform)
    H = span_energies(net, weight, d_base, net.edge_values(None, step))
    coef = ritz_coefficients(H)
    ritz = uniform + np.einsum("mk,mnb->knb", coef, step)
    E["local_lower"] = net.energy(net.edge_values(combine(c, Lb), combine(c, ritz)), weight)
    diagnostics["local_lower_field"] = "ritz"


class PolygonStatics:
    """Force (and moment) potentials on the polygons of a planar network (2D; module
    docstring).  Built once per assembly; :meth:`estimates` at any couple stiffness.

    Parameters
    ----------
    pruned : Assembly
        Pruned, ``kt > 0`` on every contact.
    faces : Polygons
    rotating : bool
    solver : str
    contact_point : {"radius-ratio", "mid-gap"}
        Where both particles of a rotating bond act
        (:func:`granbounds.network.particles.contact_fraction`).
    """

    name = "polygons"

    def __init__(self, pruned, faces, rotating, solver="auto", contact_point="radius-ratio"):
        from ..planar.potentials import polygon_network, rotating_polygon_network

        self.solver = solver
        self.rotating = rotating
        self.dual = polygon_network(pruned, faces)
        self.moment = rotating_polygon_network(pruned, faces, contact_point) if rotating else None
        self._uniform = {}

    def estimates(self, Lb, c, k_omega=None, exact=True):
        """Energies of the three lower-side fields of the stresses ``Lb`` (kb, d, d).

        Parameters
        ----------
        Lb : (kb, d, d) array
            The basis loadings (stresses).
        c : (k, kb) array or None
            The loadings of the analysis in the basis (None: the basis itself).
        k_omega : float or None
            Couple stiffness (None: particles do not rotate); ``0 < k_omega <= inf``.
        exact : bool
            Also solve the polygon network exactly.

        Returns
        -------
        LowerSide
        """
        if self.rotating:
            Lb = symmetric_part(Lb)
        if self.rotating and math.isfinite(k_omega):
            return self._with_couples(Lb, c, 1.0 / k_omega, exact)
        net = self.dual
        t = time.perf_counter()
        b = net.rhs(Lb)
        LL = combine(c, Lb)
        step = net.local_adjustment(b)
        E = {
            "uniform_stress": net.energy(net.uniform_values(LL)),
            "local_lower": net.energy(net.edge_values(LL, combine(c, step))),
        }
        diagnostics = {}
        if self.rotating:  # k_omega = inf: free couples, the forces of the polygon network
            _ritz_if_worse(net, 0.0, Lb, c, np.zeros_like(step), step, E, diagnostics)
        diagnostics["seconds"] = {"dual_assembly": time.perf_counter() - t}
        if not exact:
            return LowerSide(E, None, diagnostics)
        return self._exact(net, Lb, c, 0.0, E, diagnostics)

    def _with_couples(self, Lb, c, weight, exact):
        from ..planar.potentials import uniform_moment_potentials

        net = self.moment
        t = time.perf_counter()
        key = Lb.tobytes()
        if key not in self._uniform:  # independent of k_omega: shared by a sweep
            self._uniform[key] = uniform_moment_potentials(net, Lb, self.solver)
        uniform = self._uniform[key]
        k = len(Lb)
        b = net.rhs(Lb, weight).T.reshape(k, net.n_nodes, net.width)
        K = net.assemble(weight)
        residual = b - (uniform.reshape(k, -1) @ K.T).reshape(b.shape)
        step = net.local_step(residual, weight)
        LL = combine(c, Lb)
        d_uniform = net.edge_values(LL, combine(c, uniform))
        d_local = net.edge_values(LL, combine(c, uniform + step))
        E = {
            "uniform_stress": net.energy(d_uniform, weight),
            "local_lower": net.energy(d_local, weight),
        }
        diagnostics = {}
        _ritz_if_worse(net, weight, Lb, c, uniform, step, E, diagnostics)
        diagnostics["seconds"] = {"dual_assembly": time.perf_counter() - t}
        if not exact:
            return LowerSide(E, None, diagnostics)
        return self._exact(net, Lb, c, weight, E, diagnostics)

    def _exact(self, net, Lb, c, weight, E, diagnostics):
        what = "rotating polygon network" if net.gradient is not None else "polygon network"
        try:
            ex = exact_solution(net, Lb, weight, method=self.solver, what=what)
        except (SolverError, FloppyNetworkError) as exc:
            # with kt > 0 (and k_omega > 0) the polygon network has no zero modes besides
            # its pins: a failed factor is round-off from compliances of very different
            # sizes, so the caller takes exact_stress from duality and says so
            diagnostics["dual_exact_failed"] = " ".join(str(exc).split())
            return LowerSide(E, None, diagnostics)
        values = net.edge_values(Lb, ex.w) if ex.values is None else ex.values
        if ex.duals is not None:  # the split solve's own products
            d = net.dim
            flux = np.einsum("kmi,mj->kij", ex.duals[..., :d], net.vectors).reshape(len(Lb), -1)
            flux = flux / net.area
            energy_b = values.reshape(len(Lb), -1) @ ex.duals.reshape(len(Lb), -1).T / net.area
        else:
            flux = net.flux(values, weight)
            energy_b = net.energy(values, weight)
        if c is None:
            E["exact_stress"] = energy_b
        else:
            E["exact_stress"] = net.energy(
                net.edge_values(combine(c, Lb), combine(c, ex.w)), weight
            )
        info = {
            "solver": ex.method,
            "residual": ex.residual,
            "n_unknowns": int(ex.n_unknowns),
        }
        if net.gradient is not None:
            forces, couples = values[..., :2], values[..., 2:]
            info["max_couple_over_force_moment"] = float(
                np.abs(couples).max() / max(float(np.abs(forces).max()), 1e-300)
            )
        diagnostics["dual"] = info
        diagnostics["dual_energy_basis"] = energy_b
        diagnostics["seconds"].update(
            {"dual_factor": ex.factor_seconds, "dual_solve": ex.solve_seconds}
        )
        return LowerSide(E, flux, diagnostics)


class ProjectedStatics:
    """Admissible fields by projection, in any dimension (module docstring).

    Parameters
    ----------
    pruned : Assembly
        Pruned, connected, spanning, ``kt > 0`` on every contact.
    rotating : bool
    solver : str
    contact_point : {"radius-ratio", "mid-gap"}
        Where both particles of a rotating bond act
        (:func:`granbounds.network.particles.contact_fraction`).
    """

    name = "projection"

    def __init__(self, pruned, rotating, solver="auto", contact_point="radius-ratio"):
        self.pruned = pruned
        self.rotating = rotating
        self.solver = solver
        self.contact_point = contact_point
        kn, kt = pruned.contact_stiffness()
        self.compliance = contact_matrices(pruned.normals, 1.0 / kn, 1.0 / kt)
        self.springs = (pruned.normals, 1.0 / kn, 1.0 / kt)

    def _energy(self, fields, k_omega=None):
        """Complementary energy tensor of force (or wrench) fields (k, M, d [+ r])."""
        d = self.pruned.dim
        T = spring_energy(fields[..., :d], *self.springs, self.pruned.volume)
        if k_omega is not None and math.isfinite(k_omega) and fields.shape[-1] > d:
            kap = fields[..., d:].reshape(len(fields), -1)
            T = T + (kap @ kap.T) / (k_omega * self.pruned.volume)
        return T

    def estimates(self, Lb, c, primal, local_fields, k_omega=None):
        """Energies of ``uniform_stress`` and ``local_lower`` for the stresses ``Lb``.

        Parameters
        ----------
        Lb : (kb, d, d) array
        c : (k, kb) array or None
        primal : Network
            The particle network (with rotation where particles rotate).
        local_fields : (kb, n, b) array
            Its local-adjustment fields of the strains ``Lb``, whose forces (wrenches) are
            projected.
        k_omega : float or None
            ``0 < k_omega <= inf`` with rotation.

        Returns
        -------
        LowerSide
        """
        from ..network.statics import (
            EquilibriumProjector,
            field_energies,
            mean_stress,
            ritz_lower,
        )

        t = time.perf_counter()
        pruned = self.pruned
        d, V = pruned.dim, pruned.volume
        kb = len(Lb)
        if not self.rotating:
            kn, _ = pruned.contact_stiffness()
            proj = EquilibriumProjector(
                pruned.n_particles,
                pruned.contacts[:, 0],
                pruned.contacts[:, 1],
                pruned.branch_vectors,
                V,
                weights=kn,
                solver=self.solver,
            )
            flat = Lb.reshape(kb, -1)
            base = np.einsum("ki,icx->kcx", flat, proj.particular)  # fields of the stresses Lb
            forces = primal.edge_duals(primal.edge_values(Lb, local_fields))
            directions = proj.self_equilibrated_part(forces)
            compliance, sources = self.compliance, forces
            k_energy = None
            residual = (proj.residual(base),)
            weights = "kn (W_c = I / kn_c)"
        else:
            from ..network.particles import RotatingParticles
            from ..network.wrenches import WrenchProjector, contact_wrenches, wrench_compliances

            net = RotatingParticles.from_assembly(pruned, self.contact_point)
            proj = WrenchProjector(net, k_omega, solver=self.solver)
            sym = symmetric_part(Lb).reshape(kb, -1)
            base = proj.minimum_norm(sym)
            x = local_fields.reshape(kb, -1)
            wr = contact_wrenches(net, x, k_omega, Lb)
            directions = proj.project(wr, np.zeros((kb, d * d)))
            compliance, sources = wrench_compliances(net, self.compliance, k_omega), wr
            k_energy = k_omega
            weights = "W_c = blockdiag(I / kn_c, I / k_omega): the rotating network with kt = kn"
        reference = field_energies(sources, compliance, V)  # what the directions come from
        fields_ll, _ = ritz_lower(base, directions, compliance, V, reference=reference)
        E = {
            "uniform_stress": self._energy(combine(c, base), k_energy),
            "local_lower": self._energy(combine(c, fields_ll), k_energy),
        }
        stress = mean_stress(fields_ll[..., :d], pruned.branch_vectors, V)
        target = symmetric_part(Lb).reshape(kb, -1) if self.rotating else Lb.reshape(kb, -1)
        statics = {"weights": weights, "solver": proj.method}
        if self.rotating:
            res_u, res_l = proj.residual(base), proj.residual(fields_ll)
            statics["force_residual"] = max(res_u[0], res_l[0])
            statics["moment_residual"] = max(res_u[1], res_l[1])
            statics["equilibrium_residual"] = max(
                statics["force_residual"], statics["moment_residual"]
            )
        else:
            statics["equilibrium_residual"] = max(residual[0], proj.residual(fields_ll))
        statics["mean_stress_error"] = float(np.abs(stress - target).max())
        seconds = time.perf_counter() - t
        return LowerSide(E, None, {"statics": statics, "seconds": {"statics": seconds}})
