"""The plant loop of proto/README.md, as an iterator of trials::

    for trial in ilc.Plant("x", connect="tcp/127.0.0.1:7447"):
        trial.report(drive(trial.u))

While it runs the plant holds its liveliness token ``<ns>/alive/plant/<id>``. It asks for the
current input with an InputRequest, then for the axis's definition (reference, sample period,
limits) with a ConfigRequest, and yields one :class:`Trial` per input. As the Rust plant
(plant-sim/src/plant_loop.rs) does:

- only a reply from the session holding the axis's owner token is taken, and only an input
  for this axis; the reply to the report of trial k must be the input for k + 1, else it is
  not yielded and the current input is fetched instead;
- a request nobody (or only a stranger) answers, a ``storage`` refusal (the server could
  not commit, a full disk say) and a ``busy`` one (the axis's queue was full), is resent byte
  for byte after a backoff doubling from 0.1 s
  to 5 s (the server answers a resent report with the same input);
- any other ErrorReply raises :class:`ServerError`, except that a report the server calls a
  future iteration (the axis was reset meanwhile) makes the plant fetch the current input
  once and go on; a denied request raises :class:`Denied`.

With ``task`` the plant runs that task of the axis (``ilc_proto::tasks``): every
InputRequest and TrialReport, resends included, names it, so the first request switches
the axis to it, and after a future-iteration refusal (another plant or client switched the
axis meanwhile) the input asked for is the task's again, and ``trial.reference`` is the
task's (a ConfigRequest naming it).

With ``limits`` (an :class:`ilc.Limits` or a dict of its fields) every input is checked
before it is yielded: one outside them raises :class:`UnsafeInput`, naming the sample and the
limit, and is never handed to the drive. ``max_change_rms`` is measured from the last input
driven; with ``state_file`` that input is kept on disk (written when the trial is reported,
before the report is sent), so the check holds across restarts.
"""

from __future__ import annotations

import logging
import time
from typing import Iterator, Optional, Sequence

import numpy as np

from . import drive_check
from . import reference as reference_mod
from .errors import LinkError, NoReply, NotOwner, ServerError, UnexpectedReply, UnsafeInput
from .keys import validate_axis_id, validate_task_name
from .link import Link
from .messages import (
    AxisConfig,
    AxisDefinition,
    AxisStatus,
    ConfigRequest,
    DriveReport,
    ErrorCode,
    InputRequest,
    Limits,
    Message,
    NextInput,
    StatusRequest,
    TrialReport,
    encode,
)
from .wire import MAX_DRIVE_MESSAGE_LEN

log = logging.getLogger("ilc.plant")


class Trial:
    """One trial to drive: ``iteration``, the input ``u`` (read-only float64 array) and what
    the server said with it. Drive it, then call :meth:`report` exactly once."""

    def __init__(self, plant: "Plant", next_input: NextInput):
        self._plant = plant
        self.next_input = next_input
        self.iteration: int = next_input.iteration
        self.u: np.ndarray = next_input.u
        self.u.setflags(write=False)
        self.reply: Optional[NextInput] = None

    @property
    def reference(self) -> np.ndarray:
        """The reference r the task tracks (e = r − y)."""
        return self._plant.reference

    @property
    def sample_period(self) -> float:
        return self._plant.sample_period

    @property
    def e_rms(self) -> Optional[float]:
        """RMS error of the trial before this one; None for iteration 1."""
        return self.next_input.e_rms

    @property
    def held(self):
        """The axis's Hold while it is held (``u`` is then the held input), else None."""
        return self.next_input.held

    def report(
        self,
        y,
        *,
        failed: bool = False,
        status: int = 0,
        timestamps=None,
        message: str = "",
        started_unix_ns: Optional[int] = None,
        y_clean=None,
    ) -> NextInput:
        """Sends the measured output ``y`` (one sample per sample of ``u``) and returns the
        server's answer. The drive's metadata (``failed``, ``status``, ``timestamps`` in
        seconds since the trigger, ``message``, ``started_unix_ns``) goes with it as a
        DriveReport whenever any of it is given. A failed trial is recorded and not learned,
        and the next trial (the next iteration) gets its input again."""
        if self.reply is not None:
            raise RuntimeError(f"trial {self.iteration} was reported already")
        y = _samples("y", y, len(self.u))
        y_clean = None if y_clean is None else _samples("y_clean", y_clean, len(self.u))
        drive = None
        if failed or status or timestamps is not None or message or started_unix_ns is not None:
            if len(message.encode()) > MAX_DRIVE_MESSAGE_LEN:
                raise ValueError(f"message is longer than {MAX_DRIVE_MESSAGE_LEN} bytes")
            drive = DriveReport(
                status=status,
                failed=bool(failed),
                started_unix_ns=started_unix_ns,
                timestamps=None if timestamps is None else _samples("timestamps", timestamps, len(self.u)),
                message=message,
            )
        report = TrialReport(
            axis=self._plant.axis,
            iteration=self.iteration,
            y=y,
            y_clean=y_clean,
            drive=drive,
            task=self._plant.task,
        )
        self._plant._driven(self)
        try:
            self.reply = self._plant._trial_request(report)
        except ServerError as e:
            if e.code != ErrorCode.FUTURE_ITERATION:
                raise
            log.warning(
                "axis %s: server is behind trial %d (axis reset, or switched to another task?): %s; "
                "fetching its current input",
                self._plant.axis, self.iteration, e.message,
            )
            self.reply = self._plant._trial_request(self._plant._input_request())
            return self.reply
        if self.reply.iteration != self.iteration + 1:
            # Not what was asked for: not driven. The server's current input is.
            log.warning(
                "axis %s: refusing the reply to the report of trial %d: it is the input for "
                "iteration %d, not %d; asking for the current input",
                self._plant.axis, self.iteration, self.reply.iteration, self.iteration + 1,
            )
            self.reply = self._plant._trial_request(self._plant._input_request())
        return self.reply


def _samples(what: str, values, n: int) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 1 or a.shape[0] != n:
        raise ValueError(f"{what} has shape {a.shape}, the input has {n} samples")
    return a


class Plant:
    """Drives one axis: iterate over it for its trials.

    ``until``: stop once that trial number has been reported and answered (absolute, so a
    restarted plant does not overrun); ``trials``: stop after this many trials from wherever
    the axis is (run again, it drives as many more); neither runs until the loop is left. An
    axis already past ``until`` runs nothing, which is logged. ``backoff``: the
    first and the longest wait between resends, in seconds. ``limits``: the drive's own
    limits (:class:`ilc.Limits` or a dict), checked on every input before it is yielded;
    ``state_file``: where the last input driven is kept for ``max_change_rms``; ``task``: the
    task of the axis to run, named in every request and report (see the module docs; None:
    the task the axis is on). The other options are those of :class:`ilc.link.Link` (``mode``, ``namespace``,
    ``timeout``, ``listen``, ``zenoh_config_file``).
    """

    def __init__(
        self,
        axis: str,
        connect: Optional[str | Sequence[str]] = None,
        *,
        until: Optional[int] = None,
        trials: Optional[int] = None,
        backoff: tuple[float, float] = (0.1, 5.0),
        limits: Optional[Limits | dict] = None,
        state_file=None,
        task: Optional[str] = None,
        **link_options,
    ):
        self.axis = validate_axis_id(axis)
        self.task = None if task is None else validate_task_name(task)
        if until is not None and trials is not None:
            raise ValueError("give until (a trial number) or trials (a count), not both")
        if trials is not None and trials < 0:
            raise ValueError(f"trials must be >= 0, got {trials}")
        self.until = until
        self.trials = trials
        self.backoff = backoff
        self.limits = None if limits is None else drive_check.as_limits(limits)
        self.state_file = state_file
        #: The last input handed to the drive (from ``state_file`` at start), for max_change_rms.
        self.last_driven: Optional[np.ndarray] = None
        self._connect = connect
        self._link_options = link_options
        self.link: Optional[Link] = None
        self._token = None
        self.definition: Optional[AxisConfig] = None
        self.reference: Optional[np.ndarray] = None
        self.sample_period: Optional[float] = None

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Drops the liveliness token and closes the session."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        if self.link is not None:
            self.link.close()
            self.link = None

    def __iter__(self) -> Iterator[Trial]:
        if self.link is not None:
            raise RuntimeError(f"plant for axis {self.axis} is running already")
        if self.state_file is not None:
            self.last_driven = drive_check.read_state(self.state_file)
        self.link = Link(self._connect, **self._link_options)
        try:
            token_key = self.link.keys.plant_token(self.axis)
            try:
                self._token = self.link.session.liveliness().declare_token(token_key)
            except Exception as e:
                raise LinkError(f"cannot declare the plant token {token_key}: {e}") from None
            next_input = self._trial_request(self._input_request())
            status_key = self.link.keys.status(self.axis)
            asked = ConfigRequest(axis=self.axis, task=self.task)
            definition = self._until_answered(status_key, asked, AxisDefinition)
            self.definition = definition.config
            self.sample_period = reference_mod.sample_period(self.definition.reference)
            self.reference = reference_mod.samples(self.definition.reference)
            self.reference.setflags(write=False)
            last = self.until
            if self.trials is not None:
                last = next_input.iteration + self.trials - 1
            elif last is not None and next_input.iteration > last:
                log.warning(
                    "axis %s is at trial %d, past until=%d: no trials run (trials=N drives N more)",
                    self.axis, next_input.iteration, last,
                )
            last_hold = None
            while last is None or next_input.iteration <= last:
                if next_input.held is not None and next_input.held != last_hold:
                    log.warning(
                        "axis %s is held (%s): driving its held input, learning paused until `ilc-client axis resume`",
                        self.axis, next_input.held,
                    )
                last_hold = next_input.held
                self._check(next_input)
                trial = Trial(self, next_input)
                yield trial
                if trial.reply is None:
                    raise RuntimeError(
                        f"trial {trial.iteration} of axis {self.axis} was not reported: "
                        "call trial.report(y) once per trial"
                    )
                next_input = trial.reply
        finally:
            self.close()

    def _input_request(self) -> InputRequest:
        return InputRequest(axis=self.axis, task=self.task)

    def _check(self, next_input: NextInput) -> None:
        """Refuses an input outside ``limits`` before anyone can drive it."""
        if self.limits is None:
            return
        u = np.asarray(next_input.u, dtype=np.float64)
        broken = drive_check.violation(u, self.limits, self.last_driven)
        if broken is not None:
            log.error("axis %s: refusing to drive trial %d: %s", self.axis, next_input.iteration, broken)
            raise UnsafeInput(self.axis, next_input.iteration, broken)

    def _driven(self, trial: Trial) -> None:
        """Called once the drive took ``trial``'s input, before its report goes out."""
        self.last_driven = np.array(trial.u, dtype=np.float64)
        if self.state_file is not None:
            drive_check.write_state(self.state_file, self.axis, trial.iteration, trial.u)

    def _trial_request(self, msg: Message) -> NextInput:
        return self._until_answered(self.link.keys.trial(self.axis), msg, NextInput)

    def _until_answered(self, key: str, msg: Message, want: type):
        """Sends ``msg`` until the axis's owner replies with a ``want`` for this axis, waiting
        longer after each silence, stranger's reply, ``storage`` or ``busy`` refusal or reply
        for another axis; the bytes never change, so the server can recognise a resend."""
        payload = encode(msg)
        wait, longest = self.backoff
        while True:
            try:
                reply = self.link.request_from_owner(self.axis, key, msg, payload)
            except ServerError as e:
                if e.code not in (ErrorCode.STORAGE, ErrorCode.BUSY):
                    raise
                why = "the axis is busy" if e.code == ErrorCode.BUSY else "the server could not store"
                log.warning("axis %s: %s: %s; resending %s in %.1f s", self.axis, why, e.message, type(msg).__name__, wait)
                reply = None
            except (NoReply, NotOwner, LinkError) as e:
                log.warning("axis %s: %s; resending %s in %.1f s", self.axis, e, type(msg).__name__, wait)
                reply = None
            if reply is not None and not isinstance(reply, want):
                raise UnexpectedReply(key, want.__name__, type(reply).__name__)
            if reply is not None and _axis_of(reply) != self.axis:
                log.warning("axis %s: refusing a %s for axis %s; asking again", self.axis, want.__name__, _axis_of(reply))
                reply = None
            if reply is not None:
                return reply
            time.sleep(wait)
            wait = min(wait * 2, longest)


def _axis_of(reply) -> str:
    """The axis a NextInput, an AxisDefinition or an AxisStatus is for."""
    if isinstance(reply, AxisDefinition):
        return reply.config.id
    return reply.id if isinstance(reply, AxisStatus) else reply.axis
