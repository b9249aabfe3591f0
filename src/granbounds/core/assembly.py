"""The assembly: particles and bonded contacts in a periodic cell, and its ``.npz`` file.

The file format (docs/guide/formats.rst) holds the arrays ``box`` (d,), ``x`` (N, d), ``r`` (N,),
``contacts`` (M, 2) int, ``shift`` (M, d) int and, optionally, ``normal`` (M, d), ``kn`` and
``kt`` (scalar or (M,)), ``fn`` (M,) and ``meta`` (a JSON string).  The dimension ``d`` (2:
disks in a rectangular cell, 3: spheres in a rectangular box) is the length of ``box``.
Every command reads and writes it.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import AssemblyError, AssemblyFileError
from .arrays import (
    cell_array,
    check_duplicates,
    float_array,
    int_array,
    into_cell,
    stiffness_array,
    vector_lengths,
)
from .bond_lengths import check_bond_lengths
from .cell import (
    branch_vectors,
    cell_lengths,
    cell_matrix,
    cell_volume,
    fractional,
    is_matrix,
    rot90,
)
from .clusters import load_bearing_clusters
from .files import atomic_write_bytes
from .limits import JSONLimitError, load_json
from .npzfile import REQUIRED_ARRAYS, read_npz


@dataclass(frozen=True)
class Removal:
    """What was taken out of an assembly before analysis, and why.

    Indices refer to the particles and contacts of the assembly as given.
    """

    rattlers: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    cluster_particles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    cluster_contacts: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    n_clusters: int = 0
    #: clusters kept that span the cell (more than one: interpenetrating 3D networks)
    spanning_clusters: int = 1

    @property
    def n_removed(self):
        return len(self.rattlers) + len(self.cluster_particles)

    def to_dict(self):
        return {
            "rattlers": {
                "count": int(len(self.rattlers)),
                "reason": "particles without contacts carry no load",
                "particles": self.rattlers.tolist(),
            },
            "clusters": {
                "count": int(self.n_clusters),
                "reason": "groups of bonded particles not joined to the load-bearing network",
                "particles": self.cluster_particles.tolist(),
                "contacts": self.cluster_contacts.tolist(),
            },
            "kept": {
                "spanning_clusters": int(self.spanning_clusters),
                "reason": (
                    "every cluster that spans the cell in every direction carries load; "
                    "interpenetrating networks share no contact, so their moduli add"
                ),
            },
        }


@dataclass(frozen=True, eq=False)
class Assembly:
    """Particles and bonded contacts in a periodic rectangular cell (docs/theory/cell.rst).

    Disks in a periodic cell (``d = 2``) or spheres in a periodic box (``d = 3``); the
    dimension is the length of ``box``.

    Parameters
    ----------
    box : (d,) or (d, d) array
        Cell side lengths ``(Lx, Ly)`` or ``(Lx, Ly, Lz)``, all > 0 (a rectangular cell); or
        a sheared (triclinic) cell as the (d, d) matrix ``H`` whose columns are the cell
        vectors, right-handed (``det H > 0``).  A diagonal ``H`` is stored as its diagonal.
    x : (N, d) array
        Particle centres.
    r : (N,) array
        Particle radii, > 0.
    contacts : (M, 2) int array
        Particle pairs ``(p, q)``.
    shift : (M, d) int array
        Periodic image of ``q`` seen from ``p``: ``l = x[q] + H shift - x[p]``
        (``x[q] + shift * box - x[p]`` in a rectangular cell).
    normal : (M, d) array, optional
        Unit contact normals (for non-disk shapes); default ``l / |l|``.
    kn, kt : float or (M,) array
        Normal and tangential contact stiffness (eq. 4), ``kn > 0``, ``kt >= 0``.
    meta : dict
        Free-form description (generator, seed, parameters).
    fn : (M,) array, optional
        Normal contact force, compressive positive (a packing under load); None when the
        assembly carries no forces.
    """

    box: np.ndarray
    x: np.ndarray
    r: np.ndarray
    contacts: np.ndarray
    shift: np.ndarray
    normal: np.ndarray | None = None
    kn: np.ndarray | float = 1.0
    kt: np.ndarray | float = 0.5
    meta: dict = field(default_factory=dict)
    fn: np.ndarray | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        box, dim = cell_array("box", self.box)
        # the dimension is the length of box: name it when another array disagrees
        why = f" to match 'box' of shape {box.shape}"
        x = float_array("x", self.x, (None, dim), why=why)
        n = len(x)
        if n == 0:
            raise AssemblyError("the assembly has no particles (array 'x' is empty)")
        r = float_array("r", self.r, (n,))
        if (r <= 0).any():
            i = int(np.argmax(r <= 0))
            raise AssemblyError(f"array 'r' must be > 0, got {r[i]} at particle {i}")
        contacts = int_array("contacts", self.contacts, (None, 2))
        m = len(contacts)
        shift = int_array("shift", self.shift, (m, dim), why=why)
        out = (contacts < 0) | (contacts >= n)
        if out.any():
            c, k = (int(v) for v in np.argwhere(out)[0])
            raise AssemblyError(
                f"array 'contacts' index {contacts[c, k]} at contact {c} is out of range "
                f"for {n} particles"
            )
        x, shift = into_cell(x, box, contacts, shift)
        self_bond = (contacts[:, 0] == contacts[:, 1]) & (shift == 0).all(axis=1)
        if self_bond.any():
            c = int(np.argmax(self_bond))
            raise AssemblyError(
                f"contact {c} bonds particle {contacts[c, 0]} to itself in the same image"
            )
        check_duplicates(contacts, shift)
        set_(self, "box", box)
        set_(self, "x", x)
        set_(self, "r", r)
        set_(self, "contacts", contacts)
        set_(self, "shift", shift)
        if self.normal is not None:
            normal = float_array("normal", self.normal, (m, dim), "M", why)
            length = vector_lengths(normal)
            bad = np.abs(length - 1.0) > 1e-6
            if bad.any():
                c = int(np.argmax(bad))
                raise AssemblyError(
                    f"array 'normal' must hold unit vectors, got length {length[c]:.6g} "
                    f"at contact {c}"
                )
            set_(self, "normal", normal / length[:, None])
        length = vector_lengths(self.branch_vectors) if m else np.zeros(0)
        if self.normal is None and (length == 0).any():
            c = int(np.argmax(length == 0))
            raise AssemblyError(f"contact {c} has a zero branch vector (coincident centres)")
        set_(self, "kn", stiffness_array("kn", self.kn, m, allow_zero=False))
        set_(self, "kt", stiffness_array("kt", self.kt, m, allow_zero=True))
        if self.fn is not None:
            set_(self, "fn", float_array("fn", self.fn, (m,), "M", " (one per contact)"))
        meta = self.meta
        if isinstance(meta, str | bytes):
            try:
                meta = load_json(meta)
            except JSONLimitError as exc:
                raise AssemblyError(f"'meta' is refused: {exc}") from None
            except ValueError as exc:
                raise AssemblyError(f"'meta' is not valid JSON: {exc}") from None
        if not isinstance(meta, dict):
            raise AssemblyError(f"'meta' must be a JSON object, got {type(meta).__name__}")
        set_(self, "meta", dict(meta))

    @classmethod
    def from_pairs(cls, x, r, pairs, box, *, kn=1.0, kt=0.5, normal=None, meta=None):
        """An assembly from positions, radii and bonded pairs, images by minimum image.

        Each pair ``(p, q)`` bonds ``p`` to the image of ``q`` nearest to it: the integer
        shift is ``s = -round((x_q - x_p) / L)``, so ``l = x_q + s L - x_p`` is the
        shortest branch vector.  For a contact that is not the shortest connection of its
        particles (cells a few particles wide), build :class:`Assembly` with explicit
        ``shift`` instead.

        Parameters
        ----------
        x : (N, d) array
            Particle centres (any image), ``d = 2`` or ``3``.
        r : (N,) array
            Radii, > 0.
        pairs : (M, 2) int array
            Bonded particle pairs.
        box : (d,) or (d, d) array
            Cell side lengths ``(Lx, Ly[, Lz])``, or the cell matrix (as :class:`Assembly`).
        kn, kt : float or (M,) array
            Contact stiffnesses (eq. 4).
        normal : (M, d) array, optional
            Unit contact normals (non-spherical shapes).
        meta : dict, optional

        Raises
        ------
        AssemblyError
            Bad arrays (as :class:`Assembly`), or a pair whose nearest image is ambiguous:
            its shortest branch vector is not shorter than half the cell along an axis.
        """
        box, dim = cell_array("box", box)
        x = float_array("x", x, (None, dim), why=f" to match 'box' of shape {box.shape}")
        pairs = int_array("pairs", pairs, (None, 2))
        out = (pairs < 0) | (pairs >= len(x))
        if out.any():
            c, k = (int(v) for v in np.argwhere(out)[0])
            raise AssemblyError(
                f"array 'pairs' index {pairs[c, k]} at pair {c} is out of range for "
                f"{len(x)} particles"
            )
        d = fractional(x[pairs[:, 1]] - x[pairs[:, 0]], box)
        shift = -np.round(d).astype(np.int64)
        reach = np.abs(d + shift)  # per cell vector, at most 1/2
        ambiguous = (reach >= 0.5 - 1e-9).any(axis=1)
        if ambiguous.any():
            c = int(np.argmax(ambiguous))
            raise AssemblyError(
                f"pair {c} {pairs[c].tolist()}: its nearest image is ambiguous (the particles "
                "are half a cell apart); give the image shifts explicitly: Assembly(..., "
                "shift=...)"
            )
        return cls(
            box=box,
            x=x,
            r=r,
            contacts=pairs,
            shift=shift,
            normal=normal,
            kn=kn,
            kt=kt,
            meta={} if meta is None else meta,
        )

    def __repr__(self):
        stiffness = []
        for name in ("kn", "kt"):
            v = getattr(self, name)
            stiffness.append(
                f"{name}={float(v):g}" if np.ndim(v) == 0 else f"{name}=[{v.min():g}..{v.max():g}]"
            )
        if self.is_sheared:
            box = "[" + ", ".join(" ".join(f"{v:g}" for v in col) for col in self.cell.T) + "]"
        else:
            box = " x ".join(f"{v:g}" for v in self.box)
        return (
            f"Assembly({self.dim}D, {self.n_particles} particles, {self.n_contacts} contacts, "
            f"box {box}, Gamma {self.coordination_number:.4g}, {', '.join(stiffness)})"
        )

    # -- sizes and derived geometry ---------------------------------------------------------
    @property
    def n_particles(self):
        return len(self.x)

    @property
    def n_contacts(self):
        return len(self.contacts)

    @property
    def dim(self):
        """Dimension ``d`` of the cell: 2 (disks) or 3 (spheres)."""
        return len(self.box)

    @property
    def is_sheared(self):
        """True for a sheared (triclinic) cell, given as a (d, d) matrix."""
        return is_matrix(self.box)

    @property
    def cell(self):
        """(d, d) matrix ``H`` of the cell vectors (columns; ``diag(box)`` if rectangular)."""
        return cell_matrix(self.box)

    @property
    def area(self):
        """Measure of the cell: its area in 2D, its volume in 3D (what tensors are per)."""
        return cell_volume(self.box)

    @property
    def volume(self):
        """Measure of the cell (the same number as :attr:`area`, named for 3D)."""
        return self.area

    @cached_property
    def branch_vectors(self):
        """(M, d) branch vectors ``l_c`` from p to the bonded image of q (sec. 2)."""
        return branch_vectors(self.x, self.box, self.contacts, self.shift)

    @cached_property
    def normals(self):
        """(M, d) unit contact normals ``n_c`` (given, or ``l_c / |l_c|`` for disks)."""
        if self.normal is not None:
            return self.normal
        l = self.branch_vectors
        return l / vector_lengths(l)[:, None]

    @property
    def tangents(self):
        """(M, 2) unit tangents ``t_c = rot90(n_c)`` (2D only: in 3D the tangent plane has
        no preferred direction)."""
        if self.dim != 2:
            raise AssemblyError("contact tangents are defined in 2D only (use the normals)")
        return rot90(self.normals)

    def contact_stiffness(self):
        """Per-contact ``(kn, kt)`` as two (M,) arrays."""
        m = self.n_contacts
        return np.broadcast_to(self.kn, (m,)).copy(), np.broadcast_to(self.kt, (m,)).copy()

    @cached_property
    def degree(self):
        """(N,) number of contacts of every particle."""
        return np.bincount(self.contacts.ravel(), minlength=self.n_particles)

    @property
    def coordination_number(self):
        """``Gamma = 2M/N`` over the particles that have contacts (sec. 2)."""
        n = int((self.degree > 0).sum())
        return 2.0 * self.n_contacts / n if n else 0.0

    @property
    def solid_fraction(self):
        """``eta = sum(pi r^2) / A`` (2D) or ``sum(4/3 pi r^3) / V`` (3D)."""
        if self.dim == 3:
            return float(4.0 / 3.0 * np.pi * np.sum(self.r**3) / self.area)
        return float(np.pi * np.sum(self.r**2) / self.area)

    @property
    def stiffness_ratio(self):
        """``lambda = kt/kn`` when both are scalars, else None."""
        if np.ndim(self.kn) == 0 and np.ndim(self.kt) == 0:
            return float(self.kt) / float(self.kn)
        return None

    # -- changed copies ---------------------------------------------------------------------
    def in_cell_units(self):
        """The same assembly scaled by a power of two so the longer cell side is in [1, 2).

        The scaling is exact in floating point (only exponents change).  In 2D the moduli
        are force per length, like ``kn``, so they do not depend on the scale: analyses run
        on this copy, where a cell of size 1e-160 (areas below the normal floating-point
        range) or 1e155 (products of branch vectors overflow) is an ordinary one.

        Returns
        -------
        Assembly
            ``self`` when no scaling is needed (or the cell is not 2D, where moduli would
            scale: see :meth:`in_units`); else a copy (not validated again: scaling keeps
            every property checked) with ``box``, ``x`` and ``r`` scaled.
        """
        if len(self.box) != 2:
            return self
        return self.in_units(stiffness=False)[0]

    def in_units(self, stiffness=True):
        """The same assembly in units where the longer cell side and the largest ``kn`` lie
        in [1, 2), by powers of two (exact in floating point: only exponents change).

        A modulus (force per length^(d-1)) of the copy is ``2^(j + (2 - d) k)`` times the
        assembly's, a couple stiffness ``2^(j + 2 k)`` times: every analysis runs in these
        units, so that positions and stiffnesses anywhere in the floating-point range give
        the same moduli, scaled exactly.

        Returns
        -------
        Assembly, int, int
            The copy (``self`` when no scaling is needed; not validated again), the length
            exponent ``k`` and the stiffness exponent ``j``.
        """
        k = 1 - int(np.frexp(cell_lengths(self.box).max())[1])
        j = 0
        if stiffness:
            top = float(np.max(self.kn))
            j = 1 - int(np.frexp(top)[1]) if top > 0 and math.isfinite(top) else 0
        if k == 0 and j == 0:
            return self, 0, 0
        scaled = copy.copy(self)
        if k:
            for name in ("box", "x", "r"):
                object.__setattr__(scaled, name, np.ldexp(getattr(self, name), k))
            scaled.__dict__.pop("branch_vectors", None)
        if j:
            for name in ("kn", "kt"):
                value = np.ldexp(np.asarray(getattr(self, name), dtype=float), j)
                object.__setattr__(scaled, name, float(value) if value.ndim == 0 else value)
        if self.fn is not None:
            # a force is a stiffness times a length (kn delta): it scales with both
            object.__setattr__(scaled, "fn", np.ldexp(self.fn, k + j))
        return scaled, k, j

    def deformed(self, F):
        """The assembly carried by the homogeneous deformation ``F`` (d, d), ``det F > 0``:
        centres ``F x`` and cell ``F H``, the same contacts and image shifts, so every branch
        vector becomes ``F l``; radii, stiffnesses and forces are kept.  A rectangular cell
        becomes a sheared one unless ``F`` is diagonal."""
        F = np.asarray(F, dtype=float)
        if F.shape != (self.dim, self.dim):
            raise AssemblyError(f"F must be a {self.dim}x{self.dim} matrix, got {F.shape}")
        return dataclasses.replace(self, box=F @ self.cell, x=self.x @ F.T)

    def with_stiffness(self, kn=None, kt=None):
        """A copy with ``kn`` and/or ``kt`` replaced (scalars or (M,) arrays)."""
        return dataclasses.replace(
            self,
            kn=self.kn if kn is None else kn,
            kt=self.kt if kt is None else kt,
        )

    def subset(self, keep_particles):
        """The assembly restricted to ``keep_particles`` (bool (N,)) and contacts among them.

        Returns
        -------
        Assembly, (M,) bool array of the contacts kept
        """
        keep = np.asarray(keep_particles, bool)
        new_index = np.cumsum(keep) - 1
        keep_c = keep[self.contacts].all(axis=1)

        def per_contact(v):
            return v if np.ndim(v) == 0 else v[keep_c]

        sub = type(self)(
            box=self.box,
            x=self.x[keep],
            r=self.r[keep],
            contacts=new_index[self.contacts[keep_c]],
            shift=self.shift[keep_c],
            normal=None if self.normal is None else self.normal[keep_c],
            kn=per_contact(self.kn),
            kt=per_contact(self.kt),
            meta=self.meta,
            fn=None if self.fn is None else self.fn[keep_c],
        )
        if self.__dict__.get("_planar", False):
            sub.__dict__["_planar"] = True  # part of a planar drawing is planar
        return sub, keep_c

    def check_planar(self):
        """Raise :class:`~granbounds.errors.TopologyError` if two contacts cross.

        Every contact is tested, also those of clusters :meth:`without_rattlers` would drop
        (a crossing anywhere means the assembly is broken).  The test runs once per
        assembly; copies made by :meth:`subset` inherit its result.
        """
        if len(self.box) != 2:
            return  # contacts of a 3D network do not cross: planarity is a 2D notion
        if not self.__dict__.get("_planar", False):
            from .crossings import check_no_crossings

            check_no_crossings(self)
            self.__dict__["_planar"] = True

    def without_rattlers(self, check_planar=True, allow_long_bonds=False):
        """Remove particles without contacts and clusters not joined to a spanning network.

        The load-bearing network is every cluster of bonded particles that spans the cell
        in every direction (in 3D several networks can interpenetrate without a contact:
        all are kept, and their moduli add; :mod:`granbounds.core.clusters`), or the
        largest cluster if none does; particles with no contact (rattlers) and every other
        cluster are removed and reported, never silently.

        Parameters
        ----------
        check_planar : bool
            First refuse crossing contacts anywhere in the assembly (:meth:`check_planar`):
            a second network overlaid on the first, or a cluster laid across it, is a
            broken assembly, not a detached cluster to drop.
        allow_long_bonds : bool
            3D: accept bonds longer than 3 times the sum of their radii (refused otherwise,
            :mod:`granbounds.core.bond_lengths`).

        Returns
        -------
        Assembly, Removal

        Raises
        ------
        TopologyError
            Two contacts cross (with ``check_planar``).
        AssemblyError
            A 3D bond is too long for its radii (without ``allow_long_bonds``).
        """
        if check_planar:
            self.check_planar()
        check_bond_lengths(self, allow_long_bonds)
        clusters = load_bearing_clusters(self.n_particles, self.contacts, self.shift)
        keep, labels = clusters.keep, clusters.labels
        rattler = self.degree == 0
        others = ~keep & ~rattler
        if keep.all():
            return self, Removal(spanning_clusters=clusters.n_spanning)
        sub, keep_c = self.subset(keep)
        removal = Removal(
            rattlers=np.flatnonzero(rattler),
            cluster_particles=np.flatnonzero(others),
            cluster_contacts=np.flatnonzero(~keep_c),
            n_clusters=int(len(np.unique(labels[others]))),
            spanning_clusters=clusters.n_spanning,
        )
        return sub, removal

    # -- file I/O ---------------------------------------------------------------------------
    def to_arrays(self):
        """The arrays of the ``.npz`` format as a dict."""
        arrays = {
            "box": self.box,
            "x": self.x,
            "r": self.r,
            "contacts": self.contacts,
            "shift": self.shift,
            "kn": np.asarray(self.kn),
            "kt": np.asarray(self.kt),
            "meta": np.asarray(json.dumps(self.meta, sort_keys=True)),
        }
        if self.normal is not None:
            arrays["normal"] = self.normal
        if self.fn is not None:
            arrays["fn"] = self.fn
        return arrays

    def save(self, path):
        """Write the assembly to ``path`` (``.npz``) atomically and reproducibly.

        The zip members carry a fixed time stamp, so the same assembly gives the same file
        bit for bit.
        """
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, value in self.to_arrays().items():
                info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                member = io.BytesIO()
                np.lib.format.write_array(member, np.asarray(value), allow_pickle=False)
                zf.writestr(info, member.getvalue())
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path):
        """Read an assembly from a ``.npz`` file.

        Only the members the format defines are read; each one's zip flags, compression
        method, ``.npy`` header and declared sizes are checked, and the memory the arrays
        need is compared with the memory available, before anything is inflated.

        Raises
        ------
        AssemblyFileError
            The file is missing, unreadable, not a regular file, not a ``.npz`` archive,
            lacks an array, or a member is encrypted, compressed by an unsupported method,
            corrupt or declares more data than it holds.
        AssemblyError
            An array has the wrong shape, dtype or value.
        MemoryLimitError
            The arrays need more memory than is available.
        """
        path = os.fspath(path)
        arrays = read_npz(path)
        missing = [k for k in REQUIRED_ARRAYS if k not in arrays]
        if missing:
            raise AssemblyFileError(f"{path}: missing array '{missing[0]}'")
        kwargs = {k: arrays[k] for k in REQUIRED_ARRAYS}
        for k in ("normal", "kn", "kt", "fn"):
            if k in arrays:
                kwargs[k] = arrays[k]
        if "meta" in arrays:
            meta = arrays["meta"]
            if meta.dtype.kind not in "US" or meta.ndim != 0:
                raise AssemblyFileError(f"{path}: array 'meta' must be a JSON string")
            meta = meta.item()
            kwargs["meta"] = meta.decode("utf-8", "replace") if isinstance(meta, bytes) else meta
        try:
            return cls(**kwargs)
        except AssemblyError as exc:
            raise type(exc)(f"{path}: {exc}") from None
