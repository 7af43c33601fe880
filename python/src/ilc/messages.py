"""Every message of proto/README.md, with every nested type and enum, in wire order.

Field order is the wire order; names follow the Rust types (``from`` is ``from_``, a Python
keyword). Sample arrays decode to float64 numpy arrays and encode from any sequence of
numbers. :func:`encode` and :func:`decode` turn a :class:`Message` into a payload and back.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .schema import Names, Struct, Variant, codec_of, struct, variant, wire
from .wire import (
    BOOL,
    F64,
    F64S,
    MAX_MESSAGE_BYTES,
    STR,
    U32,
    U64,
    Opt,
    Pair,
    Vec,
    WireError,
    header,
    open_payload,
)

# --- enums without data ------------------------------------------------------------------


class ErrorCode(Names):
    """Why a request failed; the position is the wire index."""

    BAD_VERSION = "bad-version"
    MALFORMED = "malformed"
    OVERSIZE = "oversize"
    UNKNOWN_AXIS = "unknown-axis"
    WRONG_LENGTH = "wrong-length"
    NON_FINITE = "non-finite"
    FUTURE_ITERATION = "future-iteration"
    AXIS_EXISTS = "axis-exists"
    AXIS_STOPPED = "axis-stopped"
    INVALID_CONFIG = "invalid-config"
    STORAGE = "storage"
    INTERNAL = "internal"
    UNEXPECTED_MESSAGE = "unexpected-message"
    UNKNOWN_RUN = "unknown-run"
    HOLD_STATE = "hold-state"
    TOO_MANY_AXES = "too-many-axes"
    CONFLICT = "conflict"
    NO_SIGNALS = "no-signals"
    TOO_MANY_RUNS = "too-many-runs"
    AXIS_IN_USE = "axis-in-use"
    OUT_OF_SERVICE = "out-of-service"
    NO_MODEL = "no-model"
    BUSY = "busy"
    UNKNOWN_TASK = "unknown-task"


class TrialOutcome(Names):
    """What became of an accepted trial report."""

    LEARNED = "learned"
    TRIPPED = "tripped"
    HELD = "held"
    RESTARTED = "restarted"
    FAILED = "failed"


class SweepEnd(Names):
    """Where a chirp's sweep ends: t_end = N·T or (N − 1)·T."""

    TRIAL_END = "trial-end"
    LAST_SAMPLE = "last-sample"


class Boundary(Names):
    """How trials join, for max_slew across the boundary: u[N−1] → u[0] (periodic), or
    u_rest → u[0] and u[N−1] → u_rest (from-rest)."""

    PERIODIC = "periodic"
    FROM_REST = "from-rest"


# --- the safety envelope -----------------------------------------------------------------


@struct
class Limits(Struct):
    u_min: Optional[float] = wire(Opt(F64), None)
    u_max: Optional[float] = wire(Opt(F64), None)
    max_slew: Optional[float] = wire(Opt(F64), None)
    max_change_rms: Optional[float] = wire(Opt(F64), None)
    boundary: Optional[Boundary] = wire(Opt(codec_of(Boundary)), None)
    u_rest: Optional[float] = wire(Opt(F64), None)


@struct
class Guard(Struct):
    diverge_factor: Optional[float] = wire(Opt(F64), None)
    abort_rms: Optional[float] = wire(Opt(F64), None)
    gain_drop: Optional[float] = wire(Opt(F64), None)


@struct
class ClampSummary(Struct):
    samples: int = wire(U32)
    max_shift: float = wire(F64)
    rms_shift: float = wire(F64)


@struct
class ClampTotals(Struct):
    inputs: int = wire(U64, 0)
    samples: int = wire(U64, 0)
    max_shift: float = wire(F64, 0.0)


@struct
class Binding(Struct):
    """The limits the current input sits on (``AxisStatus.limited``)."""

    u_min: bool = wire(BOOL, False)
    u_max: bool = wire(BOOL, False)
    max_slew: bool = wire(BOOL, False)
    max_change_rms: bool = wire(BOOL, False)


class HoldReason(Variant):
    """Why an axis is held."""


@variant(0)
class Diverged(HoldReason):
    e_rms: float = wire(F64)
    best_e_rms: float = wire(F64)
    diverge_factor: float = wire(F64)


@variant(1)
class Aborted(HoldReason):
    e_rms: float = wire(F64)
    abort_rms: float = wire(F64)


@variant(2)
class Manual(HoldReason):
    pass


@variant(3)
class GainDropped(HoldReason):
    gain: float = wire(F64)
    estimate: float = wire(F64)
    gain_drop: float = wire(F64)


@struct
class Hold(Struct):
    reason: HoldReason = wire(HoldReason)
    trial: int = wire(U64)
    rollback_to: Optional[int] = wire(Opt(U64), None)
    unix_ms: int = wire(U64)


class AxisEvent(Variant):
    """Something that happened to an axis besides a trial."""


@variant(0)
class Held(AxisEvent):
    hold: Hold = wire(Hold)


@variant(1)
class Resumed(AxisEvent):
    iteration: int = wire(U64)
    unix_ms: int = wire(U64)


@variant(2)
class Reset(AxisEvent):
    archived: int = wire(U64)
    unix_ms: int = wire(U64)


@variant(3)
class PlantChanged(AxisEvent):
    trial: int = wire(U64)
    unix_ms: int = wire(U64)


@variant(4)
class Conflict(AxisEvent):
    """A report for ``trial``, recorded with another y, was refused: a second plant drives
    the axis. ``conflicts`` counts them in this run."""

    trial: int = wire(U64)
    conflicts: int = wire(U64)
    unix_ms: int = wire(U64)


# --- configuration -----------------------------------------------------------------------


class Schedule(Variant):
    """Iteration-axis part of the learning gain ρ_i."""


@variant(0)
class Constant(Schedule):
    c: float = wire(F64)


@variant(1)
class Harmonic(Schedule):
    pass


@variant(2)
class Power(Schedule):
    alpha: float = wire(F64)


@struct
class GainSpec(Struct):
    schedule: Schedule = wire(Schedule)
    floor: float = wire(F64, 0.0)
    raised_cosine_eps: Optional[float] = wire(Opt(F64), None)
    threshold_rel: float = wire(F64, 1e-9)


class LawSpec(Variant):
    """A learning law, one variant per family."""


@variant(0)
class InversionSpec(LawSpec):
    name: str = wire(STR)
    gain: GainSpec = wire(GainSpec)


@variant(1)
class FrfSpec(LawSpec):
    name: str = wire(STR)
    gain: GainSpec = wire(GainSpec)
    forgetting: float = wire(F64)


@variant(2)
class LiftedSpec(LawSpec):
    name: str = wire(STR)
    gain: GainSpec = wire(GainSpec)
    taps: int = wire(U32)
    regularisation: float = wire(F64)


class ReferenceSpec(Variant):
    """What an axis tracks."""


@variant(0)
class Chirp(ReferenceSpec):
    amplitude: float = wire(F64)
    f0: float = wire(F64)
    f1: float = wire(F64)
    n: int = wire(U64)
    sample_period: float = wire(F64)
    sweep_end: SweepEnd = wire(SweepEnd, SweepEnd.TRIAL_END)


@variant(1)
class Samples(ReferenceSpec):
    sample_period: float = wire(F64)
    values: np.ndarray = wire(F64S)


_PAIR = Pair(U64, U64)


@struct
class StageBounds(Struct):
    """Trial ranges (first, last), 1-based and inclusive; the paper's by default."""

    e1: tuple = wire(_PAIR, (1, 20))
    e2: tuple = wire(_PAIR, (21, 100))
    e3: tuple = wire(_PAIR, (101, 1000))


@struct
class StopRule(Struct):
    max_trials: Optional[int] = wire(Opt(U64), None)
    target_rms: Optional[float] = wire(Opt(F64), None)


@struct
class DetectorConfig(Struct):
    ratio: float = wire(F64, 1.5)
    persist: int = wire(U32, 3)
    warmup: int = wire(U32, 5)
    smoothing: float = wire(F64, 0.1)
    z: float = wire(F64, 8.0)


@struct
class AxisConfig(Struct):
    id: str = wire(STR)
    law: LawSpec = wire(LawSpec)
    reference: ReferenceSpec = wire(ReferenceSpec)
    stages: StageBounds = wire(StageBounds, factory=StageBounds)
    stop: StopRule = wire(StopRule, factory=StopRule)
    limits: Limits = wire(Limits, factory=Limits)
    guard: Guard = wire(Guard, factory=Guard)
    detector: Optional[DetectorConfig] = wire(Opt(DetectorConfig), None)
    units: Optional[str] = wire(Opt(STR), None)
    input_units: Optional[str] = wire(Opt(STR), None)


# --- records -----------------------------------------------------------------------------


@struct
class DriveReport(Struct):
    """What the drive says about a trial besides y."""

    status: int = wire(U32, 0)
    failed: bool = wire(BOOL, False)
    started_unix_ns: Optional[int] = wire(Opt(U64), None)
    timestamps: Optional[np.ndarray] = wire(Opt(F64S), None)
    message: str = wire(STR, "")


@struct
class GainSummary(Struct):
    iteration_gain: float = wire(F64)
    min: float = wire(F64)
    mean: float = wire(F64)
    max: float = wire(F64)
    bins_updated: int = wire(U32)


@struct
class StageMeans(Struct):
    e1: Optional[float] = wire(Opt(F64), None)
    e2: Optional[float] = wire(Opt(F64), None)
    e3: Optional[float] = wire(Opt(F64), None)


class TaskStart(Variant):
    """How the first trial of a task after a switch was driven (TrialRecord.task_start)."""


@variant(0)
class ResumedStart(TaskStart):
    """The task's own input, learned on its earlier trials (Rust ``TaskStart::Resumed``)."""


@variant(1)
class WarmStart(TaskStart):
    """The law's warm start from its model of the plant: ``modelled_bins`` of the
    ``excited_bins`` bins the reference excites were inverted (Rust ``TaskStart::Warm``)."""

    modelled_bins: int = wire(U32)
    excited_bins: int = wire(U32)


@variant(2)
class FreshStart(TaskStart):
    """u = r, as a new axis starts: the model could not be used (Rust ``TaskStart::Fresh``)."""


@struct
class TaskSummary(Struct):
    """One task of an axis in an AxisStatus; ``trials`` are of the run in progress."""

    id: int = wire(U32)
    name: str = wire(STR)
    trials: int = wire(U64, 0)
    last_e_rms: Optional[float] = wire(Opt(F64), None)
    best_e_rms: Optional[float] = wire(Opt(F64), None)


@struct
class TrialRecord(Struct):
    iteration: int = wire(U64)
    e_rms: float = wire(F64)
    e_rms_noise_free: Optional[float] = wire(Opt(F64), None)
    gain: Optional[GainSummary] = wire(Opt(GainSummary), None)
    unix_ms: int = wire(U64)
    clamp: Optional[ClampSummary] = wire(Opt(ClampSummary), None)
    outcome: TrialOutcome = wire(TrialOutcome, TrialOutcome.LEARNED)
    drive_status: Optional[int] = wire(Opt(U32), None)
    y_hash: Optional[int] = wire(Opt(U64), None)
    #: The id of the trial's task (TaskSummary.id; 0 before protocol 8).
    task: int = wire(U32, 0)
    #: Set on a task's first trial after a switch to it.
    task_start: Optional[TaskStart] = wire(Opt(TaskStart), None)


@struct
class RunSummary(Struct):
    run: int = wire(U64)
    law: str = wire(STR)
    trials: int = wire(U64)
    best_e_rms: Optional[float] = wire(Opt(F64), None)
    last_e_rms: Optional[float] = wire(Opt(F64), None)
    archived_unix_ms: Optional[int] = wire(Opt(U64), None)


def y_hash(y) -> int:
    """TrialRecord.y_hash of a measured output: FNV-1a 64 over its little-endian f64 bytes."""
    h = 0xCBF29CE484222325
    for b in np.asarray(y, dtype="<f8").tobytes():
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


# --- messages ----------------------------------------------------------------------------


class Message(Variant):
    """Every payload on the wire; the variant index is the wire tag."""


@variant(0)
class TrialReport(Message):
    axis: str = wire(STR)
    iteration: int = wire(U64)
    y: np.ndarray = wire(F64S)
    y_clean: Optional[np.ndarray] = wire(Opt(F64S), None)
    drive: Optional[DriveReport] = wire(Opt(DriveReport), None)
    #: The task the trial ran; None: the one the axis is on. Another is refused.
    task: Optional[str] = wire(Opt(STR), None)


@variant(1)
class InputRequest(Message):
    axis: str = wire(STR)
    #: The task to run next; None: the one the axis is on. Another switches the axis to it.
    task: Optional[str] = wire(Opt(STR), None)


@variant(2)
class NextInput(Message):
    axis: str = wire(STR)
    iteration: int = wire(U64)
    u: np.ndarray = wire(F64S)
    gain: Optional[GainSummary] = wire(Opt(GainSummary), None)
    e_rms: Optional[float] = wire(Opt(F64), None)
    clamp: Optional[ClampSummary] = wire(Opt(ClampSummary), None)
    held: Optional[Hold] = wire(Opt(Hold), None)


@variant(3)
class ErrorReply(Message):
    code: ErrorCode = wire(ErrorCode)
    message: str = wire(STR)


@variant(4)
class StatusRequest(Message):
    axis: Optional[str] = wire(Opt(STR), None)


@variant(5)
class AxisStatus(Message):
    id: str = wire(STR)
    law: str = wire(STR)
    n: int = wire(U32)
    iteration: int = wire(U64)
    trials_done: int = wire(U64)
    last_e_rms: Optional[float] = wire(Opt(F64), None)
    best_e_rms: Optional[float] = wire(Opt(F64), None)
    last_e_rms_noise_free: Optional[float] = wire(Opt(F64), None)
    stages: StageMeans = wire(StageMeans, factory=StageMeans)
    plant_online: bool = wire(BOOL, False)
    last_seen_unix_ms: Optional[int] = wire(Opt(U64), None)
    stopped: Optional[str] = wire(Opt(STR), None)
    held: Optional[Hold] = wire(Opt(Hold), None)
    clamps: ClampTotals = wire(ClampTotals, factory=ClampTotals)
    run: int = wire(U64, 1)
    limits: Limits = wire(Limits, factory=Limits)
    guard: Guard = wire(Guard, factory=Guard)
    conflicts: int = wire(U64, 0)
    server: str = wire(STR, "")
    limited: Optional[Binding] = wire(Opt(Binding), None)
    units: Optional[str] = wire(Opt(STR), None)
    input_units: Optional[str] = wire(Opt(STR), None)
    store_bytes: Optional[int] = wire(Opt(U64), None)
    disk_free_bytes: Optional[int] = wire(Opt(U64), None)
    #: The task the axis is on, and every task of the axis (at most 64).
    task: str = wire(STR, "default")
    tasks: list = wire(Vec(TaskSummary), factory=list)


@variant(6)
class HistoryRequest(Message):
    axis: str = wire(STR)
    from_: int = wire(U64, 1)
    to: Optional[int] = wire(Opt(U64), None)
    run: Optional[int] = wire(Opt(U64), None)


@variant(7)
class History(Message):
    axis: str = wire(STR)
    records: list = wire(Vec(TrialRecord), factory=list)


@variant(8)
class ExportRequest(Message):
    axis: str = wire(STR)
    #: The task whose learned input to send; None: the one the axis is on.
    task: Optional[str] = wire(Opt(STR), None)


@variant(9)
class CreateAxis(Message):
    """Rust's ``CreateAxis(AxisConfig)``: on the wire, the tag and then the AxisConfig."""

    config: AxisConfig = wire(AxisConfig)


@variant(10)
class ResetAxis(Message):
    axis: str = wire(STR)


@variant(11)
class Progress(Message):
    axis: str = wire(STR)
    record: TrialRecord = wire(TrialRecord)


@variant(12)
class HoldAxis(Message):
    axis: str = wire(STR)


@variant(13)
class ResumeAxis(Message):
    axis: str = wire(STR)


@variant(14)
class RunsRequest(Message):
    axis: str = wire(STR)


@variant(15)
class Runs(Message):
    axis: str = wire(STR)
    runs: list = wire(Vec(RunSummary), factory=list)


@variant(16)
class EventNotice(Message):
    axis: str = wire(STR)
    event: AxisEvent = wire(AxisEvent)


@variant(17)
class SignalsRequest(Message):
    axis: str = wire(STR)
    run: Optional[int] = wire(Opt(U64), None)
    iteration: int = wire(U64)


@variant(18)
class Signals(Message):
    axis: str = wire(STR)
    run: int = wire(U64)
    iteration: int = wire(U64)
    sample_period: float = wire(F64)
    reference: np.ndarray = wire(F64S)
    u: np.ndarray = wire(F64S)
    y: np.ndarray = wire(F64S)
    drive: Optional[DriveReport] = wire(Opt(DriveReport), None)


@variant(19)
class ConfigRequest(Message):
    axis: str = wire(STR)
    #: The task whose reference the definition holds; None: the axis's first task's.
    task: Optional[str] = wire(Opt(STR), None)


@variant(20)
class AxisDefinition(Message):
    config: AxisConfig = wire(AxisConfig)


@variant(21)
class SetLimits(Message):
    axis: str = wire(STR)
    limits: Limits = wire(Limits, factory=Limits)
    guard: Guard = wire(Guard, factory=Guard)


@variant(22)
class RemoveAxis(Message):
    axis: str = wire(STR)


@variant(23)
class HandoverAxis(Message):
    axis: str = wire(STR)
    to: str = wire(STR)


@variant(24)
class CreateAxisWithInput(Message):
    """An axis whose first trial is driven with ``initial_input`` (projected onto its limits)."""

    config: AxisConfig = wire(AxisConfig)
    initial_input: np.ndarray = wire(F64S)


@variant(25)
class FrfRequest(Message):
    axis: str = wire(STR)


@struct
class FrfBin(Struct):
    """Ĝ(k) as (re, im), None where no trial excited the bin, and its variance."""

    response: Optional[tuple] = wire(Opt(Pair(F64, F64)), None)
    variance: float = wire(F64, 0.0)


@variant(26)
class FrequencyResponse(Message):
    axis: str = wire(STR)
    law: str = wire(STR)
    n: int = wire(U32)
    sample_period: float = wire(F64)
    trials: float = wire(F64)
    bins: list = wire(Vec(FrfBin), factory=list)


@variant(27)
class AddTask(Message):
    """Add task ``name`` tracking ``reference`` (the axis's N and T) to ``axis`` (admin key);
    the reply is an AxisStatus."""

    axis: str = wire(STR)
    name: str = wire(STR)
    reference: ReferenceSpec = wire(ReferenceSpec)


@variant(28)
class RemoveTask(Message):
    """Remove task ``name`` (not the current one) from ``axis`` (admin key); its trials stay
    in the history under its id. The reply is an AxisStatus."""

    axis: str = wire(STR)
    name: str = wire(STR)


def encode(msg: Message) -> bytes:
    """Header and body; refused past MAX_MESSAGE_BYTES, since the peer would refuse it."""
    out = header()
    Message._codec.write(out, msg)
    if len(out) > MAX_MESSAGE_BYTES:
        raise WireError("oversize", f"payload of {len(out)} bytes exceeds the limit of {MAX_MESSAGE_BYTES}")
    return bytes(out)


def decode(data: bytes | bytearray | memoryview) -> Message:
    """Checks size, magic and version, then decodes a body that must use every byte."""
    r = open_payload(data)
    msg = Message._codec.read(r)
    if r.remaining():
        raise WireError("malformed", f"{r.remaining()} trailing bytes after a {type(msg).__name__}")
    return msg


#: The wire types and the codec functions; what ``from ilc.messages import *`` gives.
__all__ = [
    name for name, value in list(globals().items())
    if isinstance(value, type) and value.__module__ == __name__
] + ["encode", "decode", "y_hash"]
