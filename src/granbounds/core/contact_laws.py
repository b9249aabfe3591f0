"""Contact laws: per-contact stiffness and force from the geometry of an assembly.

A law turns the overlap ``delta = r_p + r_q - |l|`` of every contact (branch vector ``l``,
radii ``r_p``, ``r_q``) into the normal force ``fn`` (compressive positive), the normal
tangent stiffness ``kn = d fn / d delta`` and the tangential stiffness ``kt``:

==================  ==========================================  =============================
law                 ``fn``                                      ``kn``, ``kt``
==================  ==========================================  =============================
``linear``          none (the file's ``fn`` when it has one)     the given springs
``harmonic``        ``eps delta / sigma^2``                      ``eps / sigma^2``, 0
``hertz``           ``4/3 E* sqrt(R*) delta^(3/2)``              ``2 E* a``, 0
``hertz-mindlin``   ``4/3 E* sqrt(R*) delta^(3/2)``              ``2 E* a``, ``8 G* a``
==================  ==========================================  =============================

with ``sigma = r_p + r_q``, ``R* = r_p r_q / (r_p + r_q)``, ``a = sqrt(R* delta)`` the
radius of the contact area, and for identical grains of Young's modulus ``E`` and Poisson's
ratio ``nu`` (shear modulus ``G = E / (2 (1 + nu))``)::

    E* = E / (2 (1 - nu^2)),    G* = G / (2 (2 - nu)).

The formulas were checked against Johnson, *Contact Mechanics* (1985): Hertz's
``F = 4/3 E* R*^(1/2) delta^(3/2)``, ``a^2 = R* delta`` and
``1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2`` (sec. 4.2), hence ``dF/d delta = 2 E* a``; and
Mindlin's tangential compliance of a circular contact under a constant normal force (no
slip), ``kt = 8 G* a`` with ``1/G* = (2 - nu1)/G1 + (2 - nu2)/G2`` (sec. 7.2; the same
formulas are in the EDEM and LIGGGHTS manuals, whose "normal stiffness" ``4/3 E* a`` is the
secant ``fn / delta``, not the tangent ``kn`` used here).  Two cross-checks: Makse et al.,
PRE 70, 061302 (2004), eqs. (3)-(4), write ``F = (2/3) k_n R^(1/2) xi^(3/2)`` with
``k_n = 4 G / (1 - nu)`` for identical spheres of radius ``R`` and half-overlap
``xi = delta / 2``, which is ``4/3 E* sqrt(R/2) delta^(3/2)`` (equal: ``E* = G / (1 - nu)``);
Agnolin & Roux, PRE 76, 061302 (2007), eq. (2), write ``F_N = (E~ sqrt(d) / 3) h^(3/2)``
with ``E~ = E / (1 - nu^2)``, diameter ``d`` and deflection ``h``, again the same, and
``K_T / K_N = 2 (1 - nu) / (2 - nu)``, which is ``8 G* / (2 E*)``.

The harmonic law is the soft-sphere potential ``U = eps/2 (1 - r/sigma)^2`` of the jamming
literature (O'Hern et al., PRE 68, 011306, 2003; ``jax_md.energy.soft_sphere`` with
``alpha = 2``), whose tangent stiffness ``U'' = eps / sigma^2`` is constant while touching.

**Disks.**  In 2D, ``hertz`` is the sphere formula above applied to the disks as spheres of
the same radii lying in a plane (O'Hern et al.'s ``alpha = 5/2`` disks): the elastic contact
of two parallel cylinders has no closed-form approach-force law (its approach depends on the
length and the far field, logarithmically), so no "2D Hertz" would be better defined, while
the exponent 3/2 is what scaling studies near jamming compare.  Forces are then in newtons
for SI input and the 2D stresses in newtons per metre.  ``hertz-mindlin`` is refused in 2D
(Mindlin's tangential law and the effective-medium theories built on it are of spheres).

**Units.**  The laws are homogeneous: SI in (lengths in metres, ``E`` in pascals, ``eps``
in joules) gives SI out (``fn`` in newtons, ``kn``, ``kt`` in newtons per metre).

**Open contacts.**  A contact with ``delta <= 0`` carries no force under a force law
(``harmonic``, ``hertz``, ``hertz-mindlin``): it gets ``fn = kn = kt = 0`` and is counted in
:attr:`ContactState.n_open`; the caller decides what to do with it (an assembly needs
``kn > 0``).  ``linear`` springs are bonds (cement) and keep their stiffness at any gap.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import MISSING, dataclass, fields
from typing import ClassVar

import numpy as np

from ..errors import GranboundsError

__all__ = [
    "LAWS",
    "ContactLaw",
    "ContactLawError",
    "ContactState",
    "Harmonic",
    "Hertz",
    "HertzMindlin",
    "Linear",
    "contact_law",
]


class ContactLawError(GranboundsError, ValueError):
    """A contact law's name or parameter is bad, or the law does not apply to an assembly."""


@dataclass(frozen=True, eq=False)
class ContactState:
    """Per-contact stiffness and force of an assembly under a contact law.

    Attributes
    ----------
    kn : (M,) array
        Normal tangent stiffness ``d fn / d delta``.
    kt : (M,) array
        Tangential stiffness.
    fn : (M,) array
        Normal force, compressive positive.
    overlap : (M,) array
        ``delta = r_p + r_q - |l|`` (negative: a gap).
    n_open : int
        Contacts with ``delta <= 0`` given ``fn = kn = kt = 0`` by a force law.
    fn_source : {"law", "file", "none"}
        Where ``fn`` comes from: the law, the assembly's own ``fn`` (``linear``) or nowhere
        (``linear`` without forces in the file: zeros).
    """

    kn: np.ndarray
    kt: np.ndarray
    fn: np.ndarray
    overlap: np.ndarray
    n_open: int = 0
    fn_source: str = "law"

    @property
    def n_contacts(self):
        return len(self.kn)


def _number(law, name, value, low=None, high=None, low_open=True, high_open=True):
    """``value`` as a finite float in the given range, or a ContactLawError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ContactLawError(f"{law}: {name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ContactLawError(f"{law}: {name} must be finite, got {v}")
    bad_low = low is not None and (v <= low if low_open else v < low)
    bad_high = high is not None and (v >= high if high_open else v > high)
    if bad_low or bad_high:
        lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
        hi = "" if high is None else f"{'<' if high_open else '<='} {high:g}"
        rule = " and ".join(s for s in (lo, hi) if s)
        raise ContactLawError(f"{law}: {name} must be {rule}, got {v:g}")
    return v


def _broadcast(overlap, r_p, r_q):
    """The arguments of :meth:`ContactLaw.evaluate` as float arrays of one shape."""
    return np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (overlap, r_p, r_q)))


def _overlaps(assembly):
    """``delta = r_p + r_q - |l|`` (M,), and the radii ``r_p``, ``r_q``."""
    l = assembly.branch_vectors
    length = (
        np.hypot(l[:, 0], l[:, 1]) if l.shape[1] == 2 else np.sqrt(np.einsum("ij,ij->i", l, l))
    )
    rp = assembly.r[assembly.contacts[:, 0]]
    rq = assembly.r[assembly.contacts[:, 1]]
    return rp + rq - length, rp, rq


class ContactLaw:
    """Base of the contact laws (frozen dataclasses, one per law; ``name`` in :data:`LAWS`).

    Subclasses define :meth:`evaluate`; :meth:`state` applies it to an assembly.
    """

    name: ClassVar[str] = ""
    #: whether the law produces forces from the overlaps (False: ``linear``)
    force_law: ClassVar[bool] = True
    #: whether the law has a tangential stiffness
    frictional: ClassVar[bool] = False
    #: dimensions the law applies to
    dimensions: ClassVar[tuple] = (2, 3)

    def evaluate(self, overlap, r_p, r_q):
        """``(fn, kn, kt)`` (M,) of contacts with overlaps ``delta`` > 0 between radii
        ``r_p``, ``r_q`` (no check of the sign: :meth:`state` zeroes the open contacts)."""
        raise NotImplementedError

    def energy(self, overlap, r_p, r_q):
        """(M,) elastic energy of the normal deformation (force laws), ``int fn d delta``."""
        raise NotImplementedError

    def check_dimension(self, dim):
        """Raise ContactLawError unless the law applies to ``dim``-dimensional assemblies."""
        if dim not in self.dimensions:
            raise ContactLawError(
                f"contact law '{self.name}' is a law of spheres (3D): Mindlin's tangential "
                "stiffness has no 2D counterpart; use 'hertz' (the sphere formula on the "
                "disks) or 'linear' in 2D"
            )

    def state(self, assembly):
        """Per-contact ``kn``, ``kt``, ``fn`` of ``assembly`` from its geometry.

        Parameters
        ----------
        assembly : Assembly
            Radii and branch vectors give the overlaps ``delta = r_p + r_q - |l|``.

        Returns
        -------
        ContactState
            Contacts with ``delta <= 0`` get ``fn = kn = kt = 0`` (counted in ``n_open``).
        """
        self.check_dimension(assembly.dim)
        overlap, rp, rq = _overlaps(assembly)
        touch = overlap > 0
        d = np.where(touch, overlap, 0.0)
        fn, kn, kt = self.evaluate(d, rp, rq)
        zero = np.zeros(len(d))
        fn, kn, kt = (np.where(touch, v, zero) for v in (fn, kn, kt))
        return ContactState(
            kn=kn, kt=kt, fn=fn, overlap=overlap, n_open=int((~touch).sum()), fn_source="law"
        )

    def parameters(self):
        """The law's parameters as a dict (name -> float)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_dict(self):
        """The law, its parameters and their units, for an assembly's ``meta``."""
        return {"name": self.name, **self.parameters(), "units": self.units}

    units: ClassVar[str] = ""

    def pressure_unit(self, mean_diameter, dim):
        """The pressure scale ``P0`` of the law for grains of diameter ``D`` in ``d``
        dimensions (the reduced pressure is ``p / P0``)."""
        raise ContactLawError(f"contact law '{self.name}' has no pressure scale")


@dataclass(frozen=True, eq=False)
class Linear(ContactLaw):
    """Linear springs (eq. 4): ``kn``, ``kt`` given, or the assembly's own when None.

    The law produces no force: ``fn`` is the assembly's ``fn`` when it has one (a file from a
    simulation), else zeros.
    """

    kn: float | None = None
    kt: float | None = None

    name: ClassVar[str] = "linear"
    force_law: ClassVar[bool] = False
    frictional: ClassVar[bool] = True
    units: ClassVar[str] = "kn, kt in force per length (N/m for SI); no force from the law"

    def __post_init__(self):
        if self.kn is not None:
            object.__setattr__(self, "kn", _number(self.name, "kn", self.kn, low=0.0))
        if self.kt is not None:
            object.__setattr__(
                self, "kt", _number(self.name, "kt", self.kt, low=0.0, low_open=False)
            )

    def evaluate(self, overlap, r_p, r_q):
        overlap, _rp, _rq = _broadcast(overlap, r_p, r_q)
        kn = np.full(overlap.shape, 1.0 if self.kn is None else self.kn)
        kt = np.full(overlap.shape, 0.5 if self.kt is None else self.kt)
        return np.zeros(overlap.shape), kn, kt

    def state(self, assembly):
        overlap, _rp, _rq = _overlaps(assembly)
        kn, kt = assembly.contact_stiffness()
        if self.kn is not None:
            kn = np.full(len(kn), self.kn)
        if self.kt is not None:
            kt = np.full(len(kt), self.kt)
        fn = getattr(assembly, "fn", None)
        source = "none" if fn is None else "file"
        fn = np.zeros(len(kn)) if fn is None else np.array(fn, float)
        return ContactState(kn=kn, kt=kt, fn=fn, overlap=overlap, n_open=0, fn_source=source)


@dataclass(frozen=True, eq=False)
class Harmonic(ContactLaw):
    """Soft spheres ``U = eps/2 (1 - r/sigma)^2``, ``sigma = r_p + r_q`` (frictionless).

    ``fn = eps delta / sigma^2``, ``kn = eps / sigma^2``, ``kt = 0``.
    """

    epsilon: float = 1.0

    name: ClassVar[str] = "harmonic"
    units: ClassVar[str] = (
        "epsilon an energy (J for SI): fn in energy per length (N), kn in energy per "
        "length^2 (N/m)"
    )

    def __post_init__(self):
        object.__setattr__(self, "epsilon", _number(self.name, "epsilon", self.epsilon, low=0.0))

    def evaluate(self, overlap, r_p, r_q):
        overlap, r_p, r_q = _broadcast(overlap, r_p, r_q)
        sigma = r_p + r_q
        kn = self.epsilon / (sigma * sigma)
        return kn * overlap, kn, np.zeros(kn.shape)

    def energy(self, overlap, r_p, r_q):
        overlap, r_p, r_q = _broadcast(overlap, r_p, r_q)
        sigma = r_p + r_q
        return 0.5 * self.epsilon * (overlap / sigma) ** 2

    def pressure_unit(self, mean_diameter, dim):
        """``P0 = eps / D^d``: the mean contact stiffness ``eps / D^2`` per ``D^(d-2)``."""
        return self.epsilon / mean_diameter**dim


@dataclass(frozen=True, eq=False)
class Hertz(ContactLaw):
    """Frictionless Hertz contacts of identical grains (Young's modulus ``young``, Poisson's
    ratio ``poisson``).

    ``fn = 4/3 E* sqrt(R*) delta^(3/2)``, ``kn = 2 E* a`` with ``a = sqrt(R* delta)``,
    ``kt = 0``; ``E* = E / (2 (1 - nu^2))``, ``R* = r_p r_q / (r_p + r_q)``.  In 2D, the
    sphere formula on the disks (module docstring).
    """

    young: float
    poisson: float

    name: ClassVar[str] = "hertz"
    units: ClassVar[str] = (
        "young in pressure units (Pa for SI) with lengths in m: fn in N, kn in N/m"
    )

    def __post_init__(self):
        object.__setattr__(self, "young", _number(self.name, "young", self.young, low=0.0))
        object.__setattr__(
            self, "poisson", _number(self.name, "poisson", self.poisson, low=-1.0, high=0.5)
        )

    @property
    def effective_modulus(self):
        """``E* = E / (2 (1 - nu^2))`` (``1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2``)."""
        return self.young / (2.0 * (1.0 - self.poisson**2))

    @property
    def shear_modulus(self):
        """``G = E / (2 (1 + nu))``."""
        return self.young / (2.0 * (1.0 + self.poisson))

    @property
    def effective_shear_modulus(self):
        """``G* = G / (2 (2 - nu))`` (``1/G* = (2 - nu1)/G1 + (2 - nu2)/G2``)."""
        return self.shear_modulus / (2.0 * (2.0 - self.poisson))

    def contact_radius(self, overlap, r_p, r_q):
        """``a = sqrt(R* delta)``, ``R* = r_p r_q / (r_p + r_q)``."""
        return np.sqrt(r_p * r_q / (r_p + r_q) * overlap)

    def evaluate(self, overlap, r_p, r_q):
        overlap, r_p, r_q = _broadcast(overlap, r_p, r_q)
        kn = 2.0 * self.effective_modulus * self.contact_radius(overlap, r_p, r_q)
        # 4/3 E* sqrt(R*) delta^(3/2) = (2/3) kn delta
        return (2.0 / 3.0) * kn * overlap, kn, np.zeros(kn.shape)

    def energy(self, overlap, r_p, r_q):
        # 8/15 E* sqrt(R*) delta^(5/2) = (2/5) fn delta
        fn, _kn, _kt = Hertz.evaluate(self, overlap, r_p, r_q)
        return 0.4 * fn * overlap

    def pressure_unit(self, mean_diameter, dim):
        """``P0 = E* D^(3-d)``: ``E*`` in 3D, ``E* D`` (force per length) in 2D."""
        return self.effective_modulus * mean_diameter ** (3 - dim)


@dataclass(frozen=True, eq=False)
class HertzMindlin(Hertz):
    """Hertz normal contacts with Mindlin's no-slip tangential stiffness (spheres, 3D).

    ``kn``, ``fn`` as :class:`Hertz`; ``kt = 8 G* a``, ``G* = G / (2 (2 - nu))``,
    ``G = E / (2 (1 + nu))``: ``kt / kn = 2 (1 - nu) / (2 - nu)``.
    """

    name: ClassVar[str] = "hertz-mindlin"
    frictional: ClassVar[bool] = True
    dimensions: ClassVar[tuple] = (3,)
    units: ClassVar[str] = (
        "young in pressure units (Pa for SI) with lengths in m: fn in N, kn and kt in N/m"
    )

    def evaluate(self, overlap, r_p, r_q):
        overlap, r_p, r_q = _broadcast(overlap, r_p, r_q)
        fn, kn, _kt = Hertz.evaluate(self, overlap, r_p, r_q)
        a = self.contact_radius(overlap, r_p, r_q)
        return fn, kn, 8.0 * self.effective_shear_modulus * a


#: name -> class of every contact law
_CLASSES = {cls.name: cls for cls in (Linear, Harmonic, Hertz, HertzMindlin)}
#: the names of the contact laws
LAWS = tuple(_CLASSES)


def contact_law(name, **params):
    """The contact law ``name`` with ``params``.

    Parameters
    ----------
    name : {"linear", "harmonic", "hertz", "hertz-mindlin"}
    **params
        ``linear``: ``kn``, ``kt`` (default: the assembly's own); ``harmonic``:
        ``epsilon`` (default 1); ``hertz``, ``hertz-mindlin``: ``young`` (> 0) and
        ``poisson`` (in (-1, 0.5)), both required.

    Returns
    -------
    ContactLaw

    Raises
    ------
    ContactLawError
        An unknown name or parameter, a missing or bad value.

    Examples
    --------
    >>> law = contact_law("hertz", young=70e9, poisson=0.2)
    >>> round(law.effective_modulus / 1e9, 3)
    36.458
    """
    if isinstance(name, ContactLaw):
        if params:
            raise ContactLawError("give the parameters of a contact law object when making it")
        return name
    cls = _CLASSES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ContactLawError(f"unknown contact law {name!r}: choose one of {', '.join(LAWS)}")
    accepted = [f.name for f in fields(cls)]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ContactLawError(
            f"{name}: unknown parameter '{unknown[0]}' (accepted: {', '.join(accepted)})"
        )
    missing = [f.name for f in fields(cls) if f.name not in params and f.default is MISSING]
    if missing:
        raise ContactLawError(f"{name}: parameter '{missing[0]}' is required")
    return cls(**params)


def law_from_meta(meta):
    """The contact law recorded in an assembly's ``meta["contact_law"]`` by
    :meth:`ContactLaw.to_dict` (an object with the law's ``name`` and parameters), or None.

    Any other entry (a bare name written by another program) records no parameters: it is
    not taken as a law, and the file's own springs and forces are used.
    """
    entry = meta.get("contact_law") if isinstance(meta, dict) else None
    if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
        return None
    params = {k: v for k, v in entry.items() if k not in ("name", "units")}
    return contact_law(entry["name"], **params)


def apply_law(assembly, law):
    """``assembly`` with the contact stiffnesses and forces of ``law``.

    Parameters
    ----------
    assembly : Assembly
    law : ContactLaw

    Returns
    -------
    Assembly, ContactState
        The assembly with per-contact ``kn``, ``kt``, ``fn`` of the law and
        ``meta["contact_law"]``; a force law's open contacts (``delta <= 0``: no force, no
        stiffness) are dropped, and counted in the state's ``n_open``.
    """
    import dataclasses

    state = law.state(assembly)
    keep = state.kn > 0
    fn = state.fn if (law.force_law or state.fn_source == "file") else None
    meta = {**assembly.meta, "contact_law": law.to_dict()}
    changes = {"kn": state.kn[keep], "kt": state.kt[keep], "meta": meta}
    changes["fn"] = None if fn is None else fn[keep]
    if not keep.all():
        changes.update(contacts=assembly.contacts[keep], shift=assembly.shift[keep])
        if assembly.normal is not None:
            changes["normal"] = assembly.normal[keep]
    return dataclasses.replace(assembly, **changes), state
