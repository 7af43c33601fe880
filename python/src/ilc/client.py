"""Looking at axes and administering them: status, history, signals, runs, export, definition,
create, reset, hold, resume. ``Client`` keeps one session; the module functions of the same
names open one for a single call.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence, TypeVar

import numpy as np

from .errors import ServerError, UnexpectedReply
from .keys import validate_axis_id, validate_task_name
from .link import Link
from .messages import (
    AxisConfig,
    AxisDefinition,
    AxisStatus,
    AddTask,
    Chirp,
    ConfigRequest,
    Constant,
    CreateAxis,
    CreateAxisWithInput,
    ErrorCode,
    ExportRequest,
    FrequencyResponse,
    FrfRequest,
    FrfSpec,
    GainSpec,
    Guard,
    Harmonic,
    History,
    HistoryRequest,
    HoldAxis,
    InversionSpec,
    LawSpec,
    LiftedSpec,
    Limits,
    Message,
    NextInput,
    ReferenceSpec,
    RemoveAxis,
    RemoveTask,
    ResetAxis,
    ResumeAxis,
    RunsRequest,
    Runs,
    RunSummary,
    SetLimits,
    Signals,
    SignalsRequest,
    StatusRequest,
    TrialRecord,
)
from .wire import MAX_HISTORY_RECORDS

M = TypeVar("M", bound=Message)


def _nan_if_none(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


@dataclasses.dataclass(eq=False)
class HistoryTable:
    """Per-trial records of one run, as columns. Quantities a record may lack (the noise-free
    error, a gain, the drive's status) are float64 with NaN where absent."""

    axis: str
    records: list[TrialRecord]

    def __len__(self) -> int:
        return len(self.records)

    @property
    def iteration(self) -> np.ndarray:
        return np.array([r.iteration for r in self.records], dtype=np.uint64)

    @property
    def e_rms(self) -> np.ndarray:
        return np.array([r.e_rms for r in self.records], dtype=np.float64)

    @property
    def e_rms_noise_free(self) -> np.ndarray:
        return _nan_if_none(r.e_rms_noise_free for r in self.records)

    @property
    def iteration_gain(self) -> np.ndarray:
        return _nan_if_none(r.gain.iteration_gain if r.gain else None for r in self.records)

    @property
    def unix_ms(self) -> np.ndarray:
        return np.array([r.unix_ms for r in self.records], dtype=np.uint64)

    @property
    def outcome(self) -> np.ndarray:
        """Outcome names (``learned``, ``tripped``, ``held``, ``restarted``, ``failed``)."""
        return np.array([r.outcome.value for r in self.records], dtype=str)

    @property
    def clamp_samples(self) -> np.ndarray:
        return np.array([r.clamp.samples if r.clamp else 0 for r in self.records], dtype=np.uint32)

    @property
    def drive_status(self) -> np.ndarray:
        return _nan_if_none(r.drive_status for r in self.records)


class Client:
    """One session for many requests: ``with ilc.Client(connect=...) as c: c.status()``.
    Takes the options of :class:`ilc.link.Link`."""

    def __init__(self, connect: Optional[str | Sequence[str]] = None, **link_options):
        self.link = Link(connect, **link_options)
        self.keys = self.link.keys

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.link.close()

    def _ask(self, key: str, msg: Message, want: type[M]) -> M:
        reply = self.link.request(key, msg)
        if not isinstance(reply, want):
            raise UnexpectedReply(key, want.__name__, type(reply).__name__)
        return reply

    def status(self, axis: Optional[str] = None) -> AxisStatus | list[AxisStatus]:
        """One axis's status, or every axis's (sorted by id) when ``axis`` is None."""
        if axis is not None:
            return self._ask(self.keys.status(axis), StatusRequest(axis=axis), AxisStatus)
        key = self.keys.status_all()
        replies = self.link.request_all(key, StatusRequest(axis=None))
        for reply in replies:
            if not isinstance(reply, AxisStatus):
                raise UnexpectedReply(key, "AxisStatus", type(reply).__name__)
        return sorted(replies, key=lambda s: s.id)

    def history(
        self, axis: str, *, from_: int = 1, to: Optional[int] = None, run: Optional[int] = None
    ) -> HistoryTable:
        """Records of iterations ``from_..=to`` (to the latest when None) of run ``run`` (None:
        the run in progress), fetched in pages of at most MAX_HISTORY_RECORDS."""
        key = self.keys.history(axis)
        records: list[TrialRecord] = []
        next_from = from_
        while True:
            request = HistoryRequest(axis=axis, from_=next_from, to=to, run=run)
            page = self._ask(key, request, History)
            full = len(page.records) >= MAX_HISTORY_RECORDS
            # A page must move forward; a server that repeats itself would loop us forever.
            records.extend(r for r in page.records if r.iteration >= next_from)
            last = records[-1].iteration if records else None
            if full and last is not None and last >= next_from and (to is None or last < to):
                next_from = last + 1
            else:
                return HistoryTable(axis=axis, records=records)

    def signals(self, axis: str, trial: int, *, run: Optional[int] = None) -> Signals:
        """The reference, input and output of one recorded trial."""
        request = SignalsRequest(axis=axis, run=run, iteration=trial)
        return self._ask(self.keys.history(axis), request, Signals)

    def runs(self, axis: str) -> list[RunSummary]:
        return self._ask(self.keys.history(axis), RunsRequest(axis=axis), Runs).runs

    def export(self, axis: str, task: Optional[str] = None) -> NextInput:
        """The learned input of ``task`` (None: of the task the axis is on); switches nothing."""
        if task is not None:
            validate_task_name(task)
        return self._ask(self.keys.export(axis), ExportRequest(axis=axis, task=task), NextInput)

    def definition(self, axis: str) -> AxisConfig:
        """The configuration the axis was created with (reference, law, limits)."""
        return self._ask(self.keys.status(axis), ConfigRequest(axis=axis), AxisDefinition).config

    def create_axis(self, config: AxisConfig, initial_input=None) -> AxisStatus:
        """Creates the axis; with ``initial_input`` (N samples) its first trial is driven with
        that input, projected onto its limits, instead of u₁ = r."""
        validate_axis_id(config.id)
        if initial_input is None:
            request = CreateAxis(config=config)
        else:
            request = CreateAxisWithInput(config=config, initial_input=initial_input)
        return self._ask(self.keys.admin(), request, AxisStatus)

    def frequency_response(self, axis: str) -> FrequencyResponse:
        """The plant's frequency response Ĝ(k) as the axis's law estimates it (``ag-frf``,
        ``ag-lifted``), with its variance per bin; ``no-model`` for the inversion laws."""
        return self._ask(self.keys.status(axis), FrfRequest(axis=axis), FrequencyResponse)

    def reset_axis(self, axis: str) -> AxisStatus:
        return self._ask(self.keys.admin(), ResetAxis(axis=validate_axis_id(axis)), AxisStatus)

    def hold_axis(self, axis: str) -> AxisStatus:
        return self._ask(self.keys.admin(), HoldAxis(axis=validate_axis_id(axis)), AxisStatus)

    def resume_axis(self, axis: str) -> AxisStatus:
        return self._ask(self.keys.admin(), ResumeAxis(axis=validate_axis_id(axis)), AxisStatus)

    def set_limits(self, axis: str, limits: Limits, guard: Guard) -> AxisStatus:
        """Replaces the axis's limits and guard (all of them: read them from :meth:`status`
        first to change one); the current input is projected onto the new limits at once."""
        request = SetLimits(axis=validate_axis_id(axis), limits=limits, guard=guard)
        return self._ask(self.keys.admin(), request, AxisStatus)

    def add_task(self, axis: str, name: str, reference: ReferenceSpec) -> AxisStatus:
        """Adds task ``name`` tracking ``reference`` (the axis's N and T) to the axis; its first
        trial starts from the law's model of the plant. The status lists every task."""
        request = AddTask(axis=validate_axis_id(axis), name=validate_task_name(name), reference=reference)
        return self._ask(self.keys.admin(), request, AxisStatus)

    def remove_task(self, axis: str, name: str) -> AxisStatus:
        """Removes task ``name`` (refused, axis-in-use, for the one the axis is on); its trials
        stay in the history under its id."""
        request = RemoveTask(axis=validate_axis_id(axis), name=validate_task_name(name))
        return self._ask(self.keys.admin(), request, AxisStatus)

    def remove_axis(self, axis: str) -> list[RunSummary]:
        """Takes the axis out of its server, archiving its runs; refused (axis-in-use) while
        its plant is online. Returns its runs, readable by :meth:`history` with ``run``."""
        return self._ask(self.keys.admin(), RemoveAxis(axis=validate_axis_id(axis)), Runs).runs


#: The presets of ``ilc-client axis create --preset`` (ilc_core's ``law::grammar``), as laws.
PRESETS = ("mfiic", "nliic", "ag-mfiic", "ag-frf", "ag-lifted")


def preset(name: str, *, eps: Optional[float] = None) -> LawSpec:
    """The law of preset ``name`` with nothing overridden, as the server resolves it; ``nliic``
    needs its raised-cosine ``eps`` (in |Y(k)|), and only it takes one."""
    if name == "nliic" and eps is None:
        raise ValueError("nliic needs its raised-cosine eps (in |Y(k)|)")
    if name != "nliic" and eps is not None:
        raise ValueError(f"preset {name} takes no eps")
    if name == "mfiic":
        return InversionSpec(name=name, gain=GainSpec(schedule=Constant(c=1.0)))
    if name == "nliic":
        return InversionSpec(name=name, gain=GainSpec(schedule=Constant(c=1.0), raised_cosine_eps=float(eps)))
    if name == "ag-mfiic":
        return InversionSpec(name=name, gain=GainSpec(schedule=Harmonic()))
    if name == "ag-frf":
        return FrfSpec(name=name, gain=GainSpec(schedule=Harmonic()), forgetting=1.0)
    if name == "ag-lifted":
        return LiftedSpec(name=name, gain=GainSpec(schedule=Harmonic(), floor=0.01), taps=128, regularisation=1e-3)
    raise ValueError(f"unknown preset {name!r} (presets: {', '.join(PRESETS)})")


def chirp(*, amplitude: float = 1.0, f0: float = 0.0, f1: float = 100.0, n: int = 2000, sample_period: float = 1e-3) -> Chirp:
    """A chirp reference with the defaults of ``ilc-client axis create``."""
    return Chirp(amplitude=float(amplitude), f0=float(f0), f1=float(f1), n=int(n), sample_period=float(sample_period))


def create_axis(
    axis: str,
    *,
    law: str | LawSpec = "ag-mfiic",
    reference: Optional[ReferenceSpec] = None,
    limits: Optional[Limits] = None,
    guard: Optional[Guard] = None,
    units: Optional[str] = None,
    input_units: Optional[str] = None,
    initial_input=None,
    exist_ok: bool = False,
    connect=None,
    **link_options,
) -> AxisStatus:
    """Creates ``axis`` on its server: ``law`` a preset name (see :func:`preset`) or a law,
    ``reference`` the chirp of :func:`chirp` unless given; ``units`` (of r, y, e) and
    ``input_units`` (of u) label what status and plots show; ``initial_input`` (N samples)
    drives the first trial instead of u₁ = r. With ``exist_ok`` an axis of that id already
    there is kept as it is (its status is returned, whatever it was created with); otherwise
    that is a :class:`ServerError` ``axis-exists``."""
    config = AxisConfig(
        id=validate_axis_id(axis),
        law=preset(law) if isinstance(law, str) else law,
        reference=chirp() if reference is None else reference,
        limits=Limits() if limits is None else limits,
        guard=Guard() if guard is None else guard,
        units=units,
        input_units=input_units,
    )
    with Client(connect, **link_options) as c:
        try:
            return c.create_axis(config, initial_input)
        except ServerError as e:
            if exist_ok and e.code == ErrorCode.AXIS_EXISTS:
                return c.status(axis)
            raise


def status(axis: Optional[str] = None, *, connect=None, **link_options) -> AxisStatus | list[AxisStatus]:
    """:meth:`Client.status` over a session of its own."""
    with Client(connect, **link_options) as c:
        return c.status(axis)


def history(axis: str, *, from_: int = 1, to=None, run=None, connect=None, **link_options) -> HistoryTable:
    """:meth:`Client.history` over a session of its own."""
    with Client(connect, **link_options) as c:
        return c.history(axis, from_=from_, to=to, run=run)


def signals(axis: str, trial: int, *, run=None, connect=None, **link_options) -> Signals:
    """:meth:`Client.signals` over a session of its own."""
    with Client(connect, **link_options) as c:
        return c.signals(axis, trial, run=run)
