"""How the message types declare their wire layout: dataclasses whose fields carry a codec.

A struct's fields are written in declaration order, with no names and no padding. An enum
with data is a base class whose variants are subclasses, each with a fixed index: a u32
index, then the variant's fields. An enum without data is a ``str`` :class:`enum.Enum` whose
members are written as their u32 position.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any, Callable

import numpy as np

from .wire import U32, Codec, Reader, WireError


def wire(codec: Any, default: Any = dataclasses.MISSING, factory: Callable[[], Any] | None = None):
    """A dataclass field written with ``codec`` (a :class:`Codec`, a struct class or an enum)."""
    metadata = {"codec": codec}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def codec_of(x: Any) -> Codec:
    if isinstance(x, Codec):
        return x
    if isinstance(x, type) and issubclass(x, enum.Enum):
        return UnitEnumCodec(x)
    if isinstance(x, type) and hasattr(x, "_codec"):
        return x._codec
    raise TypeError(f"no wire codec for {x!r}")


def _values_equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


class Struct:
    """Base of every wire struct: field-by-field equality that understands numpy arrays."""

    _wire: list[tuple[str, Codec]] = []

    def __eq__(self, other: object) -> bool:
        if type(self) is not type(other):
            return NotImplemented
        return all(_values_equal(getattr(self, n), getattr(other, n)) for n, _ in self._wire)

    __hash__ = None  # type: ignore[assignment]


class StructCodec(Codec):
    def __init__(self, cls: type):
        self.cls = cls

    @property
    def min_size(self) -> int:  # type: ignore[override]
        return sum(c.min_size for _, c in self.cls._wire) or 1

    def write(self, out: bytearray, value: Any) -> None:
        if not isinstance(value, self.cls):
            raise WireError("malformed", f"expected a {self.cls.__name__}, got {value!r}")
        for name, c in self.cls._wire:
            try:
                c.write(out, getattr(value, name))
            except WireError as e:
                raise WireError(e.code, f"{self.cls.__name__}.{name}: {e.message}") from None

    def read(self, r: Reader) -> Any:
        return self.cls(**{name: c.read(r) for name, c in self.cls._wire})


def struct(cls: type) -> type:
    """Makes ``cls`` a keyword-only dataclass whose fields are its wire layout."""
    cls = dataclasses.dataclass(kw_only=True, eq=False)(cls)
    cls._wire = [(f.name, codec_of(f.metadata["codec"])) for f in dataclasses.fields(cls)]
    if "_codec" not in cls.__dict__:
        cls._codec = StructCodec(cls)
    return cls


class Variant(Struct):
    """Base of an enum with data; subclasses register with :func:`variant`."""

    _variants: list[type] = []
    _index: int = -1

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if Variant in cls.__bases__:
            cls._variants = []
            cls._codec = EnumCodec(cls)


def variant(index: int) -> Callable[[type], type]:
    """Registers the decorated class as variant ``index`` of its enum base class."""

    def register(cls: type) -> type:
        cls = struct(cls)
        base = next(b for b in cls.__mro__[1:] if Variant in b.__bases__)
        if index != len(base._variants):
            raise TypeError(f"{cls.__name__}: variant {index} declared out of order")
        cls._index = index
        cls._codec = StructCodec(cls)
        base._variants.append(cls)
        return cls

    return register


class EnumCodec(Codec):
    min_size = 4

    def __init__(self, base: type):
        self.base = base

    def write(self, out: bytearray, value: Any) -> None:
        if not isinstance(value, self.base) or type(value)._index < 0:
            raise WireError("malformed", f"expected a {self.base.__name__} variant, got {value!r}")
        U32.write(out, type(value)._index)
        type(value)._codec.write(out, value)

    def read(self, r: Reader) -> Any:
        index = U32.read(r)
        if index >= len(self.base._variants):
            raise WireError("malformed", f"unknown variant {index} of {self.base.__name__}")
        return self.base._variants[index]._codec.read(r)


class UnitEnumCodec(Codec):
    min_size = 4

    def __init__(self, cls: type[enum.Enum]):
        self.members = list(cls)
        self.cls = cls

    def write(self, out: bytearray, value: Any) -> None:
        try:
            U32.write(out, self.members.index(self.cls(value)))
        except ValueError:
            raise WireError("malformed", f"{value!r} is not a {self.cls.__name__}") from None

    def read(self, r: Reader) -> Any:
        index = U32.read(r)
        if index >= len(self.members):
            raise WireError("malformed", f"unknown variant {index} of {self.cls.__name__}")
        return self.members[index]


class Names(str, enum.Enum):
    """An enum without data, named by its kebab-case value (``ErrorCode.CONFLICT == "conflict"``)."""

    def __str__(self) -> str:
        return self.value
