"""The shape serde_json gives a Rust message, from a decoded Python one, so the two can be
compared value by value. serde tags enums externally (``{"Variant": fields}``, a unit
variant as its name), except the spec enums ``Schedule`` and ``ReferenceSpec``, which carry
a kebab-case ``kind`` tag in human-readable formats; a newtype variant is its inner value.
"""

import enum
import re

import numpy as np

import ilc
from ilc.schema import Struct, Variant

# Python variant classes named after the Rust struct a variant wraps, not the variant.
RUST_NAME = {
    ilc.InversionSpec: "Inversion",
    ilc.FrfSpec: "Frf",
    ilc.LiftedSpec: "Lifted",
    # TaskStart's variants (kebab-case in serde); AxisEvent has a Resumed of its own.
    ilc.ResumedStart: "resumed",
    ilc.WarmStart: "warm",
    ilc.FreshStart: "fresh",
}
# Rust newtype variants whose Python class has one field holding the inner value.
NEWTYPE = {ilc.CreateAxis: "config", ilc.Held: "hold"}
KIND_TAGGED = (ilc.Schedule, ilc.ReferenceSpec)


def kebab(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "-", name).lower()


def to_serde(v):
    if isinstance(v, ilc.TrialOutcome):
        return v.name.capitalize()  # a plain unit enum: the Rust variant name
    if isinstance(v, enum.Enum):
        return v.value  # ErrorCode and SweepEnd are kebab-case in serde
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [to_serde(x) for x in v]
    if isinstance(v, Struct):
        fields = {name.rstrip("_"): to_serde(getattr(v, name)) for name, _ in v._wire}
        if isinstance(v, KIND_TAGGED):
            return {"kind": kebab(type(v).__name__), **fields}
        if isinstance(v, Variant):
            name = RUST_NAME.get(type(v), type(v).__name__)
            if type(v) in NEWTYPE:
                return {name: fields[NEWTYPE[type(v)]]}
            return {name: fields} if fields else name
        return fields
    raise TypeError(f"no serde shape for {v!r}")
