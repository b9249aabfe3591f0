"""What every reader shares: building the assembly from what a file gives, and its checks.

The text itself is read in chunks by :mod:`._text` (tables of numbers with their line
numbers).  :func:`build_assembly` turns particle positions and contact pairs read from any
format into an :class:`~granbounds.core.assembly.Assembly`: positions are wrapped into the
cell, when a file gives no image shifts every contact gets the minimum image of ``q`` seen
from ``p``, and particles that overlap more than any packing does are refused
(:func:`check_overlaps`).
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from ..core import arrays as assembly_module
from ..core.arrays import BOND_TOLERANCE, MAX_CELLS_AWAY, bond_spans, long_bond_text
from ..core.assembly import Assembly
from ..core.bond_lengths import LONG_BOND_RATIO
from ..core.cell import (
    cell_lengths,
    cell_widths,
    close_pairs,
    fractional,
    images,
    is_matrix,
    wrap,
)
from ..core.files import atomic_write_files
from ..core.limits import JSONLimitError, load_json
from ..errors import AssemblyError, AssemblyFileError, AssemblyWarning
from ._text import Block, Lines, Table, TextFile, csv_fields  # noqa: F401  (the readers' API)

#: a contact whose minimum-image branch vector is longer than this times r_p + r_q is
#: rejected: the rule every 3D analysis applies to bonds (granbounds.core.bond_lengths)
MAX_LENGTH_RATIO = LONG_BOND_RATIO
#: two particles overlapping by more than this fraction of the smaller radius are refused
MAX_OVERLAP = 0.5


def parse_meta(text, path, line, what):
    """The ``meta`` JSON object of a file's comment or title, its size and depth checked.

    Returns None when ``text`` is not valid JSON (the caller decides); a text nested too
    deep or too long is refused with an :class:`AssemblyFileError` naming the line.
    """
    try:
        return load_json(text)
    except JSONLimitError as exc:
        raise AssemblyFileError(f"{path}: line {line}: {what} is refused: {exc}") from None
    except ValueError:
        return None


def unique_names(names, path, line, what):
    """Refuse a column name given twice (the file would be read with one of them)."""
    seen = set()
    for name in names:
        if name in seen:
            raise AssemblyFileError(
                f"{path}: line {line}: column '{name}' appears twice in {what}"
            )
        seen.add(name)


def index_of_ids(ids, table, id_column_name):
    """Map of particle ids to 0-based indices, rejecting repeated ids.

    Returns a function ``lookup(values, contacts_table, name)`` that turns ids read from
    ``contacts_table`` into indices, raising on an id that is not a particle.
    """
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    same = sorted_ids[1:] == sorted_ids[:-1]
    if same.any():
        k = int(order[int(np.argmax(same)) + 1])
        raise table.error(k, f"{id_column_name} {ids[k]} appears twice")

    def lookup(values, contacts_table, name):
        pos = np.searchsorted(sorted_ids, values)
        pos_c = np.minimum(pos, len(sorted_ids) - 1)
        missing = (pos >= len(sorted_ids)) | (sorted_ids[pos_c] != values)
        if missing.any():
            k, c = (int(v) for v in np.argwhere(missing)[0])
            raise contacts_table.error(k, f"unknown {name} {values[k, c]} (no such particle)")
        return order[pos_c]

    return lookup


def check_radii(r, table, name="radius"):
    bad = ~(r > 0)
    if bad.any():
        k = int(np.argmax(bad))
        raise table.error(k, f"{name} must be > 0, got {r[k]}")


def check_box(box, path, source, lengths=(2, 3)):
    """``box`` as a float array of 2 (2D) or 3 (3D) lengths > 0 (``lengths``: allowed sizes),
    or, from 4 or 9 numbers (or a (d, d) array), a sheared cell: the matrix of cell vectors
    row by row (YADE's ``O.cell.hSize`` as printed; its columns are the cell vectors)."""
    box = np.asarray(box, float)
    if box.size in (4, 9) and box.ndim in (1, 2):
        d = 2 if box.size == 4 else 3
        H = box.reshape(d, d)
        if d not in lengths or not np.isfinite(H).all():
            raise AssemblyFileError(
                f"{path}: the cell {source} must be a finite {d}x{d} matrix of a "
                f"{'2D' if d == 2 else '3D'} cell, got {box.tolist()}"
            )
        det = float(np.linalg.det(H))
        if not det > 0:
            raise AssemblyFileError(
                f"{path}: the cell matrix {source} must have right-handed cell vectors (its "
                f"columns; det > 0), got det {det:.6g}"
            )
        return H if (H - np.diag(np.diag(H))).any() else np.diag(H).copy()
    if box.ndim != 1 or len(box) not in lengths or not np.isfinite(box).all() or (box <= 0).any():
        want = " or ".join({2: "two", 3: "three"}[k] for k in lengths)
        raise AssemblyFileError(
            f"{path}: the cell {source} must be {want} lengths > 0, got {np.asarray(box).tolist()}"
        )
    return box


def supports_3d():
    """Whether this granbounds builds 3D assemblies (``box`` of 3 lengths)."""
    return 3 in getattr(assembly_module, "DIMENSIONS", (2,))


def warn(message):
    """Report something kept or dropped while reading (:class:`AssemblyWarning`)."""
    warnings.warn(message, AssemblyWarning, stacklevel=3)


def choose_dimension(path, xy, z, r, cell, z_cell, box=None, dim=None):
    """2D or 3D, the cell and the positions of an assembly read from a file with z.

    The rule (documented in :mod:`granbounds.exchange`): ``dim`` when given; else 3D when
    the file is clearly 3D, its z coordinates spreading over at least the largest diameter
    (more than one layer of spheres), and 2D otherwise.  A 3D assembly needs the
    cell's z length (from ``box`` or the file).  A 2D assembly drops z (the centres
    projected on the x-y plane), with an :class:`AssemblyWarning` when z varies, and uses
    the first two lengths of a ``box`` of three (YADE's ``O.cell.size``), with a warning.

    Parameters
    ----------
    path : str
        The file, for messages.
    xy : (N, 2) array
        x and y relative to the cell origin.
    z : (N,) array or None
        z relative to the cell origin (None: the file has no z).
    r : (N,) array
    cell : (2,) or (3,) array or None
        The cell the file gives (None: it gives none).
    z_cell : float or None
        The cell's z length when the file gives one apart from ``cell``.
    box : array of 2 or 3 lengths, optional
        The cell given by the caller (``--box``), overriding the file's.
    dim : {None, 2, 3}

    Returns
    -------
    box : (d,) array
    x : (N, d) array
    """
    if box is not None:
        box = check_box(box, path, "given with --box")
    if cell is not None and np.size(cell) in (4, 9):
        cell = check_box(cell, path, "of the file")
    given = box if box is not None else cell
    if given is not None and is_matrix(given):  # a sheared cell fixes the dimension
        return _in_sheared_cell(path, xy, z, given, dim)
    spread = float(np.ptp(z)) if z is not None and len(z) else 0.0
    why = "--dim 2" if dim == 2 else "the particles lie in one layer; give --dim 3 for 3D"
    if dim is None:
        dim = 3 if z is not None and spread >= 2.0 * float(r.max(initial=0.0)) else 2
        if dim == 3 and (box is None or len(box) < 3):
            known = box is None and (z_cell is not None or (cell is not None and len(cell) == 3))
            if not known:
                raise AssemblyFileError(
                    f"{path}: the spheres fill a 3D region (z spreads over {spread:.6g}) but "
                    "the cell's z length is unknown: give --box LX LY LZ, or --dim 2 for a "
                    "2D analysis of the x-y projection"
                )
    if dim == 3:
        if z is None:
            raise AssemblyFileError(f"{path}: a 3D assembly needs a z coordinate per particle")
        if not supports_3d():
            raise AssemblyFileError(f"{path}: this granbounds reads 2D assemblies only")
        if box is not None and len(box) != 3:
            raise AssemblyFileError(f"{path}: a 3D cell needs three lengths: --box LX LY LZ")
        if box is None:
            if cell is not None and len(cell) == 3:
                box = cell
            elif cell is not None and z_cell is not None:
                box = np.array([cell[0], cell[1], z_cell])
            else:
                raise AssemblyFileError(
                    f"{path}: the cell's z length is unknown: give --box LX LY LZ"
                )
            box = check_box(box, path, "of the file")
        return box, np.column_stack([xy, z])
    if box is not None and len(box) == 3:
        warn(f"{path}: the 2D analysis uses LX LY of --box and ignores LZ = {box[2]:g} ({why})")
        box = box[:2]
    if box is None:
        if cell is None:
            raise AssemblyFileError(f"{path}: the periodic cell is unknown: give --box LX LY")
        box = check_box(np.asarray(cell)[:2], path, "of the file")
    if spread > 0.0:
        warn(
            f"{path}: z varies over {spread:.6g} (from {float(z.min()):.6g} to "
            f"{float(z.max()):.6g}); the 2D analysis uses the x-y projection of the centres "
            "(give --dim 3 for a 3D assembly)"
        )
    return box, np.asarray(xy, float)


def _in_sheared_cell(path, xy, z, H, dim):
    """:func:`choose_dimension` for a sheared cell ``H``: its size is the dimension."""
    d = len(H)
    if dim is not None and dim != d:
        raise AssemblyFileError(f"{path}: --dim {dim} with a {d}x{d} cell matrix")
    if d == 2:
        if z is not None and np.ptp(z) > 0:
            warn(f"{path}: the 2D cell drops z (the centres projected on the x-y plane)")
        return H, np.asarray(xy, float)
    if z is None:
        raise AssemblyFileError(f"{path}: a 3D assembly needs a z coordinate per particle")
    return H, np.column_stack([xy, z])


def minimum_image_shifts(x, box, r, contacts, table):
    """Integer shifts of the image of ``q`` nearest to ``p``, with the contacts checked.

    Parameters
    ----------
    x : (N, d) array
        Positions in the cell.
    box : (d,) or (d, d) array
    r : (N,) array
    contacts : (M, 2) int array
    table : Table
        Where the contacts came from, to name the line of a rejected contact.

    Returns
    -------
    (M, d) int array
        ``s`` with ``l = x[q] + H s - x[p]`` the shortest branch vector.

    Raises
    ------
    AssemblyFileError
        A contact bonds a particle to itself, its minimum image is ambiguous (branch vector
        at least half the shorter side of the cell) or it is longer than
        ``MAX_LENGTH_RATIO * (r_p + r_q)``.
    """
    p, q = contacts[:, 0], contacts[:, 1]
    d = x[q] - x[p]
    shift = -np.round(fractional(d, box)).astype(np.int64)
    l = d + images(shift, box)
    length = np.sqrt(np.einsum("ij,ij->i", l, l))
    # shorter than half the distance between opposite faces: the nearest image, uniquely
    half = 0.5 * float(cell_widths(box).min())
    self_bond = p == q
    if self_bond.any():
        k = int(np.argmax(self_bond))
        raise table.error(k, f"{table.what} bonds a particle to itself")
    ambiguous = length >= half * (1.0 - 1e-9)
    if ambiguous.any():
        k = int(np.argmax(ambiguous))
        raise table.error(
            k,
            f"{table.what} with an ambiguous periodic image: the shortest branch vector "
            f"({length[k]:.6g}) is not shorter than half the cell ({half:.6g}); give the "
            "image shifts explicitly",
        )
    too_long = length > MAX_LENGTH_RATIO * (r[p] + r[q])
    if too_long.any():
        k = int(np.argmax(too_long))
        raise table.error(
            k,
            f"{table.what} too long: the nearest images of its particles are "
            f"{length[k]:.6g} apart, more than {MAX_LENGTH_RATIO:g} (r_p + r_q) = "
            f"{MAX_LENGTH_RATIO * (r[p[k]] + r[q[k]]):.6g}",
        )
    return shift


def overlapping_pairs(x, r, box):
    """Pairs of particles overlapping by more than ``MAX_OVERLAP`` of the smaller radius.

    Particles are grouped in radius classes (a factor 2 each) so that the periodic k-d tree
    of each pair of classes is asked only for pairs that can overlap that much:
    ``|l| < r_p + r_q - MAX_OVERLAP min(r_p, r_q)``.

    Parameters
    ----------
    x : (N, d) array
        Positions in the cell.
    r : (N,) array
    box : (d,) or (d, d) array

    Returns
    -------
    pairs : (K, 2) int array
    overlap : (K,) array
        ``(r_p + r_q - |l|) / min(r_p, r_q)`` of each pair, > ``MAX_OVERLAP``.
    distance : (K,) array
        ``|l|``, the minimum-image distance of the centres.
    """
    from scipy.spatial import cKDTree

    level = np.floor(np.log2(r / r.min())).astype(np.int64)
    classes = [np.flatnonzero(level == c) for c in np.unique(level)]
    pairs, distance = [], []
    if is_matrix(box):  # a sheared cell: one search at the largest reach
        reach = 2 * r.max() - MAX_OVERLAP * r.min()
        i, j, v = close_pairs(x, box, min(reach, 0.49 * float(cell_widths(box).min())))
        classes = []
        pairs.append(np.column_stack([i, j]))
        distance.append(v)
    else:
        x = np.minimum(x, np.nextafter(box, 0.0))  # the tree wants [0, L) to the last bit
    trees = [cKDTree(x[k], boxsize=box) for k in classes]
    for a, ka in enumerate(classes):
        for b in range(a, len(classes)):
            kb = classes[b]
            reach = r[ka].max() + r[kb].max() - MAX_OVERLAP * min(r[ka].min(), r[kb].min())
            found = trees[a].sparse_distance_matrix(trees[b], reach, output_type="ndarray")
            i, j = ka[found["i"]], kb[found["j"]]
            keep = i < j if a == b else np.ones(len(i), bool)
            pairs.append(np.column_stack([i[keep], j[keep]]))
            distance.append(found["v"][keep])
    pairs = np.concatenate(pairs).astype(np.int64)
    distance = np.concatenate(distance)
    p, q = pairs[:, 0], pairs[:, 1]
    overlap = (r[p] + r[q] - distance) / np.minimum(r[p], r[q])
    bad = overlap > MAX_OVERLAP
    return pairs[bad], overlap[bad], distance[bad]


def check_overlaps(path, x, r, box, ids, id_name="particles"):
    """Refuse particles that overlap by more than ``MAX_OVERLAP`` of the smaller radius.

    No packing does (contacts overlap by a few percent of a radius); it is the mark of a
    cell read too small, e.g. a ``zlo zhi`` of half the height, which wraps particles onto
    each other.  A solid fraction alone cannot tell: overlapping disks of radius 0.6 on a
    unit square lattice fill 1.13 of the cell.  The message gives the count and the worst
    pair, by the ids of the file (``ids``, e.g. LAMMPS atom-IDs; ``id_name`` says what they
    are, or is a template ``"rows {} and {} (0-based)"``).
    """
    if len(r) < 2:
        return
    pairs, overlap, distance = overlapping_pairs(x, r, box)
    if len(pairs) == 0:
        return
    k = int(np.argmax(overlap))
    p, q = (int(v) for v in pairs[k])
    if "{}" in id_name:
        names = id_name.format(ids[p], ids[q])
    else:
        names = f"{id_name} {ids[p]} and {ids[q]}"
    cell = " x ".join(f"{v:.6g}" for v in cell_lengths(box))
    if is_matrix(box):
        cell = "with cell vectors of lengths " + cell
    raise AssemblyFileError(
        f"{os.fspath(path)}: {len(pairs)} pair{'s' if len(pairs) > 1 else ''} of particles "
        f"overlap by more than {MAX_OVERLAP:g} of the smaller radius, as no packing does; "
        f"the worst, {names}, by {overlap[k]:.3g} (centres "
        f"{distance[k]:.6g} apart, radii {r[p]:.6g} and {r[q]:.6g}): is the cell {cell} the "
        "true one? (a 'zlo zhi' or --box too short wraps particles onto each other; "
        "--allow-overlaps reads a network whose radii are no packing, e.g. a "
        "granbounds.random_network)"
    )


def _check_repeated(contacts, shift, table):
    """Refuse a bond listed twice, also as ``(q, p, -shift)``, naming both lines."""
    if len(contacts) < 2:
        return
    p, q, s = contacts[:, 0], contacts[:, 1], shift
    # canonical orientation: p < q, or p == q with the first non-zero shift component > 0
    nonzero = s != 0
    lead = np.where(nonzero.any(axis=1), s[np.arange(len(s)), np.argmax(nonzero, axis=1)], 0)
    flip = (p > q) | ((p == q) & (lead < 0))
    keys = np.column_stack(
        [np.where(flip, q, p), np.where(flip, p, q), np.where(flip[:, None], -s, s)]
    )
    order = np.lexsort(keys.T[::-1])
    same = (keys[order][1:] == keys[order][:-1]).all(axis=1)
    if same.any():
        i = int(np.argmax(same))
        first, second = sorted((int(order[i]), int(order[i + 1])))
        other = table.error(first, "").args[0].rsplit(":", 2)[-2].strip()
        raise table.error(second, f"the same {table.what} as {other} (listed twice)")


def build_assembly(
    path,
    box,
    x,
    r,
    contacts,
    contacts_table,
    shift=None,
    normal=None,
    kn=None,
    kt=None,
    meta=None,
    ids=None,
    id_name="particles",
    allow_overlaps=False,
    fn=None,
):
    """An :class:`Assembly` from positions and contacts read from a file (``fn``: the normal
    contact forces the file gives, compressive positive).

    Positions (already relative to the cell origin) are wrapped into the cell; given shifts
    are corrected for the wrapping, missing ones are the minimum image
    (:func:`minimum_image_shifts`); particles that overlap as no packing does are refused
    unless ``allow_overlaps`` (:func:`check_overlaps`; ``ids``, the file's id of each
    particle, and ``id_name`` name them).  Any remaining inconsistency is reported as an
    :class:`AssemblyFileError` naming ``path``.
    """
    x = np.asarray(x, float)
    with np.errstate(over="ignore", invalid="ignore"):
        far = ~(np.abs(fractional(x, box)) <= MAX_CELLS_AWAY)
    if far.any():
        i, k = (int(v) for v in np.argwhere(far)[0])
        raise AssemblyFileError(
            f"{os.fspath(path)}: particle {i} at {x[i].tolist()} lies more than 2^30 cell "
            f"lengths from the origin along {'xyz'[k]}: its place in the cell is lost to "
            "round-off"
        )
    x, image = wrap(x, box)
    contacts = np.asarray(contacts, np.int64).reshape(-1, 2)
    if shift is None:
        shift = minimum_image_shifts(x, box, r, contacts, contacts_table)
    else:
        # l = x_q + s L - x_p is unchanged by wrapping when s absorbs the images removed
        given = np.asarray(shift, np.int64)
        shift, span = bond_spans(x, image, box, contacts, given)
        long = ~(span <= 1.0 + BOND_TOLERANCE)
        if long.any():
            k, axis = (int(v) for v in np.argwhere(long)[0])
            raise contacts_table.error(
                k, f"{contacts_table.what} {long_bond_text(given[k], span[k, axis], axis)}"
            )
    _check_repeated(contacts, shift, contacts_table)
    if not allow_overlaps:
        check_overlaps(path, x, r, box, np.arange(len(r)) if ids is None else ids, id_name)
    return _assembly(path, box, x, r, contacts, shift, normal, kn, kt, meta, fn)


def _assembly(path, box, x, r, contacts, shift, normal, kn, kt, meta, fn=None):
    kwargs = {} if fn is None else {"fn": fn}
    if kn is not None:
        kwargs["kn"] = kn
    if kt is not None:
        kwargs["kt"] = kt
    try:
        return Assembly(
            box=box,
            x=x,
            r=r,
            contacts=contacts,
            shift=shift,
            normal=normal,
            meta=meta or {},
            **kwargs,
        )
    except AssemblyError as exc:
        raise AssemblyFileError(f"{os.fspath(path)}: {exc}") from None


def contact_forces(assembly, fields):
    """``fields`` checked as finite (M, d) contact forces of ``assembly`` (cell axes)."""
    f = np.asarray(fields, dtype=float)
    d = len(assembly.box)
    if f.shape != (assembly.n_contacts, d):
        raise AssemblyError(
            f"array 'fields' must have shape ({assembly.n_contacts}, {d}), one force per "
            f"contact, got shape {f.shape}"
        )
    bad = ~np.isfinite(f)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise AssemblyError(f"array 'fields' has a non-finite value at contact {k}")
    return f


def float_text(a):
    """Shortest text of every float that reads back to the same float64."""
    return np.char.mod("%.17g", np.asarray(a, float))


def rows_text(columns):
    """Lines of space-separated columns (each a (K,) array of str), one per row."""
    if not columns or len(columns[0]) == 0:
        return ""
    out = columns[0].astype(object)
    for c in columns[1:]:
        out = out + " " + c.astype(object)
    return "\n".join(out.tolist()) + "\n"


def collapse(values):
    """A per-contact stiffness (M,) as one float when every contact has the same value."""
    v = np.asarray(values, float)
    if v.ndim == 1 and len(v) and (v == v[0]).all():
        return float(v[0])
    return v


# -- files written as a pair ---------------------------------------------------------------------


def pair_id(*texts):
    """The id that ties the files of one output together: a hash of their contents.

    The same assembly gives the same id (files stay reproducible); two outputs of different
    assemblies almost surely differ.
    """
    import hashlib

    h = hashlib.sha256()
    for t in texts:
        h.update(t.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()[:16]


def check_pair(path, pid, companion, companion_pid):
    """Refuse a particles file and a contacts file written as parts of different outputs."""
    if pid is not None and companion_pid is not None and pid != companion_pid:
        raise AssemblyFileError(
            f"{path}: its contacts file {companion} belongs to another output (pair id "
            f"{companion_pid}, this file {pid}): one of the two was replaced without the "
            "other, e.g. by a write that failed half-way; write both again"
        )


def write_pair(path, text, companion, companion_text):
    """Write a particles file and its contacts file so that they change together.

    The contacts file is renamed first, the particles file last; a failure in between puts
    the old contacts file back (:func:`granbounds.core.files.replace_together`).

    Returns
    -------
    list of str
        ``[path, companion]``.
    """
    atomic_write_files([(companion, companion_text.encode("utf-8")), (path, text.encode("utf-8"))])
    return [os.fspath(path), os.fspath(companion)]


def tilted_cell(box, tilt, where):
    """LAMMPS's restricted triclinic cell from side lengths and tilt factors.

    The cell vectors are ``a = (lx, 0, 0)``, ``b = (xy, ly, 0)``, ``c = (xz, yz, lz)`` (the
    columns of the returned ``H``); ``box`` itself when every tilt is 0.

    Parameters
    ----------
    box : (d,) array
        ``lx ly [lz]``.
    tilt : sequence of 3 floats
        ``xy xz yz``.
    where : str
        The file and line, for the message of a 2D cell tilted out of its plane.
    """
    xy, xz, yz = (float(t) for t in tilt)
    if is_matrix(box) or not (xy or xz or yz):
        return box
    if len(box) == 2:
        if xz or yz:
            raise AssemblyFileError(
                f"{where}: the cell is tilted out of the plane (xz {xz:g}, yz {yz:g}) and "
                "the assembly is 2D: a 2D cell has the tilt xy only"
            )
        return np.array([[box[0], xy], [0.0, box[1]]])
    return np.array([[box[0], xy, xz], [0.0, box[1], yz], [0.0, 0.0, box[2]]])


def restricted_tilt(assembly):
    """``(xy, xz, yz)`` of a sheared assembly's cell in LAMMPS's restricted triclinic form
    (``a`` along x, ``b`` in the xy plane: an upper-triangular cell matrix), else
    AssemblyFileError."""
    H = assembly.cell
    if H[np.tril_indices(len(H), -1)].any():
        raise AssemblyFileError(
            "a LAMMPS file holds a restricted triclinic cell (a along x, b in the xy plane: "
            "an upper-triangular cell matrix); this cell is not one (rotate the assembly so "
            "that it is, or write another format)"
        )
    xz, yz = (float(H[0, 2]), float(H[1, 2])) if len(H) == 3 else (0.0, 0.0)
    return float(H[0, 1]), xz, yz


def contact_force_column(table, col, name="fn"):
    """The column ``name`` of a contacts table: the normal force of each contact,
    compressive positive (None without the column); finite, else an error naming the
    line."""
    if name not in col:
        return None
    fn = table.data[:, col[name]].copy()
    bad = ~np.isfinite(fn)
    if bad.any():
        k = int(np.argmax(bad))
        raise table.error(k, f"{name} (the normal contact force) must be finite, got {fn[k]}")
    return fn
