"""Reference data for prestress (contact forces) in the elastic moduli of packings.

Run with the jax-md venv (never a dependency of granbounds; the tests read only the .npz files):

    /work/venv-jax/bin/python tests/data/prestress/make_reference.py [--only NAME] [--out DIR]

What it does, deterministically from the seeds in PACKINGS:

1. Harmonic (alpha = 2) and Hertzian (alpha = 2.5) soft-sphere packings made with jax-md:
   `energy.soft_sphere_pair(displacement, sigma=diameters (N,), epsilon=1, alpha)` (all three
   passed as float64 arrays, see soft_spheres) on
   `space.periodic_general(box, fractional_coordinates=True)` (square / cubic cells),
   U = sum_pairs eps/alpha (1 - r/sigma_pq)^alpha for r < sigma_pq, sigma_pq = R_p + R_q
   (jax-md's default combinator for a per-particle sigma is the arithmetic mean of the
   diameters). Bidisperse 50:50, diameters 1 and 1.4. Random positions at a high packing
   fraction, FIRE (`minimize.fire_descent`), then the cell is rescaled affinely (the
   fractional coordinates kept) to walk the pressure down through the targets; the packing
   fraction for each target comes from a secant on p^(1/(alpha-1)) ~ (phi - phi_J), and each
   state is minimised again with FIRE. At a target (|p/p_target - 1| < 5 %) the state is
   finished with Newton steps on jax-md's dense Hessian (`jax.hessian` of the same energy,
   translations projected out) until the residual force stops falling (float64 round-off).
2. Rattlers: particles with fewer than d+1 overlapping neighbours are removed, repeatedly;
   the reduced system is finished with Newton again and the check repeated until every
   particle has >= d+1 contacts. The stored contact list is exactly the set of overlapping
   pairs (r < R_p + R_q) of the stored particles (checked by an all-pairs search).
3. Reference moduli:
   * `C_jaxmd` = `jax_md.elasticity.athermal_moduli(energy_fn, tether_strength, cg_tol)(R, box)`.
     Its convention, read in jax_md/elasticity.py (jax-md 0.2.29):
       - module docstring: "U / V^0 = U^0/V^0 + s^0_{ij} e_{ji} + (1/2) C_{ijkl} e_{ij} e_{kl}";
       - `energy_fn_general(R, gamma)`: `perturbation = I + gamma * strain_tensor`, and the
         energy is `energy_fn(R, perturbation=perturbation)`; in space.periodic_general the
         perturbation multiplies every displacement, `dR = raw_transform(perturbation, dR)`,
         i.e. F = I + gamma E acts on the positions and on the cell (homogeneous deformation,
         particles carried affinely), with symmetric E from `_get_strain_tensor_list`;
       - `d2U_dgamma2 = jacfwd(jacrev(energy_fn_general, argnums=1), argnums=1)(R, 0.0)` is the
         affine second derivative d^2U/dgamma^2 at gamma = 0, i.e. d^2U/dF dF contracted with
         E E, which contains the stress (first-derivative) terms: it is NOT the derivative with
         respect to the Lagrangian strain;
       - `d2U_dRdgamma` (mixed) and a CG solve with the tethered Hessian `H + tether I`;
         `response_all = d2U_dgamma2 - d2U_dRdgamma . (H + tether)^-1 d2U_dRdgamma`, divided by
         `vol_0 = quantity.volume(dim, box)` (the undeformed volume V0): the non-affine
         relaxation is included (relaxed moduli);
       - `_convert_responses_to_elastic_constants`: C from the responses to the strain list,
         with minor and major symmetry imposed (e.g. cxyxy = response([[0,1],[1,0]]) / 4).
     So C_jaxmd_ijkl = (1/V0) d^2 U_relaxed / dE_ij dE_kl at E = 0 for F = I + E, E symmetric;
     equivalently the minor-symmetrised part of A_ijkl = (1/V0) d^2 U_relaxed / dF_ij dF_kl.
     The derivatives in x: `space.transform` has a custom JVP, so jax.grad with respect to the
     fractional coordinates gives real-space forces; H and the mixed term are real-space.
     Defaults are tether 1e-10, cg_tol 1e-7, good to only 1e-8 .. 8e-8 (measured); this
     script uses tether_strength = 0 (translations are orthogonal to the right-hand sides) and
     cg_tol = 1e-14, and records what CG reached.
   * `C_hessian`: an independent numpy implementation from the energy (does not use jax or
     granbounds): per contact the branch l = x[q] + shift*box - x[p], r = |l|, n = l/r,
     fn = -dU/dr, kn = d^2U/dr^2, second-order block K_c = kn nn - (fn/r)(I - nn). With
     l' = (I + H) l + u_q - u_p: Hessian H_uu (blocks +-K_c), mixed Xi[p,i,k,l] =
     -/+ K_c,ik l_l, affine D_ijkl = sum_c K_c,ik l_j l_l, A = (D - Xi^T H^+ Xi)/V0 over the d*d
     components of the displacement gradient, C_hessian = its minor-symmetrised part.
     H^+ Xi is a Cholesky solve of H + T T^T (T the d normalised translations, Xi _|_ T).
   * `C_noprestress`: the same with fn = 0 in K_c (kn unchanged): a spring network at the same
     contacts, what granbounds computes today.
   * K, G: isotropic projections, K = C_iijj / d^2 (response to the volumetric strain I/d),
     G = C::P_dev / (2 tr P_dev), P_dev = I_sym - I(x)I/d, tr P_dev = d(d+1)/2 - 1
     (= jax-md's extract_isotropic_moduli B and G, checked).
   * Wave (stress-strain) moduli B_wave = C + S(sigma) - sigma (x) I with sigma = -stress the
     Cauchy stress (tension positive), S_ijkl = (sigma_ik d_jl + sigma_jk d_il + sigma_il d_jk +
     sigma_jl d_ik)/4; K_wave = K + p (d-1)/d, G_wave = G - p/2. Derivation in README.md.
     Checked on the packings in FD_PACKINGS by finite differences of the relaxed (Newton on
     jax-md's Hessian) Cauchy stress under F = I +- eps E.

Sign conventions stored: fn > 0 compressive; `stress` is jax_md.quantity.stress,
-(1/V0) dU/d(perturbation), compression positive (= pressure * I for an isotropic packing);
`fd_dstress` is the change of that same quantity (Cauchy, in the deformed cell) per unit eps,
so fd_dstress = -B_wave : E.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax
import numpy as np
import scipy.linalg as sla

jax.config.update("jax_enable_x64", True)  # before jax_md is imported
import jax.numpy as jnp  # noqa: E402
from jax_md import elasticity, energy, minimize, quantity, space  # noqa: E402

EPS = 1.0  # epsilon of soft_sphere_pair
DIAMETERS = (1.0, 1.4)  # bidisperse 50:50, radii ratio 1:1.4
TETHER = 0.0  # athermal_moduli tether_strength used for C_jaxmd
CG_TOL = 1e-14  # athermal_moduli cg_tol used for C_jaxmd
FD_EPS = 1e-6  # strain amplitude of the finite-difference check (central differences)
P_TOL = 0.05  # accept a packing when |p/p_target - 1| < P_TOL

# name: (d, N, alpha, seed, phi_start, [target pressures])
SEQUENCES = {
    "h2d_n64": (2, 64, 2.0, 11, 0.90, [1e-2, 1e-4]),
    "h2d_n256": (2, 256, 2.0, 12, 0.90, [1e-2, 1e-3, 1e-4, 1e-5]),
    "h3d_n64": (3, 64, 2.0, 13, 0.72, [1e-2, 1e-4]),
    "h3d_n128": (3, 128, 2.0, 14, 0.72, [1e-2, 1e-3, 1e-4, 1e-5]),
    "hz2d_n64": (2, 64, 2.5, 15, 0.90, [1e-3]),
    "hz3d_n64": (3, 64, 2.5, 16, 0.72, [1e-3]),
}
FD_PACKINGS = ("h2d_n64_p1e-02", "h3d_n64_p1e-02", "hz3d_n64_p1e-03")


def ball_volume(d, radius):
    return (np.pi if d == 2 else 4.0 * np.pi / 3.0) * radius**d


# --------------------------------------------------------------------------------------------
# jax-md side
# --------------------------------------------------------------------------------------------
def soft_spheres(disp, diam, alpha):
    """jax-md soft spheres with every parameter a float64 array.

    jax_md.util.maybe_downcast turns Python scalars into float32 arrays, so with
    `epsilon=1.0, alpha=2.5` the prefactor epsilon/alpha = 0.4 is computed in float32 and every
    energy, force and modulus comes out 1.49e-8 (2^-26) too large (exact for alpha = 2).
    """
    f64 = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    return energy.soft_sphere_pair(disp, sigma=f64(diam), epsilon=f64(EPS), alpha=f64(alpha))


class JaxSystem:
    """jax-md energy for fixed diameters; the box is passed as an argument (box=...)."""

    def __init__(self, diam, alpha, d, box0):
        self.d = d
        self.alpha = alpha
        self.diam = jnp.asarray(diam)
        disp, self.shift_fn = space.periodic_general(
            jnp.asarray(box0), fractional_coordinates=True
        )
        self.energy_fn = soft_spheres(disp, diam, alpha)
        e = self.energy_fn
        self.energy = jax.jit(lambda R, box: e(R, box=box))
        self.grad = jax.jit(jax.grad(lambda R, box: e(R, box=box)))
        self.hess = jax.jit(jax.hessian(lambda R, box: e(R, box=box)))
        # strained cell: perturbation F multiplies every displacement
        self.grad_F = jax.jit(jax.grad(lambda R, box, F: e(R, box=box, perturbation=F)))
        self.hess_F = jax.jit(jax.hessian(lambda R, box, F: e(R, box=box, perturbation=F)))
        self.energy_F = jax.jit(lambda R, box, F: e(R, box=box, perturbation=F))
        self.dU_dF = jax.jit(jax.grad(lambda R, box, F: e(R, box=box, perturbation=F), argnums=2))
        init, apply = minimize.fire_descent(e, self.shift_fn, dt_start=0.05, dt_max=0.2)
        self.fire_init = jax.jit(init)

        def run(state, box):
            return jax.lax.fori_loop(0, 500, lambda i, s: apply(s, box=box), state)

        self.fire_run = jax.jit(run)

    def fire(self, R, box, ftol, max_steps):
        box = jnp.asarray(box)
        state = self.fire_init(jnp.asarray(R), box=box)
        steps = 0
        fmax = np.inf
        while steps < max_steps:
            state = self.fire_run(state, box)
            steps += 500
            fmax = float(jnp.max(jnp.abs(state.force)))
            if fmax < ftol:
                break
        return np.asarray(state.position), steps, fmax

    def newton(self, R, box, F=None, max_iter=30):
        """Newton with the dense jax-md Hessian; returns the state of least residual force.

        Forces and Hessian are real-space (custom JVP of space.transform); with a perturbation
        F they are derivatives with respect to the undeformed real positions. Translations are
        projected out (H + c T T^T), a step is accepted while the residual keeps falling.
        """
        d = self.d
        box = jnp.asarray(box)
        R = np.asarray(R)
        n = R.size
        T = np.zeros((n, d))
        for k in range(d):
            T[k::d, k] = 1.0
        T /= np.linalg.norm(T, axis=0)
        if F is None:
            g_fn = lambda R_: np.asarray(self.grad(jnp.asarray(R_), box))  # noqa: E731
            h_fn = lambda R_: np.asarray(self.hess(jnp.asarray(R_), box))  # noqa: E731
        else:
            Fj = jnp.asarray(F)
            g_fn = lambda R_: np.asarray(self.grad_F(jnp.asarray(R_), box, Fj))  # noqa: E731
            h_fn = lambda R_: np.asarray(self.hess_F(jnp.asarray(R_), box, Fj))  # noqa: E731
        g = g_fn(R).reshape(-1)
        best = (np.max(np.abs(g)), R)
        it = 0
        stall = 0
        while it < max_iter:
            it += 1
            H = h_fn(R).reshape(n, n)
            c = np.mean(np.abs(np.diag(H)))
            cho = sla.cho_factor(H + c * T @ T.T)
            dx = -sla.cho_solve(cho, g - T @ (T.T @ g))
            R_new = np.mod(R + dx.reshape(R.shape) / np.asarray(box), 1.0)
            g_new = g_fn(R_new).reshape(-1)
            res = np.max(np.abs(g_new))
            R, g = R_new, g_new
            if res < best[0]:
                stall = 0 if res < 0.5 * best[0] else stall + 1
                best = (res, R)
            else:
                stall += 1
            if stall >= 2:
                break
        return best[1], it, best[0]

    def pressure(self, R, box):
        # quantity.pressure passes box= on to the energy (periodic_general accepts it)
        return float(quantity.pressure(self.energy_fn, jnp.asarray(R), jnp.asarray(box)))


def jax_reference(R, box, diam, alpha):
    """jax-md quantities of a finished packing, the box fixed in a fresh space (standard use)."""
    disp, _ = space.periodic_general(jnp.asarray(box), fractional_coordinates=True)
    efn = soft_spheres(disp, diam, alpha)
    Rj = jnp.asarray(R)
    boxj = jnp.asarray(box)
    out = {
        "energy": float(efn(Rj)),
        "pressure": float(quantity.pressure(efn, Rj, boxj)),
        "stress": np.asarray(quantity.stress(efn, Rj, boxj)),
        "force": np.asarray(quantity.force(efn)(Rj)),
    }
    C, conv = elasticity.athermal_moduli(
        efn, tether_strength=TETHER, cg_tol=CG_TOL, check_convergence=True
    )(Rj, boxj)
    out["C"] = np.asarray(C)
    out["cg_converged"] = bool(conv)
    Cdef = elasticity.athermal_moduli(efn)(Rj, boxj)  # defaults: tether 1e-10, cg_tol 1e-7
    out["C_default"] = np.asarray(Cdef)
    iso = elasticity.extract_isotropic_moduli(C)
    out["K_extract"] = float(iso["B"])
    out["G_extract"] = float(iso["G"])
    # jax-md's own dense equivalent (comment in athermal_moduli), with our tether
    out["efn"] = efn
    return out


# --------------------------------------------------------------------------------------------
# independent numpy side (from the energy; no jax, no granbounds)
# --------------------------------------------------------------------------------------------
def find_contacts(x, rad, box):
    """All overlapping pairs p < q: l = x[q] + shift*box - x[p], |l| < R_p + R_q."""
    N = len(x)
    p, q = np.triu_indices(N, 1)
    dl = x[q] - x[p]
    shift = -np.round(dl / box).astype(np.int64)
    l = dl + shift * box
    r = np.linalg.norm(l, axis=1)
    sig = rad[p] + rad[q]
    gap = r / sig - 1.0
    m = gap < 0.0
    info = {
        "min_overlap_rel": float(-gap[m].max()) if m.any() else np.nan,
        "max_overlap_rel": float(-gap[m].min()) if m.any() else np.nan,
        "min_gap_rel": float(gap[~m].min()) if (~m).any() else np.nan,
    }
    return np.stack([p[m], q[m]], 1), shift[m], info


def contact_law(x, rad, box, contacts, shift, alpha):
    """fn = -dU/dr, kn = d^2U/dr^2 for U = eps/alpha (1 - r/sigma)^alpha."""
    p, q = contacts.T
    l = x[q] + shift * box - x[p]
    r = np.linalg.norm(l, axis=1)
    sig = rad[p] + rad[q]
    delta = 1.0 - r / sig
    fn = EPS / sig * delta ** (alpha - 1.0)
    kn = (alpha - 1.0) * EPS / sig**2 * delta ** (alpha - 2.0)
    u = EPS / alpha * delta**alpha
    return l, r, fn, kn, u


def own_moduli(x, box, contacts, l, fn, kn, prestress=True):
    """C from the dense Hessian, Xi and the Born term; returns (C_sym, A_full, H eigen info)."""
    N, d = x.shape
    V = float(np.prod(box))
    p, q = contacts.T
    r = np.linalg.norm(l, axis=1)
    nv = l / r[:, None]
    I = np.eye(d)
    nn = nv[:, :, None] * nv[:, None, :]
    ft = fn / r if prestress else np.zeros_like(fn)
    Kc = kn[:, None, None] * nn - ft[:, None, None] * (I - nn)  # (M,d,d)
    # Hessian
    H = np.zeros((N, d, N, d))
    np.add.at(H, (p, slice(None), p, slice(None)), Kc)
    np.add.at(H, (q, slice(None), q, slice(None)), Kc)
    np.add.at(H, (p, slice(None), q, slice(None)), -Kc)
    np.add.at(H, (q, slice(None), p, slice(None)), -Kc)
    # the fancy-index assignment above puts the (p, p) axes first: (M-indexed, d, d) is fine
    # since advanced indices p, p are broadcast together and land on axes (0, 2) -> check below
    H = H.reshape(N * d, N * d)
    # mixed term: d^2U / du_q,i dH_kl = K_c,ik l_l (minus for p)
    KL = Kc[:, :, :, None] * l[:, None, None, :]  # (M, i, k, l)
    Xi = np.zeros((N, d, d, d))
    np.add.at(Xi, q, KL)
    np.add.at(Xi, p, -KL)
    Xi = Xi.reshape(N * d, d * d)
    # affine: D_ijkl = sum_c K_c,ik l_j l_l
    D = np.einsum("cik,cj,cl->ijkl", Kc, l, l).reshape(d * d, d * d)
    T = np.zeros((N * d, d))
    for k in range(d):
        T[k::d, k] = 1.0 / np.sqrt(N)
    c = np.mean(np.abs(np.diag(H)))
    Hp = H + c * T @ T.T
    evals = np.linalg.eigvalsh(H)
    try:
        sol = sla.cho_solve(sla.cho_factor(Hp), Xi)
    except np.linalg.LinAlgError:
        sol = np.linalg.lstsq(Hp, Xi, rcond=1e-13)[0]
    A = ((D - Xi.T @ sol) / V).reshape(d, d, d, d)
    Cs = 0.25 * (A + A.transpose(1, 0, 2, 3) + A.transpose(0, 1, 3, 2) + A.transpose(1, 0, 3, 2))
    scale = np.max(np.abs(evals))
    info = {
        "n_negative_eig": int(np.sum(evals < -1e-10 * scale)),
        "n_zero_eig": int(np.sum(np.abs(evals) <= 1e-10 * scale)),
        "min_nonzero_eig_rel": float(np.sort(np.abs(evals))[d] / scale),
    }
    return Cs, A, info


def isotropic(C):
    d = C.shape[0]
    I = np.eye(d)
    Isym = 0.5 * (np.einsum("ik,jl->ijkl", I, I) + np.einsum("il,jk->ijkl", I, I))
    Pdev = Isym - np.einsum("ij,kl->ijkl", I, I) / d
    K = np.einsum("iijj->", C) / d**2
    G = np.einsum("ijkl,ijkl->", C, Pdev) / (2.0 * np.einsum("ijij->", Pdev))
    return float(K), float(G)


def wave_moduli(C, stress_jax):
    """B = C + S(sigma) - sigma (x) I, sigma = -stress_jax (tension positive); also A_full."""
    d = C.shape[0]
    I = np.eye(d)
    s = -stress_jax
    S = 0.25 * (
        np.einsum("ik,jl->ijkl", s, I)
        + np.einsum("jk,il->ijkl", s, I)
        + np.einsum("il,jk->ijkl", s, I)
        + np.einsum("jl,ik->ijkl", s, I)
    )
    B = C + S - np.einsum("ij,kl->ijkl", s, I)
    A = C - S + np.einsum("ik,jl->ijkl", I, s)  # d^2W/dF dF (relaxed), W = U/V0
    return B, A


def mandel(C):
    """(d,d,d,d) with minor symmetries -> Mandel matrix (weights sqrt 2 off the diagonal)."""
    d = C.shape[0]
    pairs = [(i, i) for i in range(d)] + [(i, j) for i in range(d) for j in range(i + 1, d)]
    w = np.array([1.0 if i == j else np.sqrt(2.0) for i, j in pairs])
    return np.array([[C[i, j, k, l] for k, l in pairs] for i, j in pairs]) * np.outer(w, w)


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


# --------------------------------------------------------------------------------------------
# packings
# --------------------------------------------------------------------------------------------
def finish_without_rattlers(make_system, R, box, diam, d):
    """Remove particles with < d+1 contacts (repeatedly), Newton on the rest, until stable.

    Rattlers make the Hessian singular, so they are removed from the FIRE state first; the
    reduced system is finished with Newton and the contact count checked again.
    """
    keep = np.arange(len(R))
    rounds = 0
    newton_its = 0
    removed = {"rattler_contacts_removed": 0, "rattler_max_overlap_rel_removed": 0.0}
    while True:
        contacts, shift, _ = find_contacts(R * box, diam / 2.0, box)
        deg = np.bincount(contacts.ravel(), minlength=len(R))
        rattle = deg < d + 1
        if rattle.any():
            hit = rattle[contacts].any(axis=1)
            if hit.any():  # overlaps of the rattlers (if any) go with them
                l = R[contacts[hit, 1]] * box + shift[hit] * box - R[contacts[hit, 0]] * box
                sig = (diam[contacts[hit, 0]] + diam[contacts[hit, 1]]) / 2.0
                ov = 1.0 - np.linalg.norm(l, axis=1) / sig
                removed["rattler_contacts_removed"] += int(hit.sum())
                removed["rattler_max_overlap_rel_removed"] = max(
                    removed["rattler_max_overlap_rel_removed"], float(ov.max())
                )
            keep, R, diam = keep[~rattle], R[~rattle], diam[~rattle]
            rounds += 1
            continue
        R, it, res = make_system(diam).newton(R, box)
        newton_its += it
        print(f"    newton {it} it on N = {len(R)}: max|grad| {res:.2e} {removed}", flush=True)
        contacts, _, _ = find_contacts(R * box, diam / 2.0, box)
        deg = np.bincount(contacts.ravel(), minlength=len(R))
        if (deg >= d + 1).all():
            return R, diam, keep, rounds, newton_its, removed


def make_sequence(name, spec, outdir, only=None):
    d, N, alpha, seed, phi0, targets = spec
    rng = np.random.default_rng(seed)
    diam = np.where(np.arange(N) < N // 2, DIAMETERS[0], DIAMETERS[1]).astype(float)
    vp = np.sum(ball_volume(d, diam / 2.0))
    L_of = lambda phi: (vp / phi) ** (1.0 / d)  # noqa: E731
    R = rng.random((N, d))
    phi = phi0
    sysj = JaxSystem(diam, alpha, d, np.full(d, L_of(phi)))
    beta = alpha - 1.0  # p ~ (phi - phi_J)^beta near jamming
    total_fire = 0

    def relax(R_, phi_, pt):
        box_ = np.full(d, L_of(phi_))
        R2, steps, fmax = sysj.fire(R_, box_, ftol=1e-9 * pt, max_steps=1_000_000)
        return R2, sysj.pressure(R2, box_), steps, fmax

    R, p, steps, fmax = relax(R, phi, 1e-2)
    total_fire += steps
    print(f"{name}: start phi {phi:.4f} p {p:.3e} ({steps} FIRE steps)", flush=True)
    results = []
    points = [(phi, p)]  # jammed (phi, p) along the walk, for the secant
    phiJ_guess = 0.84 if d == 2 else 0.645
    for pt in targets:
        tag = f"{name}_p{pt:.0e}"
        lower = -np.inf  # largest phi seen with p below the target
        for _attempt in range(60):
            if abs(p / pt - 1.0) < P_TOL:
                break
            if len(points) >= 2:
                (f1, p1), (f2, p2) = points[-2], points[-1]
                y1, y2 = p1 ** (1 / beta), p2 ** (1 / beta)
                phiJ = f1 - y1 * (f2 - f1) / (y2 - y1) if y2 != y1 else phi - 0.01
            else:
                phiJ = phiJ_guess if phiJ_guess < phi else phi - 0.01
            phi_new = phiJ + (phi - phiJ) * (pt / p) ** (1 / beta)
            if not (max(lower, -1.0) < phi_new < phi):
                phi_new = 0.5 * (phi + lower) if np.isfinite(lower) else phi - 0.5 * (phi - phiJ)
            R_new, p_new, steps, fmax = relax(R, phi_new, pt)
            total_fire += steps
            print(
                f"    phi {phi_new:.7f} p {p_new:.4e} ({steps} FIRE, fmax {fmax:.1e})", flush=True
            )
            if p_new > pt * (1 - P_TOL):  # at or above the target: the walk moves on
                R, phi, p = R_new, phi_new, p_new
                points.append((phi, p))
            else:
                lower = max(lower, phi_new)
                if p_new > 1e-3 * pt:
                    points.append((phi_new, p_new))
        else:
            raise RuntimeError(f"{tag}: pressure search failed")
        if only and tag != only:
            continue
        box = np.full(d, L_of(phi))
        print(f"  {tag}: phi {phi:.7f} p {p:.4e}; finishing", flush=True)
        make_system = lambda dm, box=box: JaxSystem(dm, alpha, d, box)  # noqa: E731
        Rr, diam_r, keep, rounds, its, removed = finish_without_rattlers(
            make_system, R, box, diam, d
        )
        res = store_packing(
            tag,
            outdir,
            Rr,
            box,
            diam_r,
            alpha,
            d,
            meta={
                "name": tag,
                "sequence": name,
                "seed": seed,
                "alpha": alpha,
                "epsilon": EPS,
                "diameters": list(DIAMETERS),
                "N_generated": N,
                "N": int(len(Rr)),
                "n_rattlers": int(N - len(Rr)),
                "rattler_rounds": rounds,
                "phi_generated": phi,
                "p_target": pt,
                "fire_steps_walk_total": total_fire,
                "newton_iterations": its,
                "contact_law": "harmonic" if alpha == 2.0 else f"soft_sphere_alpha_{alpha}",
                **removed,
            },
            fd=(tag in FD_PACKINGS),
        )
        results.append(res)
    return results


def store_packing(tag, outdir, R, box, diam, alpha, d, meta, fd=False):
    """Everything from the stored arrays: x (N,d) in [0, box), r = diam/2."""
    x = np.mod(R * box, box)
    x = np.where(x >= box, x - box, x)
    r = diam / 2.0
    Rs = x / box  # what jax-md sees, from the stored positions
    # ---- own (numpy)
    contacts, shift, cinfo = find_contacts(x, r, box)
    l, rr, fn, kn, u = contact_law(x, r, box, contacts, shift, alpha)
    N = len(x)
    V = float(np.prod(box))
    nv = l / rr[:, None]
    force_own = np.zeros((N, d))  # force on particle: p pushed along -n, q along +n
    np.add.at(force_own, contacts[:, 1], fn[:, None] * nv)
    np.add.at(force_own, contacts[:, 0], -fn[:, None] * nv)
    stress_own = np.einsum("c,ci,cj->ij", fn * rr, nv, nv) / V
    # float64 floor of the residual: force change when each coordinate moves by -1, 0 or +1 ulp
    xr = x + np.random.default_rng(0).integers(-1, 2, x.shape) * np.spacing(x)
    lr, rrr, fnr, _, _ = contact_law(xr, r, box, contacts, shift, alpha)
    fr = np.zeros((N, d))
    np.add.at(fr, contacts[:, 1], fnr[:, None] * lr / rrr[:, None])
    np.add.at(fr, contacts[:, 0], -fnr[:, None] * lr / rrr[:, None])
    floor = float(np.linalg.norm(fr - force_own, axis=1).max())
    C_own, A_own, hinfo = own_moduli(x, box, contacts, l, fn, kn, prestress=True)
    C_np, _, hinfo_np = own_moduli(x, box, contacts, l, fn, kn, prestress=False)
    deg = np.bincount(contacts.ravel(), minlength=N)
    assert deg.min() >= d + 1, "rattler left"
    # ---- jax-md
    jr = jax_reference(Rs, box, diam, alpha)
    fres = np.linalg.norm(jr["force"], axis=1)
    fres_own = np.linalg.norm(force_own, axis=1)
    K, G = isotropic(jr["C"])
    K_h, G_h = isotropic(C_own)
    K_np, G_np = isotropic(C_np)
    B, Afull = wave_moduli(jr["C"], jr["stress"])
    K_w, G_w = isotropic(B)
    pressure = jr["pressure"]
    checks = {
        "C_jaxmd_vs_C_hessian_rel": rel(jr["C"], C_own),
        "C_jaxmd_default_vs_C_hessian_rel": rel(jr["C_default"], C_own),
        "cg_converged_at_cg_tol": jr["cg_converged"],
        "K_jaxmd_vs_hessian_rel": abs(K - K_h) / abs(K_h),
        "G_jaxmd_vs_hessian_rel": abs(G - G_h) / abs(G_h),
        "K_extract_isotropic_moduli_vs_K_rel": abs(jr["K_extract"] - K) / abs(K),
        "G_extract_isotropic_moduli_vs_G_rel": abs(jr["G_extract"] - G) / abs(G),
        "energy_jax_vs_own_rel": abs(jr["energy"] - u.sum()) / abs(u.sum()),
        "stress_jax_vs_own_rel": rel(jr["stress"], stress_own),
        "A_hessian_vs_A_from_C_and_stress_rel": rel(A_own, Afull),
        "K_wave_minus_K_over_p": (K_w - K) / pressure,
        "G_wave_minus_G_over_p": (G_w - G) / pressure,
    }
    mean_fn = float(fn.mean())
    meta = dict(meta)
    meta.update(
        {
            "M": int(len(contacts)),
            "z": 2.0 * len(contacts) / N,
            "phi": float(np.sum(ball_volume(d, r)) / V),
            "mean_fn": mean_fn,
            "max_residual_force_rel_mean_fn": float(fres.max() / mean_fn),
            "max_residual_force_own_rel_mean_fn": float(fres_own.max() / mean_fn),
            "residual_floor_1ulp_rel_mean_fn": floor / mean_fn,
            "hessian_with_prestress": hinfo,
            "hessian_without_prestress": hinfo_np,
            "checks": checks,
            "tether_strength": TETHER,
            "cg_tol": CG_TOL,
            **cinfo,
            "K": K,
            "G": G,
            "K_noprestress": K_np,
            "G_noprestress": G_np,
            "G_ratio": G / G_np,
            "K_ratio": K / K_np,
            "K_wave": K_w,
            "G_wave": G_w,
            "pressure": pressure,
            "C_mandel_min_eig": float(np.linalg.eigvalsh(mandel(jr["C"])).min()),
            "B_wave_mandel_min_eig": float(np.linalg.eigvalsh(mandel(B)).min()),
            "G_wave_negative": bool(G_w < 0),
        }
    )
    data = {
        "box": np.asarray(box, float),
        "x": x,
        "r": r,
        "contacts": contacts.astype(np.int64),
        "shift": shift.astype(np.int64),
        "fn": fn,
        "kn": kn,
        "kt": np.zeros_like(kn),
        "C_jaxmd": jr["C"],
        "C_hessian": C_own,
        "C_noprestress": C_np,
        "pressure": np.float64(pressure),
        "stress": jr["stress"],
        "energy": np.float64(jr["energy"]),
        "max_residual_force": np.float64(fres.max()),
        "K": np.float64(K),
        "G": np.float64(G),
        "K_noprestress": np.float64(K_np),
        "G_noprestress": np.float64(G_np),
        "B_wave": B,
        "K_wave": np.float64(K_w),
        "G_wave": np.float64(G_w),
    }
    if fd:
        fdres = finite_differences(Rs, box, diam, alpha, d, contacts, jr, B, Afull)
        data.update({k: v for k, v in fdres.items() if isinstance(v, np.ndarray)})
        meta["fd"] = {k: v for k, v in fdres.items() if not isinstance(v, np.ndarray)}
    data["meta"] = np.array(json.dumps(meta, sort_keys=True))
    path = pathlib.Path(outdir) / f"{tag}.npz"
    np.savez_compressed(path, **data)
    print(
        f"  wrote {path.name}: N {N} M {len(contacts)} z {meta['z']:.3f} p {pressure:.3e} "
        f"K {K:.6g} G {G:.6g} K0 {K_np:.6g} G0 {G_np:.6g} G/G0 {G / G_np:.4f} "
        f"|C_jax-C_own| {checks['C_jaxmd_vs_C_hessian_rel']:.1e} "
        f"res {meta['max_residual_force_rel_mean_fn']:.1e}",
        flush=True,
    )
    return meta


def strain_list(d):
    out = []
    for i in range(d):
        for j in range(i, d):
            E = np.zeros((d, d))
            E[i, j] = E[j, i] = 1.0 if i == j else 0.5
            out.append(E)
    out.append(np.eye(d) / d)
    E = np.zeros((d, d))
    E[0, 0], E[1, 1] = 0.5, -0.5
    out.append(E)
    return np.array(out)


def finite_differences(Rs, box, diam, alpha, d, contacts, jr, B, Afull):
    """Relax under F = I +- eps E with jax-md (Newton on its dense Hessian), measure stresses."""
    sysj = JaxSystem(diam, alpha, d, box)
    V0 = float(np.prod(box))
    I = np.eye(d)
    E_all = strain_list(d)
    base = {tuple(c) for c in contacts.tolist()}

    def state(F):
        R, it, res = sysj.newton(Rs, box, F=F)
        Fj = jnp.asarray(F)
        boxj = jnp.asarray(box)
        Rj = jnp.asarray(R)
        # Cauchy stress of the deformed cell, jax-md sign: -(1/V) dU/d(eps) at (I + eps) F
        g = sysj.dU_dF(Rj, boxj, Fj)  # dU/dP at P = F
        dU_deps = np.asarray(g) @ np.asarray(F).T  # chain rule: P = (I + eps) F
        cauchy = -dU_deps / (V0 * np.linalg.det(F))
        pk1 = -np.asarray(g) / V0
        x = np.mod(R * box, box)
        # contact set under strain, in the deformed cell: |F l| < sigma
        p, q = np.triu_indices(len(R), 1)
        dl = x[q] - x[p]
        dl -= np.round(dl / box) * box
        r = np.linalg.norm(dl @ np.asarray(F).T, axis=1)
        sig = (diam[p] + diam[q]) / 2.0
        cs = {(int(a), int(b)) for a, b in zip(p[r < sig], q[r < sig], strict=True)}
        return cauchy, pk1, res, cs == base

    out = {}
    for eps in (FD_EPS, 2 * FD_EPS):
        dst, dpk, resmax, same = [], [], 0.0, True
        for E in E_all:
            cp, kp, rp, sp = state(I + eps * E)
            cm, km, rm, sm = state(I - eps * E)
            dst.append((cp - cm) / (2 * eps))
            dpk.append((kp - km) / (2 * eps))
            resmax = max(resmax, rp, rm)
            same = same and sp and sm
        out[eps] = (np.array(dst), np.array(dpk), resmax, same)
    dst, dpk, resmax, same = out[FD_EPS]
    dst2, dpk2, _, _ = out[2 * FD_EPS]
    pred_st = -np.einsum("ijkl,nkl->nij", B, E_all)
    pred_pk = -np.einsum("ijkl,nkl->nij", Afull, E_all)
    # the same prediction without the stress corrections (B = C): what it would miss
    pred_naive = -np.einsum("ijkl,nkl->nij", jr["C"], E_all)
    scale = np.max(np.abs(pred_st))
    rich = (4.0 * dst - dst2) / 3.0  # Richardson: removes the eps^2 term of the central difference
    res = {
        "fd_strains": E_all,
        "fd_dstress": dst,
        "fd_dpk1": dpk,
        "fd_eps": FD_EPS,
        "fd_max_residual_grad": float(resmax),
        "fd_contact_set_unchanged": bool(same),
        "fd_dstress_vs_minus_B_E_rel": float(np.max(np.abs(dst - pred_st)) / scale),
        "fd_dstress_vs_minus_C_E_rel": float(np.max(np.abs(dst - pred_naive)) / scale),
        "fd_dpk1_vs_minus_A_E_rel": float(np.max(np.abs(dpk - pred_pk)) / np.max(np.abs(pred_pk))),
        "fd_eps_vs_2eps_dstress_rel": float(np.max(np.abs(dst - dst2)) / scale),
        "fd_richardson_dstress_vs_minus_B_E_rel": float(np.max(np.abs(rich - pred_st)) / scale),
        "fd_eps_vs_2eps_dpk1_rel": float(np.max(np.abs(dpk - dpk2)) / np.max(np.abs(pred_pk))),
    }
    print("    FD:", {k: v for k, v in res.items() if not isinstance(v, np.ndarray)}, flush=True)
    return res


def table(outdir):
    """Markdown table of the stored packings (for README.md)."""
    rows = []
    for path in sorted(pathlib.Path(outdir).glob("*.npz")):
        m = json.loads(str(np.load(path)["meta"]))
        ck = m["checks"]
        rows.append(
            f"| {m['name']} | {int(round(len(np.load(path)['box'])))} | {m['alpha']:g} | "
            f"{m['N']} ({m['n_rattlers']}) | {m['pressure']:.3e} | {m['z']:.3f} | "
            f"{m['K']:.5f} | {m['K_noprestress']:.5f} | {m['G']:.4e} | "
            f"{m['G_noprestress']:.4e} | {m['G_ratio']:.3f} | {m['K_ratio']:.4f} | "
            f"{ck['C_jaxmd_vs_C_hessian_rel']:.1e} | "
            f"{ck['C_jaxmd_default_vs_C_hessian_rel']:.1e} | "
            f"{m['max_residual_force_rel_mean_fn']:.1e} | "
            f"{m.get('residual_floor_1ulp_rel_mean_fn', float('nan')):.1e} |"
        )
    head = (
        "| packing | d | alpha | N (rattlers removed) | pressure | z | K | K no prestress | G | "
        "G no prestress | G/G0 | K/K0 | C jax-md vs own Hessian | same, jax-md defaults | "
        "max residual / mean fn | 1-ulp floor / mean fn |\n"
        "|" + "---|" * 16
    )
    rows2 = []
    for path in sorted(pathlib.Path(outdir).glob("*.npz")):
        m = json.loads(str(np.load(path)["meta"]))
        fd = m.get("fd")
        fdtxt = (
            f"{fd['fd_dstress_vs_minus_B_E_rel']:.1e} | "
            f"{fd['fd_richardson_dstress_vs_minus_B_E_rel']:.1e}"
            f" | {fd['fd_dstress_vs_minus_C_E_rel']:.1e} | {fd['fd_dpk1_vs_minus_A_E_rel']:.1e}"
            if fd
            else " | | | "
        )
        rows2.append(
            f"| {m['name']} | {m['K_wave']:.5f} | {m['G_wave']:.4e} | "
            f"{m['C_mandel_min_eig']:.3e} | {m['B_wave_mandel_min_eig']:.3e} | "
            f"{m['checks']['A_hessian_vs_A_from_C_and_stress_rel']:.1e} | {fdtxt} |"
        )
    head2 = (
        "| packing | K_wave | G_wave | min eig C (Mandel) | min eig B_wave (Mandel) | "
        "A own vs A(C, stress) | FD dstress vs -B:E | Richardson | FD vs -C:E (no correction) | "
        "FD dPK1 vs -A:E |\n" + "|" + "---|" * 10
    )
    return head + "\n" + "\n".join(rows) + "\n\n" + head2 + "\n" + "\n".join(rows2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=None, help="sequence name or packing tag")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent))
    ap.add_argument("--table", action="store_true", help="print the README table and exit")
    a = ap.parse_args()
    if a.table:
        print(table(a.out))
        return
    allmeta = []
    for name, spec in SEQUENCES.items():
        if a.only and not (a.only == name or a.only.startswith(name + "_p")):
            continue
        only_tag = a.only if a.only and a.only != name else None
        allmeta += make_sequence(name, spec, a.out, only=only_tag)
    if not a.only:
        path = pathlib.Path(a.out) / "summary.json"
        path.write_text(json.dumps(allmeta, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
