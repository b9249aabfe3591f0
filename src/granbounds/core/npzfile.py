"""Reading the ``.npz`` assembly file safely: every member checked before it is inflated.

Only the members the format defines are opened; each one's zip flags, compression method,
``.npy`` header and declared sizes are checked, and the memory the arrays need is compared
with the memory available, before any data is read (docs/guide/formats.rst).
"""

from __future__ import annotations

import io
import lzma
import math
import zipfile
import zlib

import numpy as np

from ..errors import AssemblyError, AssemblyFileError, MemoryLimitError
from .limits import (
    MAX_META_BYTES,
    NotRegularFileError,
    check_memory,
    check_regular_file,
    format_bytes,
)

REQUIRED_ARRAYS = ("box", "x", "r", "contacts", "shift")
OPTIONAL_ARRAYS = ("normal", "kn", "kt", "fn", "meta")


#: zip compression methods a ``.npz`` member may use (numpy writes stored or deflate)
_METHODS = {
    zipfile.ZIP_STORED: "stored",
    zipfile.ZIP_DEFLATED: "deflate",
    zipfile.ZIP_BZIP2: "bzip2",
    zipfile.ZIP_LZMA: "lzma",
}
_NPY_MAGIC = b"\x93NUMPY"
#: what may go wrong inflating or parsing a member that passed the checks
_READ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    EOFError,
    ValueError,
    OSError,
    RuntimeError,
    NotImplementedError,
)


def read_npz(path):
    """The arrays of the members :data:`REQUIRED_ARRAYS` and :data:`OPTIONAL_ARRAYS`.

    Other members are never opened.  Raises :class:`AssemblyFileError` naming ``path``.
    """
    try:
        check_regular_file(path, ".npz file")
        with open(path, "rb") as fh:
            if fh.read(len(_NPY_MAGIC)) == _NPY_MAGIC:
                raise AssemblyFileError(f"{path}: not a .npz archive (a single .npy array)")
            fh.seek(0)
            with zipfile.ZipFile(fh) as zf:
                infos = {}
                for name in REQUIRED_ARRAYS + OPTIONAL_ARRAYS:
                    for member in (name + ".npy", name):
                        try:
                            infos[name] = zf.getinfo(member)
                            break
                        except KeyError:
                            continue
                headers = {name: _npy_header(zf, info, path) for name, info in infos.items()}
                _check_declared_shapes(headers, path)
                if "meta" in headers and headers["meta"][3] > 4 * MAX_META_BYTES:
                    raise AssemblyFileError(
                        f"{path}: array 'meta' holds {format_bytes(headers['meta'][3])}, more "
                        f"than the {format_bytes(MAX_META_BYTES)} a meta text may have"
                    )
                raw = sum(h[3] for h in headers.values())
                count = sum(math.prod(h[0]) for h in headers.values())
                # the raw bytes, plus float64 copies and the validation's temporaries
                check_memory(raw + 4 * 8 * count, f"{path}: reading the arrays")
                return {name: _npy_data(zf, infos[name], headers[name], path) for name in headers}
    except (AssemblyError, MemoryLimitError):
        raise
    except FileNotFoundError:
        raise AssemblyFileError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise AssemblyFileError(f"{path}: is a directory, not a .npz file") from None
    except PermissionError:
        raise AssemblyFileError(f"{path}: permission denied") from None
    except NotRegularFileError as exc:
        raise AssemblyFileError(str(exc)) from None
    except _READ_ERRORS as exc:
        raise AssemblyFileError(f"{path}: not a readable .npz file ({exc})") from None


def _npy_header(zf, info, path):
    """``(shape, fortran_order, dtype, nbytes, header_length)`` of a member, checked.

    The zip entry's flags and method are checked before it is opened; the ``.npy`` header
    (a few hundred bytes) is the only part inflated.
    """
    where = f"{path}: member {info.filename}"
    if info.flag_bits & 0x1:
        raise AssemblyFileError(f"{where} is encrypted (a .npz archive holds plain members)")
    if info.compress_type not in _METHODS:
        raise AssemblyFileError(
            f"{where} uses zip compression method {info.compress_type}, which is not "
            f"supported ({', '.join(_METHODS.values())})"
        )
    try:
        with zf.open(info) as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
            elif version == (3, 0):
                # 2.0 with a UTF-8 header (numpy has no public reader): the header of a
                # numeric array is ASCII, read as 2.0
                size = fp.read(4)
                raw = fp.read(int.from_bytes(size, "little") if len(size) == 4 else 0)
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(io.BytesIO(size + raw))
            else:
                raise AssemblyFileError(f"{where}: unsupported .npy format version {version}")
            header_length = fp.tell()
    except AssemblyFileError:
        raise
    except _READ_ERRORS as exc:
        raise AssemblyFileError(f"{where} is not a readable .npy array ({exc})") from None
    if any(n < 0 for n in shape):
        raise AssemblyFileError(f"{where} declares a negative dimension, shape {shape}")
    if dtype.hasobject:
        raise AssemblyFileError(f"{where} holds Python objects (pickled data is never loaded)")
    nbytes = math.prod(shape) * dtype.itemsize
    held = info.file_size - header_length
    if nbytes > held:
        raise AssemblyFileError(
            f"{where} declares shape {shape} of {dtype} ({format_bytes(nbytes)}) but holds "
            f"{format_bytes(max(held, 0))} of data"
        )
    return shape, fortran, dtype, nbytes, header_length


def _check_declared_shapes(headers, path):
    """Row counts of the members agree (checked on the headers, before any data is read)."""
    shapes = {name: h[0] for name, h in headers.items()}
    for group, names in (
        ("particle", ("x", "r")),
        ("contact", ("contacts", "shift", "normal", "kn", "kt", "fn")),
    ):
        given = [n for n in names if len(shapes.get(n, ())) > 0]
        for name in given[1:]:
            first = given[0]
            if shapes[name][0] != shapes[first][0]:
                raise AssemblyError(
                    f"{path}: array '{name}' must have one row per {group}, "
                    f"{shapes[first][0]} as '{first}', got shape {shapes[name]}"
                )


def _npy_data(zf, info, header, path):
    """The array of a member whose header :func:`_npy_header` has checked."""
    shape, fortran, dtype, nbytes, header_length = header
    try:
        with zf.open(info) as fp:
            fp.read(header_length)
            data = fp.read(nbytes)
    except _READ_ERRORS as exc:
        raise AssemblyFileError(f"{path}: member {info.filename} is corrupt ({exc})") from None
    if len(data) != nbytes:
        raise AssemblyFileError(f"{path}: member {info.filename} is truncated")
    a = np.frombuffer(data, dtype=dtype, count=math.prod(shape))
    return a.reshape(shape, order="F" if fortran else "C")
