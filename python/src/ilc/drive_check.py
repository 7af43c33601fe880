"""The plant's own check of every input before it is driven, as the Rust bridge does it
(plant-sim/src/guarded_drive.rs, core/src/envelope.rs ``Envelope::check``), and the state
file that keeps the last input driven across restarts (plant-sim/src/state_file.rs).

An input meets the limits when every sample is finite and within ``[u_min, u_max]``, every
step ``|u[k+1] − u[k]|`` is at most ``max_slew``, and ``RMS(u − u_prev)`` is at most
``max_change_rms``, ``u_prev`` the last input driven (none before the first).

The state file is a comment line naming the axis and trial, then one sample per line (the
form ``ilc-plant-sim bridge --previous`` reads). It is replaced atomically: written to a
temporary file in the same directory, synced, renamed over the old one.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np

from .messages import Limits


def as_limits(limits: Union[Limits, Mapping[str, float]]) -> Limits:
    """``limits`` as a :class:`Limits`, refusing values that make no sense (ValueError
    naming the setting), as ``Envelope::new`` does."""
    if not isinstance(limits, Limits):
        limits = Limits(**dict(limits))
    for name in ("u_min", "u_max"):
        value = getattr(limits, name)
        if value is not None and not math.isfinite(value):
            raise ValueError(f"limits: {name} must be a finite number, got {value}")
    for name in ("max_slew", "max_change_rms"):
        value = getattr(limits, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"limits: {name} must be a finite number above 0, got {value}")
    if limits.u_min is not None and limits.u_max is not None and limits.u_min > limits.u_max:
        raise ValueError(f"limits: u_min = {limits.u_min} is above u_max = {limits.u_max}")
    return limits


def _num(v: float) -> str:
    """``v`` as Rust prints it in a message: integral values without ``.0``."""
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e16 else repr(float(v))


def violation(u: np.ndarray, limits: Limits, previous: Optional[np.ndarray]) -> Optional[str]:
    """Which sample of ``u`` breaks which limit, in the Rust bridge's words; None if none."""
    bad = np.flatnonzero(~np.isfinite(u))
    if bad.size:
        return f"u[{bad[0]}] is not a finite number"
    lo = -math.inf if limits.u_min is None else limits.u_min
    hi = math.inf if limits.u_max is None else limits.u_max
    outside = np.flatnonzero((u < lo) | (u > hi))
    if outside.size:
        k = int(outside[0])
        if u[k] < lo:
            return f"u[{k}] = {_num(u[k])} is below u_min = {_num(lo)}"
        return f"u[{k}] = {_num(u[k])} is above u_max = {_num(hi)}"
    if limits.max_slew is not None and len(u) > 1:
        steps = np.diff(u)
        steep = np.flatnonzero(np.abs(steps) > limits.max_slew)
        if steep.size:
            k = int(steep[0])
            return f"u[{k + 1}] − u[{k}] = {_num(steps[k])} exceeds max_slew = {_num(limits.max_slew)}"
    if limits.max_change_rms is not None and previous is not None:
        if len(previous) != len(u):
            return f"the input has {len(u)} samples, the previous one {len(previous)}"
        rms = float(np.sqrt(np.mean((u - previous) ** 2))) if len(u) else 0.0
        if rms > limits.max_change_rms:
            return (
                f"the RMS change from the previous input is {_num(rms)}, above "
                f"max_change_rms = {_num(limits.max_change_rms)}"
            )
    return None


def read_state(path: Union[str, os.PathLike]) -> Optional[np.ndarray]:
    """The input kept in the state file ``path``; None if it does not exist yet. A line that
    is not a finite number raises ValueError naming the file and line."""
    path = Path(path)
    if not path.exists():
        return None
    values = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("#"):
            continue
        for word in line.split():
            try:
                v = float(word)
            except ValueError:
                raise ValueError(f"state file {path}, line {i}: `{word}` is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"state file {path}, line {i}: {word} is not a finite number")
            values.append(v)
    return np.array(values, dtype=np.float64)


def write_state(path: Union[str, os.PathLike], axis: str, trial: int, u: np.ndarray) -> None:
    """Replaces the state file ``path`` by ``u``, driven as trial ``trial`` of ``axis``."""
    path = Path(path)
    text = f"# last input driven on axis {axis}: trial {trial}\n" + "".join(f"{float(v)!r}\n" for v in u)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
