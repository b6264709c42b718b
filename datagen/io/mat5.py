"""Reading named numeric arrays from a MATLAB 5 .mat file without scipy.

YCB-Video labels need four small fields of each -meta.mat (poses, cls_indexes,
intrinsic_matrix, factor_depth); `scipy.io.loadmat` costs ~80 ms to import and ~2.5 ms a
frame even when told to skip the rest (`vertmap`, 480x640x3 floats). This reader walks the
file's data elements, inflates only the start of a compressed one to learn its name, and
decodes the fields asked for. It returns what loadmat returns for them (its defaults:
arrays in the dtype they are stored in, at least 2-D, MATLAB's column order; the first
occurrence of a name), or None for anything it does not handle — a big-endian or v7.3
file, a field that is not a real numeric array, a damaged element — so the caller can ask
scipy, whose answer (or error) is then the reference.

MAT 5 layout: a 128-byte header (text, subsystem offset, version 0x0100, endian 'IM'),
then data elements, each an 8-byte tag (uint32 type, uint32 byte count; or the "small
element" form: byte count in the upper 16 bits, data in the tag's last 4 bytes) padded to
8 bytes; miCOMPRESSED elements hold one zlib-compressed element.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

MI_MATRIX, MI_COMPRESSED = 14, 15
#: MAT data types -> numpy dtypes (little-endian)
MI_DTYPES = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 9: "<f8",
             12: "<i8", 13: "<u8"}
#: numeric array classes (mxDOUBLE_CLASS 6 .. mxUINT64_CLASS 15); char, cell, struct,
#: sparse, object and function classes are left to scipy
NUMERIC_CLASSES = frozenset(range(6, 16))
#: flag bits of the array-flags word: complex, global, logical
COMPLEX, LOGICAL = 0x0800, 0x0200


def _tag(buf: bytes | memoryview, pos: int) -> tuple[int, int, int]:
    """(type, byte count, position of the data) of the element tag at `pos`."""
    first, second = struct.unpack_from("<II", buf, pos)
    if first >> 16:  # small data element: the data is in the tag's last 4 bytes
        return first & 0xFFFF, first >> 16, pos + 4
    return first, second, pos + 8


def _sub(buf: bytes | memoryview, pos: int) -> tuple[int, memoryview, int]:
    """(type, data, position of the next element) of a sub-element of a matrix."""
    typ, n, start = _tag(buf, pos)
    end = start + n
    if end > len(buf):
        raise ValueError("element runs past its matrix")
    nxt = pos + 8 if start == pos + 4 else start + n + (-n % 8)
    return typ, memoryview(buf)[start:end], nxt


def _name(mat: bytes) -> str:
    """The array name of a miMATRIX element's content (flags, dims, name)."""
    _, _, pos = _sub(mat, 0)  # array flags
    _, _, pos = _sub(mat, pos)  # dimensions
    _, name, _ = _sub(mat, pos)
    return bytes(name).decode("ascii")


def _array(mat: bytes) -> np.ndarray:
    """The real numeric array of a miMATRIX element's content, as loadmat returns it."""
    typ, flags, pos = _sub(mat, 0)
    if typ != 6 or len(flags) < 8:
        raise ValueError("no array flags")
    word = struct.unpack_from("<I", flags, 0)[0]
    if word & 0xFF not in NUMERIC_CLASSES or word & (COMPLEX | LOGICAL):
        raise ValueError("not a real numeric array")
    typ, dims_raw, pos = _sub(mat, pos)
    if typ != 5:
        raise ValueError("dimensions are not int32")
    dims = tuple(int(d) for d in np.frombuffer(dims_raw, "<i4"))
    _, _, pos = _sub(mat, pos)  # name
    typ, data, pos = _sub(mat, pos)
    if typ not in MI_DTYPES or pos < len(mat):  # (an imaginary part would follow)
        raise ValueError("unsupported data")
    arr = np.frombuffer(data, MI_DTYPES[typ])
    if arr.size != int(np.prod(dims)):
        raise ValueError("data does not fill the dimensions")
    return arr.reshape(dims, order="F").astype(arr.dtype.newbyteorder("="), copy=True)


def read_fields(path: Path, names: Sequence[str]) -> dict[str, np.ndarray] | None:
    """The arrays `names` of a little-endian MAT 5 file (those it holds), or None when the
    file or one of them is beyond this reader (ask scipy.io.loadmat then)."""
    try:
        buf = Path(path).read_bytes()
        if len(buf) < 128 or buf[126:128] != b"IM" or buf[124:126] != b"\x00\x01":
            return None
        want, out = set(names), {}
        pos = 128
        while pos + 8 <= len(buf) and want:
            typ, n, start = _tag(buf, pos)
            end = start + n
            if end > len(buf) or start != pos + 8:
                return None
            if typ == MI_COMPRESSED:
                d = zlib.decompressobj()
                head = d.decompress(memoryview(buf)[start:end], 512)
                t, m, s = _tag(head, 0)
                if t != MI_MATRIX:
                    return None
                name = _name(head[s:])
                if name in want:
                    mat = zlib.decompress(memoryview(buf)[start:end])
                    out[name] = _array(mat[s:s + m])
                    want.discard(name)
                pos = end  # (compressed elements are not padded)
            elif typ == MI_MATRIX:
                name = _name(buf[start:end])
                if name in want:
                    out[name] = _array(buf[start:end])
                    want.discard(name)
                pos = end + (-n % 8)
            else:
                return None
        return out
    except (OSError, ValueError, struct.error, zlib.error, UnicodeDecodeError):
        return None
