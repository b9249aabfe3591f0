"""LAMMPS dump files, local dumps and pair lists: the particles and contacts of a run.

Dump file (``.dump``)
    Snapshots of ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp pp pp``
    (three ``lo hi`` lines; x and y must be periodic, ``pp``) and ``ITEM: ATOMS <columns>``,
    one snapshot per output step.  The last snapshot is read (the final state of the run)
    unless ``frame`` (0-based, negative from the end, as in Python) or ``timestep`` (the
    value after ``ITEM: TIMESTEP``) names another; a file of several snapshots says which
    was read and how many it holds (:class:`~granbounds.errors.AssemblyWarning`).
    Columns are found by name: ``id`` (else the row number from 1), position ``x y`` or
    scaled ``xs ys`` (also unwrapped ``xu yu`` / ``xsu ysu``), and ``radius`` or
    ``diameter``; ``z`` (``zs``, ``zu``, ``zsu``) when present, for 3D.

Contacts
    come from a second file, either a local dump (``ITEM: NUMBER OF ENTRIES`` ... ``ITEM:
    ENTRIES c_1[1] c_1[2] ...``; the atom ids are the columns named ``batom1 batom2`` or
    ``patom1 patom2`` or ``id1 id2``, else the first two) or a plain pair list (``id1 id2
    [more columns]`` per line, ``#`` comments).  The snapshot of a local dump is the one of
    the same timestep as the particles (a dump's bonds may break or form during a run):
    a local dump without it is refused.  With a data file, whose state has no timestep,
    the last snapshot is read.  Atom ids always refer to the ``atom-ID`` / ``id`` of the
    particles.  A column named ``fn`` of a local dump is the normal force of each contact,
    compressive positive (name it so with ``dump_modify ... colname``; LAMMPS's own force
    columns differ in sign and meaning between computes).  A contacts file without entries
    gives an assembly without contacts and an :class:`~granbounds.errors.AssemblyWarning`.

Particles are numbered in the order of their atom ids (LAMMPS writes atoms in any order).
Every file is read in chunks (:mod:`._text`): a dump of many snapshots is scanned for its
``ITEM: TIMESTEP`` lines and only the snapshot read is parsed.
"""

from __future__ import annotations

import os
import re

import numpy as np

from ..errors import AssemblyFileError
from ._common import (
    build_assembly,
    check_radii,
    choose_dimension,
    contact_force_column,
    float_text,
    index_of_ids,
    parse_meta,
    restricted_tilt,
    rows_text,
    tilted_cell,
    unique_names,
    warn,
    write_pair,
)
from ._text import Block, Lines, Table, TextFile

_ITEM = re.compile(r"^[ \t]*ITEM:[ \t]*([^\n]*?)[ \t]*$", re.M)
_TIMESTEP = re.compile(r"^[ \t]*ITEM:[ \t]*TIMESTEP\b[^\n]*$", re.M)
_CONTENT = re.compile(r"^[ \t]*[^ \t\n][^\n]*$", re.M)
#: items of one snapshot (a handful; more cannot be a LAMMPS dump)
MAX_ITEMS = 100


def slab_thickness(cell, box):
    """The z length ``zhi - zlo`` of a file's cell (3 lengths) read as a 2D assembly
    (``box`` of 2), else None: the thickness a 3D code's stress of the slab is averaged over."""
    if cell is not None and len(cell) == 3 and len(box) == 2:
        return float(cell[2])
    return None


def assemble(
    path, cell, x, r, ids, pairs, tables, title, fmt, stiffness=None, allow_overlaps=False,
    fn=None, thickness=None,
):  # fmt: skip
    """Particles in the order of their atom ids (LAMMPS writes them in any order); ``fn``
    the contacts' normal forces, where the file gives them; ``thickness``
    (:func:`slab_thickness`) goes to the meta of a 2D assembly, unless the title holds
    granbounds' meta (a file granbounds wrote: its slab is granbounds' own)."""
    perm = np.argsort(ids, kind="stable")
    rank = np.empty_like(perm)
    rank[perm] = np.arange(len(perm))
    x, r = x[perm], r[perm]
    contacts = rank[np.concatenate(pairs)]
    table = tables[0] if len(tables) == 1 else _Concatenated(tables)
    meta = {"source": os.path.basename(path), "format": fmt}
    found = re.search(r"granbounds meta: (\{.*\})\s*$", title)
    if found:
        parsed = parse_meta(found.group(1), path, 1, "the granbounds meta of the title")
        meta = meta if parsed is None else parsed
    if thickness is not None and not found:  # granbounds' own files carry their meta
        meta = {**meta, "thickness": thickness}
    return build_assembly(
        path,
        cell,
        x,
        r,
        contacts,
        table,
        meta=meta,
        ids=ids[perm],
        id_name="atom-IDs",
        allow_overlaps=allow_overlaps,
        fn=fn,
        **(stiffness or {}),
    )


class _Concatenated:
    """Rows of several tables in a row, for messages naming the right file and line."""

    def __init__(self, tables):
        self.tables = tables
        self.what = tables[0].what
        self.offsets = np.cumsum([0] + [t.n_rows for t in tables])

    def error(self, row, message):
        k = int(np.searchsorted(self.offsets, row, side="right") - 1)
        return self.tables[k].error(row - int(self.offsets[k]), message)


# -- snapshots ----------------------------------------------------------------------------------


class Snapshots:
    """The snapshots of a dump: the line of each ``ITEM: TIMESTEP`` and its timestep.

    Parameters
    ----------
    tf : TextFile

    Attributes
    ----------
    lines : (S,) int array
        1-based line of each ``ITEM: TIMESTEP``.
    timesteps : (S,) int array
    """

    def __init__(self, tf):
        self.tf = tf
        self.path = tf.path
        heads = [n for n, _ in tf.find(_TIMESTEP)]
        if not heads:
            raise AssemblyFileError(
                f"{self.path}: no 'ITEM: TIMESTEP' line: not a LAMMPS dump file"
            )
        values = tf.lines_at([n + 1 for n in heads])
        steps = []
        for n in heads:  # one per snapshot
            text = values.get(n + 1, "")
            try:
                steps.append(int(text.split()[0]))
            except (ValueError, IndexError):
                raise AssemblyFileError(
                    f"{self.path}: line {n + 1}: expected the timestep, got {text.strip()!r}"
                ) from None
        self.lines = np.array(heads, np.int64)
        self.timesteps = np.array(steps, np.int64)

    def __len__(self):
        return len(self.lines)

    def describe(self):
        """The timesteps the file holds, shortened when there are many."""
        t = self.timesteps.tolist()
        if len(t) <= 6:
            return ", ".join(str(v) for v in t)
        return f"{t[0]}, {t[1]}, {t[2]}, ..., {t[-2]}, {t[-1]}"

    def select(self, frame=None, timestep=None):
        """Index of the snapshot named by ``frame`` or ``timestep`` (default the last)."""
        n = len(self)
        if timestep is not None:
            hits = np.flatnonzero(self.timesteps == int(timestep))
            if len(hits) == 0:
                raise AssemblyFileError(
                    f"{self.path}: no snapshot at timestep {timestep} (the file holds {n}, "
                    f"at timesteps {self.describe()})"
                )
            return int(hits[-1])
        k = -1 if frame is None else int(frame)
        if not -n <= k < n:
            raise AssemblyFileError(
                f"{self.path}: no frame {frame}: the file holds {n} snapshot"
                f"{'s' if n > 1 else ''} (frames 0 to {n - 1}, or -1 for the last)"
            )
        return k % n

    def items(self, k, kinds):
        """``{kind: (words after the kind, 1-based item line, end line)}`` of snapshot k."""
        start = int(self.lines[k])
        stop = int(self.lines[k + 1]) if k + 1 < len(self) else None
        items = self.tf.find(_ITEM, start=start, stop=stop, limit=MAX_ITEMS)
        found = {}
        for j, (number, text) in enumerate(items):
            name = _ITEM.match(text).group(1)
            for kind in kinds:
                if name.startswith(kind):
                    end = items[j + 1][0] if j + 1 < len(items) else stop
                    found[kind] = (name[len(kind) :].split(), number, end)
        for kind in kinds:
            if kind not in found:
                raise AssemblyFileError(
                    f"{self.path}: the timestep {self.timesteps[k]} snapshot (line {start}) "
                    f"has no 'ITEM: {kind}'"
                )
        return found

    def count(self, found, kind):
        """The number after ``ITEM: kind`` and the line it is on."""
        _, i, _ = found[kind]
        text = self.tf.lines_at([i + 1]).get(i + 1)
        if text is None:
            raise AssemblyFileError(f"{self.path}: line {i}: 'ITEM: {kind}' without a value")
        try:
            return int(text.split()[0]), i + 1
        except (ValueError, IndexError):
            raise AssemblyFileError(
                f"{self.path}: line {i + 1}: expected the number of "
                f"{kind.split()[-1].lower()}, got {text.strip()!r}"
            ) from None

    def report(self, k):
        """Say which snapshot of several was read (nothing for a one-snapshot file)."""
        n = len(self)
        if n > 1:
            warn(
                f"{self.path}: read timestep {self.timesteps[k]}, frame {k} of the {n} "
                f"snapshots the file holds (timesteps {self.describe()}); --frame N or "
                "--timestep T reads another"
            )


def _dump_box(snap, found):
    """Origin (3,), lengths of a dump's box (3 when the third ``lo hi`` line is there) and
    the tilt factors ``xy xz yz`` (zeros for an orthogonal box).

    A triclinic dump gives the bounding box of the cell, ``xlo_bound = xlo + min(0, xy, xz,
    xy + xz)``, ``xhi_bound = xhi + max(0, xy, xz, xy + xz)``, ``ylo_bound = ylo + min(0,
    yz)``, ``yhi_bound = yhi + max(0, yz)`` (LAMMPS Howto triclinic): the cell is recovered
    from them.
    """
    path = snap.path
    flags, i, _ = found["BOX BOUNDS"]
    tilted = flags[:3] == ["xy", "xz", "yz"]
    bounds_flags = flags[3:] if tilted else flags
    for k, axis in enumerate("xy"):
        if k < len(bounds_flags) and bounds_flags[k] != "pp":
            raise AssemblyFileError(
                f"{path}: line {i}: the cell is not periodic in {axis} (boundary "
                f"'{bounds_flags[k]}', expected 'pp')"
            )
    got = snap.tf.lines_at(range(i + 1, i + 4))
    lines = [got[n] for n in range(i + 1, i + 4) if n in got]
    lines = lines[: next((j for j, t in enumerate(lines) if "ITEM:" in t), len(lines))]
    table = Table(Lines(path, lines, i + 1), "box bounds", n_columns=3 if tilted else 2)
    if table.n_rows < 2:
        raise AssemblyFileError(f"{path}: line {i}: 'ITEM: BOX BOUNDS' needs lo hi lines")
    k = min(table.n_rows, 3)
    lo, hi = table.data[:k, 0].copy(), table.data[:k, 1].copy()
    tilt = np.zeros(3)
    if tilted:
        tilt[:k] = table.data[:k, 2]  # the lines carry xy, xz, yz in this order
        xy, xz, yz = tilt
        lo[0] -= min(0.0, xy, xz, xy + xz)
        hi[0] -= max(0.0, xy, xz, xy + xz)
        lo[1] -= min(0.0, yz)
        hi[1] -= max(0.0, yz)
    bad = ~(hi > lo)
    if bad.any():
        raise table.error(int(np.argmax(bad)), "box bounds need lo < hi")
    z_periodic = len(bounds_flags) < 3 or bounds_flags[2] == "pp"
    if k == 3 and not z_periodic:
        k = 2  # a 2D cell in a slab: z is not a cell direction
    origin = np.zeros(3)
    origin[: len(lo)] = lo
    return origin, (hi - lo)[:k], tilt


def read_dump(
    path,
    contacts=None,
    box=None,
    dim=None,
    sources=None,
    frame=None,
    timestep=None,
    allow_overlaps=False,
):
    """Read an assembly from one snapshot of a LAMMPS dump file (default the last).

    Parameters
    ----------
    path : str
    contacts : str
        Pair list or local dump of the contacts (atom ids of the dump's ``id`` column); of
        a local dump the snapshot at the same timestep is read.
    box : array of 2 or 3 lengths, optional
        Cell side lengths overriding the dump's box bounds.
    dim : {None, 2, 3}, optional
        Dimension (default: see the module docstring).
    sources : dict, optional
        Unused (a dump holds no stiffness); for a uniform reader signature.
    frame : int, optional
        Snapshot to read, 0-based; negative counts from the end (-1, the default, is the
        last).
    timestep : int, optional
        Read the snapshot of this timestep instead (not with ``frame``).
    allow_overlaps : bool
        Read particles that overlap as no packing does (see
        :func:`granbounds.exchange._common.check_overlaps`).

    Returns
    -------
    Assembly

    Warns
    -----
    AssemblyWarning
        The file holds several snapshots: which was read.
    """
    path = os.fspath(path)
    if frame is not None and timestep is not None:
        raise AssemblyFileError(f"{path}: give a frame or a timestep, not both")
    snap = Snapshots(TextFile(path))
    k = snap.select(frame, timestep)
    snap.report(k)
    found = snap.items(k, ("NUMBER OF ATOMS", "BOX BOUNDS", "ATOMS"))
    n_atoms, count_line = snap.count(found, "NUMBER OF ATOMS")
    origin, cell, tilt = _dump_box(snap, found)
    names, i, end = found["ATOMS"]
    unique_names(names, path, i, "'ITEM: ATOMS'")
    col = {n: k for k, n in enumerate(names)}
    table = Table(Block(snap.tf, i + 1, end), "atom", n_columns=len(names), names=names)
    if table.n_rows != n_atoms:
        raise AssemblyFileError(
            f"{path}: line {count_line}: NUMBER OF ATOMS is {n_atoms}, the ATOMS item has "
            f"{table.n_rows} lines"
        )
    d = table.data
    x = z = None
    for xn, yn, zn, scaled in (
        ("x", "y", "z", False),
        ("xu", "yu", "zu", False),
        ("xs", "ys", "zs", True),
        ("xsu", "ysu", "zsu", True),
    ):
        if xn in col and yn in col:
            x = d[:, [col[xn], col[yn]]]
            z = d[:, col[zn]] if zn in col else None
            if scaled:  # fractional coordinates of the (tilted) cell
                s = np.column_stack([x, np.zeros(len(x)) if z is None else z])
                H = tilted_cell(np.append(cell, [1.0] * (3 - len(cell))), tilt, path)
                xyz = s @ np.asarray(H if np.ndim(H) == 2 else np.diag(H)).T
                x = xyz[:, :2]
                z = xyz[:, 2] if (z is not None and len(cell) == 3) else None
            else:
                x = x - origin[:2]
                z = None if z is None else z - origin[2]
            break
    if x is None:
        raise AssemblyFileError(
            f"{path}: line {i}: no position columns (x y, xs ys, xu yu or xsu ysu) in "
            f"'ITEM: ATOMS {' '.join(names)}'"
        )
    if "radius" in col:
        r = d[:, col["radius"]].copy()
        check_radii(r, table, "radius")
    elif "diameter" in col:
        r = 0.5 * d[:, col["diameter"]]
        check_radii(r, table, "diameter")
    else:
        raise AssemblyFileError(
            f"{path}: line {i}: no 'radius' or 'diameter' column in 'ITEM: ATOMS "
            f"{' '.join(names)}'"
        )
    if tilt.any() and box is not None:
        raise AssemblyFileError(
            f"{path}: a tilted (triclinic) cell and a --box: give the cell matrix as --box "
            "(4 or 9 numbers, row by row) or drop --box"
        )
    box, x = choose_dimension(path, x, z, r, cell, None, box, dim)
    box = tilted_cell(box, tilt, f"{path}: line {found['BOX BOUNDS'][1]}")
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(1, len(d) + 1)
    lookup = index_of_ids(ids, table, "id")
    if contacts is None:
        raise AssemblyFileError(
            f"{path}: a dump file holds no contacts; give a pair list or local dump of them"
        )
    pairs = read_pairs(contacts, timestep=int(snap.timesteps[k]), of=path)
    idx = lookup(pairs.ids, pairs.table, "atom id")
    names = getattr(pairs.table, "names", None) or []
    fn = contact_force_column(pairs.table, {n: c for c, n in enumerate(names)})
    return assemble(
        path, box, x, r, ids, [idx], [pairs.table], "", "lammps-dump", None, allow_overlaps,
        fn, slab_thickness(cell, box),
    )  # fmt: skip


class Pairs:
    """Atom ids of contacts read from a pair list or local dump, with their table."""

    def __init__(self, ids, table):
        self.ids = ids
        self.table = table


#: column-name pairs taken as the two atom ids of a local dump, in order of preference
ID_COLUMNS = (("batom1", "batom2"), ("patom1", "patom2"), ("id1", "id2"))


def read_pairs(path, timestep=None, of=None):
    """Contact atom ids from a local dump (``ITEM: ENTRIES``) or a plain pair list.

    Parameters
    ----------
    path : str
    timestep : int, optional
        The timestep of the particles (``of``): the local dump's snapshot of that timestep
        is read, and a local dump without one is refused.  Default: the last snapshot.
    of : str, optional
        The particles file, for messages.
    """
    path = os.fspath(path)
    tf = TextFile(path)
    first = tf.find(_CONTENT, limit=1)
    if first and _ITEM.match(first[0][1]):
        snap = Snapshots(tf)
        if timestep is None:
            k = snap.select()
            snap.report(k)
        elif not (snap.timesteps == timestep).any():
            raise AssemblyFileError(
                f"{path}: no snapshot at timestep {timestep}, the one read from {of} (this "
                f"file holds timesteps {snap.describe()}): its contacts would be those of "
                "another state; read a timestep both files hold (--timestep T)"
            )
        else:
            k = snap.select(timestep=timestep)
        found = snap.items(k, ("NUMBER OF ENTRIES", "ENTRIES"))
        n, count_line = snap.count(found, "NUMBER OF ENTRIES")
        names, i, end = found["ENTRIES"]
        unique_names(names, path, i, "'ITEM: ENTRIES'")
        if len(names) < 2:
            raise AssemblyFileError(
                f"{path}: line {i}: 'ITEM: ENTRIES' needs at least two columns (atom ids)"
            )
        table = Table(Block(tf, i + 1, end), "contact", n_columns=len(names), names=names)
        if table.n_rows != n:
            raise AssemblyFileError(
                f"{path}: line {count_line}: NUMBER OF ENTRIES is {n}, the ENTRIES item has "
                f"{table.n_rows} lines"
            )
        a, b = 0, 1
        for first_name, second_name in ID_COLUMNS:
            if first_name in names and second_name in names:
                a, b = names.index(first_name), names.index(second_name)
                break
    else:
        table = Table(Block(tf, 1), "contact")
        if table.n_rows and table.data.shape[1] < 2:
            raise table.error(0, "a pair line needs two atom ids")
        a, b = 0, 1
    if table.n_rows == 0:
        warn(f"{path}: no entries: the assembly has 0 contacts")
        return Pairs(np.zeros((0, 2), np.int64), table)
    ids = np.stack([table.integers(a, "atom id"), table.integers(b, "atom id")], axis=1)
    return Pairs(ids, table)


# -- writer -------------------------------------------------------------------------------------


def z_text(assembly):
    """z column text and the ``zlo zhi`` of the cell: the box in 3D, a slab around 0 in 2D."""
    n = assembly.n_particles
    if len(assembly.box) == 3:
        return float_text(assembly.x[:, 2]), (0.0, float(assembly.cell[2, 2]))
    zr = float(assembly.r.max()) if n else 0.5
    t = meta_thickness(assembly.meta)
    if t is not None:  # the slab a file was read with, written back
        zr = 0.5 * t
    return np.full(n, "0"), (-zr, zr)


def meta_thickness(meta):
    """The ``thickness`` of a 2D assembly's meta (:func:`slab_thickness`), if a length > 0."""
    t = meta.get("thickness")
    if isinstance(t, int | float) and not isinstance(t, bool) and 0 < t < float("inf"):
        return float(t)
    return None


def write_dump(assembly, path, contacts_path):
    """Write a one-snapshot dump (``id type x y z radius``) and a local dump of the contacts.

    The contacts go to ``contacts_path`` as ``ITEM: ENTRIES batom1 batom2``; the two files
    are replaced together (:func:`granbounds.core.files.atomic_write_files`; a dump has no
    comment lines, so no pair id).
    """
    n, m = assembly.n_particles, assembly.n_contacts
    zs, (zlo, zhi) = z_text(assembly)
    atoms = rows_text(
        [
            np.arange(1, n + 1).astype(str),
            np.full(n, "1"),
            float_text(assembly.x[:, 0]),
            float_text(assembly.x[:, 1]),
            zs,
            float_text(assembly.r),
        ]
    )
    flags, box = _box_bounds(assembly, zlo, zhi)
    text = (
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS {flags}\n{box}"
        f"ITEM: ATOMS id type x y z radius\n{atoms}"
    )
    pairs = rows_text(
        [(assembly.contacts[:, 0] + 1).astype(str), (assembly.contacts[:, 1] + 1).astype(str)]
    )
    local = (
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ENTRIES\n{m}\nITEM: BOX BOUNDS {flags}\n{box}"
        f"ITEM: ENTRIES batom1 batom2\n{pairs}"
    )
    return write_pair(path, text, contacts_path, local)


def _box_bounds(assembly, zlo, zhi):
    """The flags and the three lines of a dump's ``ITEM: BOX BOUNDS``: ``lo hi`` of each
    axis, and for a sheared cell (restricted triclinic) the bounding box with the tilt
    factors, ``xlo_bound = xlo + min(0, xy, xz, xy + xz)`` etc. (:func:`_dump_box`)."""
    if not assembly.is_sheared:
        lx, ly = (float(v) for v in assembly.box[:2])
        return "pp pp pp", f"0 {lx!r}\n0 {ly!r}\n{zlo!r} {zhi!r}\n"
    xy, xz, yz = restricted_tilt(assembly)
    lx, ly = (float(v) for v in np.diag(assembly.cell)[:2])
    xlo, xhi = min(0.0, xy, xz, xy + xz), lx + max(0.0, xy, xz, xy + xz)
    ylo, yhi = min(0.0, yz), ly + max(0.0, yz)
    lines = f"{xlo!r} {xhi!r} {xy!r}\n{ylo!r} {yhi!r} {xz!r}\n{zlo!r} {zhi!r} {yz!r}\n"
    return "xy xz yz pp pp pp", lines
