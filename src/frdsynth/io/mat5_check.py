"""The structure of a MAT-file v5 (``save -v7``), checked before scipy reads it.

``scipy.io.loadmat`` trusts the file: a data element whose type code is not one of MATLAB's (scipy 1.17:
codes 0, 8, 10, 11, 14, 15, 19 and above in a numeric or char element) makes it dereference a NULL or
wild pointer and the process dies of a segmentation fault; struct field names without their NUL byte are
read past the buffer; a cell nested a few thousand deep overflows the C stack; dimensions of 10⁹
elements in a few bytes make it allocate them. :func:`check_v5` walks the whole element tree as the
MAT-file format defines it and as scipy reads it, and refuses, with one line naming the offset, every
file whose elements do not add up: tags beyond their element or the file, unknown data types, byte
counts that do not match the dimensions, compressed elements that do not decompress (or decompress to
more than :data:`MAX_DECOMPRESSED_BYTES`), nesting deeper than :data:`MAX_DEPTH`. What it cannot walk
(MATLAB objects of classdef classes and function handles, whose contents only MATLAB defines, and
sparse matrices, which nothing here reads) it reports as not loadable; the loader then has scipy skip
those variables by their byte count, which is all scipy reads of a skipped variable besides the header
checked here. No child process is needed: every element scipy parses has been checked.

Reference: MathWorks, *MAT-File Format* (matfile_format.pdf), chapter "Level 5 MAT-File Format".
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

from ..errors import ValidationError

MAX_DEPTH = 32  # cells and structs nested deeper than this are refused (scipy recurses in C)
MAX_DECOMPRESSED_BYTES = 1 << 30  # one compressed variable may hold at most 1 GiB

# data types (miINT8 ...) of numeric elements and their item sizes in bytes
_NUMERIC = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8}
# data types of char elements: item size in bytes, or the codec of a variable-width encoding
_CHAR = {1: 1, 2: 1, 4: 2, 16: "utf-8", 17: 2, 18: 4}
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED, _MI_UTF8 = 1, 5, 6, 14, 15, 16
_CELL, _STRUCT, _OBJECT, _CHAR_CLASS, _SPARSE = 1, 2, 3, 4, 5
_NUMERIC_CLASSES = range(6, 16)
_NOT_WALKED = {5: "a sparse matrix", 16: "a function handle", 17: "a MATLAB object of a classdef class"}
_MAX_DIMS = 32
_EMPTY_CHAR_MAX = 1024  # scipy fills a char array of 0 data bytes with blanks: only small ones


@dataclass(frozen=True)
class VariableInfo:
    """A top-level variable of a v5 file.

    Parameters
    ----------
    name : str
        The variable's name ('' for MATLAB's function workspace).
    mclass : int
        MATLAB's array class code (1 cell, 2 struct, 3 object, 4 char, 6 double, ...).
    dims : tuple of int
        MATLAB's dimensions.
    problem : str or None
        None when every element of the variable has been checked and scipy may read it; else what it is
        (e.g. "a sparse matrix"), and the loader leaves it unread.
    """

    name: str
    mclass: int
    dims: tuple[int, ...]
    problem: str | None = None

    @property
    def loadable(self) -> bool:
        return self.problem is None


class _Unwalkable(Exception):
    """A nested element of a class whose layout is not walked (the variable is skipped, not refused)."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


class _Walker:
    """The element tree of one buffer (the file, or one decompressed variable); offsets in messages are
    those of the file (``base`` + position, the position of the compressed element for its contents)."""

    def __init__(self, buf, order: str, src: str, where: str):
        self.buf, self.order, self.src, self.where = buf, order, src, where

    def fail(self, pos: int, why: str):
        raise ValidationError(f"{self.src}: not a readable MAT-file ({why} at {self.where(pos)}; the file is "
                              "damaged or truncated)")

    def u32(self, pos: int) -> int:
        return struct.unpack_from(self.order + "I", self.buf, pos)[0]

    def element(self, pos: int, end: int) -> tuple[int, int, int, int]:
        """(data type, byte count, data start, next element) of the element at ``pos``; small data
        elements (up to 4 bytes in the tag) included; full ones padded to 8 bytes as scipy skips them."""
        if pos + 8 > end:
            self.fail(pos, "a data element's tag runs past its end")
        first = self.u32(pos)
        if first >> 16:
            mdtype, nbytes = first & 0xFFFF, first >> 16
            if nbytes > 4:
                self.fail(pos, f"a small data element of {nbytes} bytes (at most 4)")
            return mdtype, nbytes, pos + 4, pos + 8
        nbytes = self.u32(pos + 4)
        stop = pos + 8 + nbytes + (-nbytes) % 8
        if pos + 8 + nbytes > end or stop > end:
            self.fail(pos, f"a data element of {nbytes} bytes runs past its end")
        return first, nbytes, pos + 8, stop

    def int32s(self, pos: int, end: int, what: str, max_bytes: int) -> tuple[list[int], int]:
        mdtype, nbytes, start, nxt = self.element(pos, end)
        if mdtype not in (_MI_INT32, _MI_UINT32) or nbytes % 4 or nbytes > max_bytes:
            self.fail(pos, f"{what} is not a short int32 element (type {mdtype}, {nbytes} bytes)")
        values = list(struct.unpack_from(f"{self.order}{nbytes // 4}{'i' if mdtype == _MI_INT32 else 'I'}",
                                         self.buf, start))
        return values, nxt

    def int8_string(self, pos: int, end: int, what: str) -> tuple[bytes, int]:
        mdtype, nbytes, start, nxt = self.element(pos, end)
        data = bytes(self.buf[start:start + nbytes])
        if mdtype not in (_MI_INT8, _MI_UTF8) or (mdtype == _MI_UTF8 and not data.isascii()):
            self.fail(pos, f"{what} is not an int8 string (type {mdtype})")
        return data, nxt

    def matrix(self, pos: int, end: int, depth: int, *, top: bool = False) -> tuple[VariableInfo, int]:
        """Check the miMATRIX element at ``pos``; returns its header and the position after it."""
        if pos + 8 > end:
            self.fail(pos, "a variable's tag runs past its end")
        mdtype, nbytes = self.u32(pos), self.u32(pos + 4)
        if mdtype != _MI_MATRIX:
            self.fail(pos, f"an element of type {mdtype} where an array (miMATRIX) belongs")
        stop = pos + 8 + nbytes
        if stop > end:
            self.fail(pos, f"an array of {nbytes} bytes runs past its end")
        if nbytes == 0:
            if top:
                self.fail(pos, "a variable of 0 bytes")
            return VariableInfo("", 6, (0, 0)), stop
        if depth > MAX_DEPTH:
            self.fail(pos, f"cells or structs nested deeper than {MAX_DEPTH}")
        p = pos + 8
        ftype, fbytes, fstart, p = self.element(p, stop)
        if ftype != _MI_UINT32 or fbytes != 8:
            self.fail(pos + 8, "array flags that are not 8 bytes of uint32")
        flags = self.u32(fstart)
        mclass, is_complex = flags & 0xFF, bool(flags >> 11 & 1)
        if mclass == 17:  # opaque: only its name precedes contents that only MATLAB defines
            if not top:
                raise _Unwalkable(_NOT_WALKED[17])
            name, _ = self.int8_string(p, stop, "the variable's name")
            return VariableInfo(name.decode("latin1"), mclass, (), _NOT_WALKED[17]), stop
        dims, p = self.int32s(p, stop, "the dimensions", 4 * _MAX_DIMS)
        if not dims or any(d < 0 for d in dims):
            self.fail(pos + 24, f"dimensions {dims}")
        name, p = self.int8_string(p, stop, "the variable's name")
        info = VariableInfo(name.decode("latin1"), mclass, tuple(dims))
        count = math.prod(dims)
        try:
            p = self.contents(p, stop, mclass, count, is_complex, depth)
        except _Unwalkable as exc:
            if not top:
                raise
            return VariableInfo(info.name, mclass, info.dims, exc.what), stop
        if p != stop:
            self.fail(pos, f"an array whose parts take {p - pos - 8} of its {nbytes} bytes")
        return info, stop

    def contents(self, p: int, stop: int, mclass: int, count: int, is_complex: bool, depth: int) -> int:
        """Check the parts of an array of class ``mclass`` and ``count`` elements after its name."""
        if mclass in _NUMERIC_CLASSES:
            for _ in range(1 + is_complex):
                p = self.numeric(p, stop, count)
            return p
        if mclass == _CHAR_CLASS:
            return self.chars(p, stop, count)
        if mclass == _CELL:
            self.room(p, stop, count)
            for _ in range(count):
                _, p = self.matrix(p, stop, depth + 1)
            return p
        if mclass in (_STRUCT, _OBJECT):
            if mclass == _OBJECT:
                _, p = self.int8_string(p, stop, "the class name")
            return self.fields(p, stop, count, depth)
        raise _Unwalkable(_NOT_WALKED.get(mclass, f"an array of unknown class {mclass}"))

    def room(self, p: int, stop: int, count: int) -> None:
        """Each element of a cell or struct takes at least a tag: refuse counts the bytes cannot hold
        (before anyone allocates them)."""
        if count * 8 > stop - p:
            self.fail(p, f"{count} elements in {stop - p} bytes")

    def numeric(self, p: int, stop: int, count: int) -> int:
        mdtype, nbytes, _, nxt = self.element(p, stop)
        size = _NUMERIC.get(mdtype)
        if size is None:
            self.fail(p, f"numeric data of unknown type {mdtype}")
        if nbytes != count * size:
            self.fail(p, f"numeric data of {nbytes} bytes for {count} elements of {size} bytes")
        return nxt

    def chars(self, p: int, stop: int, count: int) -> int:
        mdtype, nbytes, start, nxt = self.element(p, stop)
        if nbytes == 0:
            if count > _EMPTY_CHAR_MAX:
                self.fail(p, f"{count} characters in 0 bytes")
            return nxt
        size = _CHAR.get(mdtype)
        if size is None:
            self.fail(p, f"character data of unknown type {mdtype}")
        n = (len(bytes(self.buf[start:start + nbytes]).decode(size, "replace")) if isinstance(size, str)
             else nbytes // size if nbytes % size == 0 else -1)
        if n != count:
            self.fail(p, f"character data of {nbytes} bytes for {count} characters")
        return nxt

    def fields(self, p: int, stop: int, count: int, depth: int) -> int:
        (length, *more), p = self.int32s(p, stop, "the field name length", 4)
        if more or length <= 0:
            self.fail(p, f"a field name length of {length}")
        names, p = self.int8_string(p, stop, "the field names")
        if len(names) % length:
            self.fail(p, f"{len(names)} bytes of field names of {length} bytes each")
        slots = [names[i:i + length] for i in range(0, len(names), length)]
        if any(0 not in s for s in slots):  # scipy reads each name up to its NUL byte
            self.fail(p, "a field name without its terminating NUL byte")
        self.room(p, stop, count * len(slots))
        for _ in range(count * len(slots)):
            _, p = self.matrix(p, stop, depth + 1)
        return p


def _decompress(data, src: str, at: int) -> bytes:
    d = zlib.decompressobj()
    try:
        out = d.decompress(data, MAX_DECOMPRESSED_BYTES + 1)
    except zlib.error as exc:
        raise ValidationError(f"{src}: not a readable MAT-file (the compressed variable at byte {at} does not "
                              f"decompress: {exc})") from None
    if len(out) > MAX_DECOMPRESSED_BYTES:
        raise ValidationError(f"{src}: the compressed variable at byte {at} holds more than "
                              f"{MAX_DECOMPRESSED_BYTES >> 30} GiB; frdsynth reads no variable that large")
    if not d.eof:
        raise ValidationError(f"{src}: not a readable MAT-file (the compressed variable at byte {at} is cut "
                              "short; the file is damaged or truncated)")
    return out


def check_v5(buf, src: str) -> tuple[VariableInfo, ...]:
    """Check the structure of a MAT-file v5 held in ``buf`` (bytes or a memory map of the whole file).

    Parameters
    ----------
    buf : bytes-like
        The file's bytes, its 128-byte header included.
    src : str
        The file's name, for messages.

    Returns
    -------
    tuple of VariableInfo
        The variables in file order; those not ``loadable`` must not be handed to scipy.

    Raises
    ------
    ValidationError
        One line naming the file, the byte offset and what is wrong there.
    """
    if len(buf) < 128:
        raise ValidationError(f"{src}: not a readable MAT-file ({len(buf)} bytes, shorter than the 128-byte header)")
    endian = bytes(buf[126:128])
    if endian not in (b"IM", b"MI"):
        raise ValidationError(f"{src}: not a readable MAT-file (no byte-order mark in its header)")
    order = "<" if endian == b"IM" else ">"
    major = buf[125] if endian == b"IM" else buf[124]
    if major != 1:
        what = "a v7.3 header, but the file holds no HDF5 data" if major == 2 else f"version {major}"
        raise ValidationError(f"{src}: not a readable MAT-file ({what}; the file is damaged or truncated)")
    top = _Walker(buf, order, src, lambda pos: f"byte {pos}")
    out: list[VariableInfo] = []
    pos, end = 128, len(buf)
    while pos < end:
        if pos + 8 > end:
            top.fail(pos, f"{end - pos} bytes after the last variable")
        mdtype, nbytes = top.u32(pos), top.u32(pos + 4)
        if pos + 8 + nbytes > end:
            top.fail(pos, f"a variable of {nbytes} bytes runs past the end of the file ({end} bytes)")
        if mdtype == _MI_COMPRESSED:
            inner = _decompress(buf[pos + 8:pos + 8 + nbytes], src, pos)
            at = pos
            walker = _Walker(inner, order, src, lambda p, at=at: f"byte {p} of the variable compressed at byte {at}")
            info, used = walker.matrix(0, len(inner), 0, top=True)
            if used != len(inner):
                walker.fail(used, f"{len(inner) - used} bytes after the variable")
        else:
            info, _ = top.matrix(pos, pos + 8 + nbytes, 0, top=True)
        if info.name in {v.name for v in out}:
            raise ValidationError(f"{src}: variable {info.name!r} appears twice in the file")
        out.append(info)
        pos += 8 + nbytes
    return tuple(out)
