"""Effective-medium theory of Hertz-Mindlin sphere packings (Walton 1987, Digby 1981).

The effective-medium theory of granular rock physics takes every contact of a packing of
identical spheres (radius ``R``, coordination ``z``, solid fraction ``phi``) to carry the
mean force and to deform with the uniform strain: the uniform-strain estimate of the
moduli with the Hertz-Mindlin tangent stiffnesses at the mean force, without the
prestress.  The isotropic projections of the uniform-strain tensor depend on the contacts
only through ``sum kn r^2`` and ``sum kt r^2`` (any fabric), which gives with ``M = z N/2``
contacts of length ``r = 2 R`` in ``V = N (4/3) pi R^3 / phi``::

    K = z phi kn / (6 pi R),    G = z phi (2 kn + 3 kt) / (20 pi R)

and with the mean force of the pressure ``p = z phi f / (4 pi R^2)``, the Hertz stiffness
``kn = 2 E* a``, ``kt = 8 G* a``, ``a^3 = 3 (1 - nu) R f / (8 mu)`` (grain shear modulus
``mu``):

    K = [z^2 phi^2 mu^2 p / (18 pi^2 (1 - nu)^2)]^(1/3)
    G = (5 - 4 nu) / (5 (2 - nu)) [3 z^2 phi^2 mu^2 p / (2 pi^2 (1 - nu)^2)]^(1/3)  (no slip)
    G = 3 K / 5                                                                (frictionless)

the Hertz-Mindlin formulas of Mavko, Mukerji & Dvorkin, *The Rock Physics Handbook*
(sec. 5.4).  For the packings of a simulation the theory overestimates ``G`` (Makse et al.,
PRE 70, 061302, 2004; Agnolin & Roux, PRE 76, 061304, 2007): the exact moduli and the
bounds of :func:`~granbounds.analysis.moduli.analyze` say by how much.
"""

from __future__ import annotations

import math

from ..core.contact_laws import ContactLawError, Hertz


def mean_force(z, phi, radius, pressure):
    """The mean normal force ``f = 4 pi R^2 p / (z phi)`` of identical spheres at ``p``."""
    return 4.0 * math.pi * radius**2 * pressure / (z * phi)


def effective_medium(law, z, phi, radius, pressure):
    """Walton/Digby moduli of identical Hertz(-Mindlin) spheres (module docstring).

    Parameters
    ----------
    law : Hertz
        A ``hertz`` or ``hertz-mindlin`` law (:mod:`granbounds.core.contact_laws`); the
        no-slip shear modulus uses Mindlin's ``kt`` in both cases.
    z, phi : float
        Coordination number and solid fraction.
    radius : float
        Grain radius ``R``.
    pressure : float
        ``p > 0``, in the units of the law's Young's modulus.

    Returns
    -------
    dict
        ``K``, ``G_no_slip``, ``G_frictionless``, the mean force ``f``, the stiffnesses
        ``kn``, ``kt`` at it and the contact radius ``a``.
    """
    if not isinstance(law, Hertz):
        raise ContactLawError(
            f"effective-medium theory (Walton/Digby) is a theory of Hertz contacts, not of "
            f"the {law.name} law"
        )
    if not (pressure > 0 and z > 0 and phi > 0 and radius > 0):
        raise ContactLawError(
            "effective-medium theory needs p, z, phi and R > 0, got "
            f"p = {pressure}, z = {z}, phi = {phi}, R = {radius}"
        )
    f = mean_force(z, phi, radius, pressure)
    r_star = radius / 2.0
    # f = 4/3 E* sqrt(R*) delta^(3/2) and a = sqrt(R* delta): a^3 = 3 f R* / (4 E*)
    a = (3.0 * f * r_star / (4.0 * law.effective_modulus)) ** (1.0 / 3.0)
    kn = 2.0 * law.effective_modulus * a
    kt = 8.0 * law.effective_shear_modulus * a
    scale = z * phi / (math.pi * radius)
    return {
        "K": scale * kn / 6.0,
        "G_no_slip": scale * (2.0 * kn + 3.0 * kt) / 20.0,
        "G_frictionless": scale * kn / 10.0,
        "mean_force": f,
        "kn": kn,
        "kt": kt,
        "contact_radius": a,
    }


def wave_speeds(K, G, density, dim=3):
    """``(v_p, v_s)`` of an isotropic medium of density ``density``: ``rho v_s^2 = G``,
    ``rho v_p^2 = K + 2 (d - 1)/d G``; None for a speed whose modulus is negative."""
    m = K + 2.0 * (dim - 1) / dim * G
    vp = math.sqrt(m / density) if m >= 0 else None
    vs = math.sqrt(G / density) if G >= 0 else None
    return vp, vs


def medium_report(result, law, radius, density=None, bulk_fraction=None):
    """The ``effective_medium`` entry of an analysis: Walton/Digby next to the exact moduli.

    Parameters
    ----------
    result : Analysis
        Of a packing under a Hertz law in 3D (its ``prestress`` diagnostics give ``p``).
    law : ContactLaw
    radius : float
        Mean grain radius.
    density : float, optional
        Grain density: the wave speeds of the exact wave moduli and of the theory follow.
    bulk_fraction : float, optional
        Solid fraction of the whole packing (rattlers included: their mass moves with the
        wave), for the bulk density ``bulk_fraction * density``; default the analysed one.

    Returns
    -------
    dict or None
        None where the theory does not apply (not Hertz, not 3D, or no pressure).
    """
    ps = result.diagnostics.get("prestress")
    if not isinstance(law, Hertz) or result.diagnostics.get("dim") != 3 or not ps:
        return None
    p = ps["pressure"]
    if not p > 0:
        return None
    z, phi = result.coordination_number, result.solid_fraction
    emt = effective_medium(law, z, phi, radius, p)
    out = {
        "theory": "Walton/Digby",
        "pressure": p,
        "z": z,
        "phi": phi,
        "radius": radius,
        **emt,
    }
    K, G = result.moduli["K"].exact_strain, result.moduli["G"].exact_strain
    G_emt = emt["G_no_slip"] if law.frictional else emt["G_frictionless"]
    out["exact_over_emt"] = {"K": K / emt["K"], "G": G / G_emt}
    if density is not None:
        rho = density * (phi if bulk_fraction is None else bulk_fraction)
        out["bulk_density"] = rho
        vp, vs = wave_speeds(ps["K_wave"], ps["G_wave"], rho)
        out["exact_speeds"] = {"Vp": vp, "Vs": vs}
        vp, vs = wave_speeds(emt["K"], G_emt, rho)
        out["emt_speeds"] = {"Vp": vp, "Vs": vs}
    return out
