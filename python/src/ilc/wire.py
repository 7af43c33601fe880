"""The body encoding of proto/README.md: bincode 2 with fixed-width little-endian integers.

Each codec writes a value into a ``bytearray`` and reads it back from a :class:`Reader`.
The reader checks every length prefix against the bytes that are left before it allocates
anything, so a payload that lies about a length fails at once instead of asking for memory.
"""

from __future__ import annotations

import struct
from typing import Any, Sequence

import numpy as np

MAGIC = b"ILC\0"
PROTOCOL_VERSION = 8
HEADER_LEN = 6
#: Most samples in one array (``y``, ``u``, a reference, timestamps).
MAX_SAMPLES = 1 << 20
#: Largest payload: four arrays of MAX_SAMPLES f64 plus 64 KiB.
MAX_MESSAGE_BYTES = 4 * MAX_SAMPLES * 8 + 64 * 1024
#: Most records in one History reply; history() pages for more.
MAX_HISTORY_RECORDS = 10_000
MAX_AXIS_ID_LEN = 64
#: Longest DriveReport.message, in bytes.
MAX_DRIVE_MESSAGE_LEN = 256


class WireError(ValueError):
    """Bytes that are not a valid payload, or a value that cannot be encoded.

    ``code`` is the name the server would answer with: ``malformed``, ``bad-version`` or
    ``oversize``.
    """

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


class Reader:
    """A cursor over one payload body."""

    def __init__(self, data: bytes | bytearray | memoryview):
        self.data = memoryview(data).cast("B")
        self.pos = 0

    def remaining(self) -> int:
        return len(self.data) - self.pos

    def take(self, n: int) -> memoryview:
        if n > self.remaining():
            raise WireError(
                "malformed",
                f"body ends early at byte {self.pos}: {n} bytes needed, {self.remaining()} left",
            )
        view = self.data[self.pos : self.pos + n]
        self.pos += n
        return view

    def unpack(self, fmt: struct.Struct) -> tuple:
        return fmt.unpack(self.take(fmt.size))

    def length(self, element_size: int, what: str) -> int:
        """A u64 length prefix, refused when its elements cannot fit in what is left."""
        (n,) = self.unpack(_U64)
        if n * element_size > self.remaining():
            raise WireError(
                "malformed",
                f"{what} claims {n} elements of at least {element_size} bytes, "
                f"but only {self.remaining()} bytes are left",
            )
        return n


def _resolve(x: Any) -> "Codec":
    """A codec, or the codec of a wire struct or enum class."""
    return x if isinstance(x, Codec) else x._codec


class Codec:
    """Writes and reads one wire type."""

    def write(self, out: bytearray, value: Any) -> None:
        raise NotImplementedError

    def read(self, r: Reader) -> Any:
        raise NotImplementedError

    #: Fewest bytes one value takes, for checking a Vec's length prefix.
    min_size = 1


class _Int(Codec):
    def __init__(self, fmt: str, bits: int):
        self.fmt = struct.Struct("<" + fmt)
        self.bits = bits
        self.min_size = self.fmt.size

    def write(self, out: bytearray, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise WireError("malformed", f"expected an integer, got {value!r}")
        if not 0 <= value < 1 << self.bits:
            raise WireError("malformed", f"{value} does not fit in a u{self.bits}")
        out += self.fmt.pack(int(value))

    def read(self, r: Reader) -> int:
        return r.unpack(self.fmt)[0]


class _F64(Codec):
    min_size = 8

    def write(self, out: bytearray, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise WireError("malformed", f"expected a number, got {value!r}")
        out += _F64_STRUCT.pack(float(value))

    def read(self, r: Reader) -> float:
        return r.unpack(_F64_STRUCT)[0]


class _Bool(Codec):
    def write(self, out: bytearray, value: Any) -> None:
        if not isinstance(value, (bool, np.bool_)):
            raise WireError("malformed", f"expected a bool, got {value!r}")
        out.append(1 if value else 0)

    def read(self, r: Reader) -> bool:
        b = r.take(1)[0]
        if b > 1:
            raise WireError("malformed", f"bool byte is {b}, not 0 or 1")
        return b == 1


class _Str(Codec):
    min_size = 8

    def write(self, out: bytearray, value: Any) -> None:
        if not isinstance(value, str):
            raise WireError("malformed", f"expected a str, got {value!r}")
        b = value.encode()
        out += _U64.pack(len(b))
        out += b

    def read(self, r: Reader) -> str:
        n = r.length(1, "a string")
        try:
            return str(r.take(n), "utf-8")
        except UnicodeDecodeError as e:
            raise WireError("malformed", f"string is not UTF-8: {e}") from None


class _F64s(Codec):
    """``Vec<f64>`` as a float64 numpy array; any sequence of numbers encodes."""

    min_size = 8

    def write(self, out: bytearray, value: Any) -> None:
        a = np.asarray(value, dtype="<f8")
        if a.ndim != 1:
            raise WireError("malformed", f"expected a 1-d array of samples, got shape {a.shape}")
        out += _U64.pack(a.shape[0])
        out += a.tobytes()

    def read(self, r: Reader) -> np.ndarray:
        n = r.length(8, "an f64 array")
        # A copy, so the array owns its memory and is writable, in native byte order.
        return np.frombuffer(r.take(8 * n), dtype="<f8").astype(np.float64)


class Vec(Codec):
    """``Vec<T>`` as a list."""

    min_size = 8

    def __init__(self, item: Any):
        self.item = _resolve(item)

    def write(self, out: bytearray, value: Sequence) -> None:
        out += _U64.pack(len(value))
        for v in value:
            self.item.write(out, v)

    def read(self, r: Reader) -> list:
        n = r.length(self.item.min_size, "a list")
        return [self.item.read(r) for _ in range(n)]


class Opt(Codec):
    """``Option<T>``: ``None`` or the value."""

    def __init__(self, item: Any):
        self.item = _resolve(item)

    def write(self, out: bytearray, value: Any) -> None:
        if value is None:
            out.append(0)
        else:
            out.append(1)
            self.item.write(out, value)

    def read(self, r: Reader) -> Any:
        tag = r.take(1)[0]
        if tag == 0:
            return None
        if tag == 1:
            return self.item.read(r)
        raise WireError("malformed", f"option tag is {tag}, not 0 or 1")


class Pair(Codec):
    """A Rust ``(u64, u64)``, as a tuple."""

    def __init__(self, a: Codec, b: Codec):
        self.a, self.b = a, b
        self.min_size = a.min_size + b.min_size

    def write(self, out: bytearray, value: Any) -> None:
        first, second = value
        self.a.write(out, first)
        self.b.write(out, second)

    def read(self, r: Reader) -> tuple:
        return (self.a.read(r), self.b.read(r))


_U64 = struct.Struct("<Q")
_F64_STRUCT = struct.Struct("<d")
U8 = _Int("B", 8)
U16 = _Int("H", 16)
U32 = _Int("I", 32)
U64 = _Int("Q", 64)
F64 = _F64()
BOOL = _Bool()
STR = _Str()
F64S = _F64s()


def header() -> bytearray:
    return bytearray(MAGIC + struct.pack("<H", PROTOCOL_VERSION))


def open_payload(data: bytes | bytearray | memoryview) -> Reader:
    """Checks size, magic and version; returns a reader positioned at the body."""
    n = len(data)
    if n > MAX_MESSAGE_BYTES:
        raise WireError("oversize", f"payload of {n} bytes exceeds the limit of {MAX_MESSAGE_BYTES}")
    if n < HEADER_LEN:
        raise WireError("malformed", f"payload of {n} bytes is shorter than the {HEADER_LEN}-byte header")
    r = Reader(data)
    magic = bytes(r.take(4))
    if magic != MAGIC:
        raise WireError("malformed", f"not an ILC payload: magic bytes are {magic.hex(' ')}, expected 49 4c 43 00")
    (version,) = struct.unpack("<H", r.take(2))
    if version != PROTOCOL_VERSION:
        raise WireError(
            "bad-version",
            f"protocol version mismatch: ours is {PROTOCOL_VERSION}, theirs is {version}",
        )
    return r
