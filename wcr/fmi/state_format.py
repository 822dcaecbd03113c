"""The serialized FMU state: a data-only, typed binary format (no pickle, nothing executed).

Layout (little-endian)::

    magic b"WCR-FMU-STATE\\0" | u16 format version | u8 length | checksum algorithm (ASCII,
    "sha256") | its digest (32 bytes) | u32 number of fields | fields...
    field: u16 name length | name (ASCII) | u8 kind | u8 ndim | ndim x u32 dims | data

The checksum is the SHA-256 of all bytes but the digest's own: a state damaged in storage or
transfer (a flipped bit anywhere) is refused before anything is decoded. It is no signature:
a state edited on purpose and checksummed again passes it, and is then judged by what the
fields must contain (the slave and the solver refuse what no instance can reach).

Kinds: none, bool (u8 0/1), int (i64), float (f64), str (u32 length + UTF-8), and arrays of f64,
c128 and i64 (dims give the shape). Names are unique; nothing may follow the last field; the sizes
are bounded (:data:`MAX_BYTES`, :data:`MAX_FIELDS`, :data:`MAX_ELEMENTS`), so a hostile file can
neither allocate much nor make the decoder loop long. :func:`decode` only checks the syntax and
returns plain values (numbers, strings, NumPy arrays); what the fields must contain (their set,
types, shapes and ranges) is checked by the layer that defines them (the slave and the solver)
before anything is applied.
"""
from __future__ import annotations

import hashlib
import math
import struct

import numpy as np

from ..solver.state_fields import StateError

MAGIC = b"WCR-FMU-STATE\0"
VERSION = 2
#: The checksum the header names, and the length of its digest.
CHECKSUM, DIGEST_SIZE = "sha256", 32
MAX_BYTES = 4 << 20
MAX_FIELDS = 4096
MAX_ELEMENTS = 1 << 16
MAX_NAME = 128

NONE, BOOL, INT, FLOAT, STR, FLOATS, COMPLEXES, INTS = range(8)
_ARRAY_DTYPES = {FLOATS: np.dtype("<f8"), COMPLEXES: np.dtype("<c16"), INTS: np.dtype("<i8")}
_KIND_OF_DTYPE = {np.dtype(np.float64): FLOATS, np.dtype(np.complex128): COMPLEXES, np.dtype(np.int64): INTS}
_HEADER = struct.Struct("<14sH")
_ALGORITHM = struct.pack("<B", len(CHECKSUM)) + CHECKSUM.encode("ascii")
_DIGEST_AT = _HEADER.size + len(_ALGORITHM)         # where the digest starts


def _checksum(head: bytes, body: bytes) -> bytes:
    digest = hashlib.sha256(head)
    digest.update(body)
    return digest.digest()


def encode(fields: dict) -> bytes:
    """The bytes of ``fields`` (name -> None, bool, int, float, str or a NumPy array of float64,
    complex128 or int64)."""
    out = [struct.pack("<I", len(fields))]
    for name, value in fields.items():
        raw = name.encode("ascii")
        out.append(struct.pack("<H", len(raw)) + raw)
        if value is None:
            out.append(struct.pack("<BB", NONE, 0))
        elif isinstance(value, bool):
            out.append(struct.pack("<BBB", BOOL, 0, value))
        elif isinstance(value, int):
            out.append(struct.pack("<BBq", INT, 0, value))
        elif isinstance(value, float):
            out.append(struct.pack("<BBd", FLOAT, 0, value))
        elif isinstance(value, str):
            data = value.encode("utf-8")
            out.append(struct.pack("<BBI", STR, 0, len(data)) + data)
        elif isinstance(value, np.ndarray) and value.dtype in _KIND_OF_DTYPE:
            kind = _KIND_OF_DTYPE[value.dtype]
            out.append(struct.pack(f"<BB{value.ndim}I", kind, value.ndim, *value.shape))
            out.append(np.ascontiguousarray(value, dtype=_ARRAY_DTYPES[kind]).tobytes())
        else:
            reason = getattr(value, "not_serializable", None)      # a state kept in memory on purpose
            raise StateError(reason if isinstance(reason, str) else
                             f"field {name}: a {type(value).__name__} cannot be serialized")
    head = _HEADER.pack(MAGIC, VERSION) + _ALGORITHM
    body = b"".join(out)
    data = head + _checksum(head, body) + body
    if len(data) > MAX_BYTES:
        raise StateError(f"the state takes {len(data)} bytes, more than the format's {MAX_BYTES}")
    return data


_STRUCTS: dict = {}


class _Reader:
    def __init__(self, data: bytes):
        self.data = data
        self.at = 0

    def take(self, n: int, what: str) -> bytes:
        if n < 0 or self.at + n > len(self.data):
            raise StateError(f"the state is truncated ({len(self.data)} bytes; {what} needs "
                             f"{n} more at byte {self.at})")
        piece = self.data[self.at:self.at + n]
        self.at += n
        return piece

    def unpack(self, fmt: str, what: str):
        s = _STRUCTS.get(fmt)
        if s is None:
            s = _STRUCTS[fmt] = struct.Struct(fmt)
        if self.at + s.size > len(self.data):
            self.take(s.size, what)             # raises: truncated
        values = s.unpack_from(self.data, self.at)
        self.at += s.size
        return values


def decode(data) -> dict:
    """The fields of serialized state ``data``; :class:`StateError` if the bytes are not one."""
    data = bytes(data)
    if len(data) > MAX_BYTES:
        raise StateError(f"{len(data)} bytes: more than an FMU state of this format can take ({MAX_BYTES})")
    if not data or not data[:len(MAGIC)] == MAGIC[:len(data)]:
        raise StateError("these bytes are not a serialized FMU state of wcr (no WCR-FMU-STATE header)")
    r = _Reader(data)
    _, version = r.unpack(_HEADER.format, "the header")
    if version != VERSION:
        raise StateError(f"state format version {version}: this FMU reads version {VERSION}")
    (length,) = r.unpack("<B", "the checksum's name")
    algorithm = r.take(length, "the checksum's name")
    if algorithm != CHECKSUM.encode("ascii"):
        raise StateError(f"the header names the checksum {algorithm.decode('ascii', 'replace')!r}: "
                         f"this FMU checks {CHECKSUM}")
    digest = r.take(DIGEST_SIZE, "the checksum")
    if _checksum(data[:_DIGEST_AT], data[_DIGEST_AT + DIGEST_SIZE:]) != digest:
        raise StateError(f"its {CHECKSUM} checksum does not match its bytes: the state was damaged "
                         "(or changed) after it was saved")
    (count,) = r.unpack("<I", "the number of fields")
    if count > MAX_FIELDS:
        raise StateError(f"{count} fields: more than the format allows ({MAX_FIELDS})")
    fields = {}
    for _ in range(count):
        (length,) = r.unpack("<H", "a field name's length")
        if length > MAX_NAME:
            raise StateError(f"a field name of {length} bytes (at most {MAX_NAME})")
        try:
            name = r.take(length, "a field name").decode("ascii")
        except UnicodeDecodeError:
            raise StateError("a field name is not ASCII") from None
        if name in fields:
            raise StateError(f"field {name} appears twice")
        kind, ndim = r.unpack("<BB", f"field {name}")
        fields[name] = _value(r, name, kind, ndim)
    if r.at != len(data):
        raise StateError(f"{len(data) - r.at} bytes after the last field")
    return fields


def _value(r: _Reader, name: str, kind: int, ndim: int):
    if kind in _ARRAY_DTYPES:
        if not 1 <= ndim <= 2:
            raise StateError(f"field {name}: an array of {ndim} dimensions (1 or 2 expected)")
        shape = r.unpack(f"<{ndim}I", f"field {name}'s shape")
        size = math.prod(shape)
        if size > MAX_ELEMENTS:
            raise StateError(f"field {name}: {size} elements (at most {MAX_ELEMENTS})")
        dtype = _ARRAY_DTYPES[kind]
        raw = r.take(size * dtype.itemsize, f"field {name}'s data")
        return np.frombuffer(raw, dtype=dtype).astype(dtype.newbyteorder("="), copy=True).reshape(shape)
    if ndim != 0:
        raise StateError(f"field {name}: a scalar with {ndim} dimensions")
    if kind == NONE:
        return None
    if kind == BOOL:
        (v,) = r.unpack("<B", f"field {name}")
        if v > 1:
            raise StateError(f"field {name}: boolean byte {v} (0 or 1 expected)")
        return bool(v)
    if kind == INT:
        return r.unpack("<q", f"field {name}")[0]
    if kind == FLOAT:
        return r.unpack("<d", f"field {name}")[0]
    if kind == STR:
        (length,) = r.unpack("<I", f"field {name}'s length")
        try:
            return r.take(length, f"field {name}").decode("utf-8")
        except UnicodeDecodeError:
            raise StateError(f"field {name}: the text is not UTF-8") from None
    raise StateError(f"field {name}: unknown kind {kind}")
