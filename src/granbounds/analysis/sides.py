"""The sides of a certified run: block CG on one network, and the projected lower sides.

:class:`CGSide` (block CG on the particle network, or on the 2D polygon network, with the
local fields of its start), :class:`Projection` (the admissible fields of the upper side's
iterates, by projection: any dimension, with or without couples) and :class:`Combined` (2D
with rotation: the polygon side, and the projection when it lags).  The driver is
:func:`granbounds.analysis.bounds.certified_bounds`.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.tensors import energy_loadings, named_loadings
from ..network.cg import (
    BlockCG,
    amg_preconditioner,
    block_operator,
    energy_tensor,
    field_energy,
    neighbourhood_adjustment,
    network_rhs,
    optimal_scaling,
    uniform_energy,
)
from .certificates import moduli_of_energies


class CGSide:
    """Block CG on one network (the particle network, or the 2D polygon network) with the
    local fields of its start: ``local`` (k -> tensor), ``scaled`` (name -> (energy,
    alpha)), and the final evaluation :meth:`final`."""

    def __init__(
        self, net, weight, space, precondition, rings, start=None, times=None, on_local=None
    ):
        self.net, self.weight, self.space = net, weight, space
        t = time.perf_counter()
        op = block_operator(net, weight)
        if net.gradient is None and space.kind == "unit":
            B = network_rhs(net)
            T0 = uniform_energy(net)
        else:
            L = space.loadings
            B = np.ascontiguousarray(net.rhs(L, weight))
            d0 = net.uniform_values(L)
            T0 = net.area * net.energy(d0, weight, other=d0)
            T0 = 0.5 * (T0 + T0.T)
        setup = time.perf_counter() - t
        t = time.perf_counter()
        X1 = op.local_adjustment(B) if start is None else np.ascontiguousarray(start)
        if net.gradient is not None and start is None:
            op.project_null(X1)
        KX1 = op.apply(X1)
        self.local = {1: energy_tensor(T0, B, X1, B - KX1, net.area)}
        if on_local is not None:
            on_local(1, X1)
        named = {n: space.coordinates(e) for n, (_, e) in named_loadings(space.dim).items()}
        L, _ = energy_loadings(space.dim)
        rows = {i: space.coordinates(e) for i, e in enumerate(L)}
        self.scaled = optimal_scaling(T0, B, X1, KX1, rows)
        self.scaling_alpha = {n: v[1] for n, v in optimal_scaling(T0, B, X1, KX1, named).items()}
        for k in rings:
            Xk = neighbourhood_adjustment(op, B, k)
            self.local[k] = energy_tensor(T0, B, Xk, B - op.apply(Xk), net.area)
            if on_local is not None:
                on_local(k, Xk)
            del Xk
        if precondition == "local":
            prec = op.local_adjustment
        elif precondition == "amg":
            prec = amg_preconditioner(op)
        else:
            prec = lambda R: R.copy()  # noqa: E731
        self.cg = BlockCG(op, B, X1, T0, net.area, prec)
        if times is not None:
            times.update({"assembly": setup, "local": time.perf_counter() - t})

    def scaled_moduli(self, kind):
        """Moduli of the optimally scaled local fields (strain- or stress-controlled)."""
        energies = [v[0] for v in self.scaled.values()]
        return moduli_of_energies(energies, self.space.dim, kind, self.net.area)

    def final(self):
        """The trial tensor of the last iterate, evaluated again contact by contact."""
        self.cg.release()
        X = self.cg.X
        if self.net.gradient is None and self.space.kind == "unit":
            return field_energy(self.net, X)
        return field_energy(self.net, X, loadings=self.space.loadings, weight=self.weight)


class Projection:
    """The projected lower side: ``lower(X)`` of the upper side's iterates ``X`` (columns for
    the loadings of the upper side's space), trial compliances on the lower ``space``."""

    def __init__(
        self, pruned, net, space_up, weight, rotating, solver, space, contact_point="radius-ratio"
    ):
        import dataclasses

        from ..network.springs import contact_matrices
        from ..network.statics import EquilibriumProjector, complementary_energy_tensor

        kn, kt = pruned.contact_stiffness()
        self.volume = pruned.volume
        self.net, self.space_up = net, space_up
        self.space, self.rotating, self.weight = space, rotating, weight
        compliance = contact_matrices(pruned.normals, 1.0 / kn, 1.0 / kt)
        if rotating:
            from ..network.particles import RotatingParticles
            from ..network.wrenches import WrenchProjector, wrench_compliances

            # numbered as the upper side's (spatially ordered) network
            self.particles = dataclasses.replace(
                RotatingParticles.from_assembly(pruned, contact_point),
                tail=net.tail,
                head=net.head,
            )
            self.proj = WrenchProjector(self.particles, weight, solver=solver)
            self.compliance = wrench_compliances(self.particles, compliance, weight)
        else:
            self.proj = EquilibriumProjector(
                net.n_nodes, net.tail, net.head, net.vectors, pruned.volume, weights=kn,
                solver=solver,
            )  # fmt: skip
            self.compliance = compliance
        self.base = self.proj.minimum_norm(space.rows)
        self.base_energy = complementary_energy_tensor(self.base, self.compliance, self.volume)
        self.best = self.base
        self.residuals = [self.proj.residual(self.base)]

    @property
    def method(self):
        return self.proj.method

    def directions(self, X):
        """The self-equilibrated parts of the contact forces (wrenches) of the iterate ``X``,
        and the forces (wrenches) themselves."""
        net = self.net
        if self.rotating:
            from ..network.wrenches import contact_wrenches

            x = np.ascontiguousarray(X.T)
            w = contact_wrenches(self.particles, x, self.weight, self.space_up.loadings)
            return self.proj.project(w, np.zeros((len(w), net.dim**2))), w
        from ..network.blocks import apply_blocks

        dim = net.dim
        k = dim * dim
        W = np.ascontiguousarray(X.reshape(net.n_nodes, dim, k).transpose(2, 0, 1))
        d = W[:, net.head] - W[:, net.tail]
        for i in range(k):  # loading (a, b) = divmod(i, d): (B_i l)_a = l_b
            d[i, :, i // dim] += net.vectors[:, i % dim]
        forces = apply_blocks(net.matrices, d)
        return self.proj.self_equilibrated_part(forces), forces

    def lower(self, X, extra=()):
        """Trial compliance of the best admissible fields in the span of the minimum-norm
        ones, the projected forces of ``X`` and the admissible ``extra`` directions
        (differences of fields of the unit stresses: round-off measured against those)."""
        from ..network.statics import field_energies, ritz_lower

        directions, sources = self.directions(X)
        reference = field_energies(sources, self.compliance, self.volume)
        if len(extra):
            directions = np.concatenate([directions, *extra])
            scale = float(np.abs(np.diag(self.base_energy)).max())
            reference = np.concatenate([reference, np.full(sum(map(len, extra)), scale)])
        fields, D = ritz_lower(
            self.base, directions, self.compliance, self.volume, self.base_energy, reference
        )
        self.best = fields
        self.residuals.append(self.proj.residual(fields))
        return D

    def residual_diagnostics(self):
        if self.rotating:
            force = float(max(r[0] for r in self.residuals))
            moment = float(max(r[1] for r in self.residuals))
            return {
                "force_residual": force,
                "moment_residual": moment,
                "equilibrium_residual": max(force, moment),
            }
        return {"equilibrium_residual": float(max(self.residuals))}


class Combined:
    """The 2D lower side with rotation: the polygon side's block CG, and the projection
    built when the polygon side lags (module docstring).

    :meth:`lower` takes the upper side's iterate ``X`` and returns a trial compliance: that
    of the best admissible fields in the span of the minimum-norm ones, the projected
    wrenches of ``X``, the polygon side's fields (admissible as they are) and the best fields
    so far, Loewner-below each of them (so every lower bound only improves).  The projection
    is built at the first call at which the polygon side, at the rate its gap has shrunk
    since the last call, would need more than ``horizon`` further iterations to meet the
    target; until then a call returns the polygon side's own tensor.
    """

    def __init__(self, make_projection, polygon, upper, gap_of, horizon):
        self.make_projection, self.polygon, self.upper = make_projection, polygon, upper
        self.gap_of, self.horizon = gap_of, horizon
        self.projection = None
        self.seen = None  # the steps of both sides at the last evaluation
        self.evaluations = 0
        self.seconds = 0.0
        self.last = (0, gap_of(upper.cg.tensor(), polygon.cg.tensor()))

    def _needed(self):
        """Whether the polygon side is too slow to meet the target within ``horizon``."""
        cg_up, cg_lo = self.upper.cg, self.polygon.cg
        steps, gap = len(cg_lo.rank_history), self.gap_of(cg_up.tensor(), cg_lo.tensor())
        (steps0, gap0), self.last = self.last, (steps, gap)
        if gap <= 1.0:  # the target is met (``gap_of`` is relative to it)
            return False
        if steps <= steps0 or not gap < gap0:
            return True  # no progress to extrapolate
        rate = np.log(gap0 / gap) / (steps - steps0)  # per iteration
        return bool(np.log(gap) / rate > self.horizon)

    def lower(self, X):
        if self.projection is None:
            if not self._needed():
                return self.polygon.cg.tensor()
            t = time.perf_counter()
            self.projection = self.make_projection()
            self.seconds = time.perf_counter() - t
        proj = self.projection
        net = self.polygon.net
        W = np.ascontiguousarray(self.polygon.cg.X.T).reshape(-1, net.n_nodes, net.width)
        # both networks keep the contacts in the assembly's order: the polygon side's
        # (force, couple) fields are wrench fields of the projection's contacts
        polygon_fields = net.edge_values(self.polygon.space.loadings, W)
        D = proj.lower(X, extra=(polygon_fields - proj.base, proj.best - proj.base))
        self.evaluations += 1
        self.seen = self._steps()
        return D

    def _steps(self):
        return (len(self.upper.cg.rank_history), len(self.polygon.cg.rank_history))

    def current(self):
        """Whether the last evaluation saw the last iterates of both sides."""
        return self.seen == self._steps()

    def diagnostics(self):
        if self.projection is None:
            return {"lower_evaluations": 0, "projection": "not needed"}
        return {
            "lower_evaluations": self.evaluations,
            "projection_solver": self.projection.method,
            **self.projection.residual_diagnostics(),
        }
