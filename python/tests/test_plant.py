"""The plant loop against a scripted stand-in server (a Zenoh peer with the server's
queryables), for what the real server does not do on demand: stay silent, refuse, close a
query unanswered, answer with any error."""

import dataclasses
import threading
import time

import numpy as np
import pytest
import zenoh

import ilc
from conftest import free_port

IGNORE = "ignore"  # keep the query open and never answer: the plant's request times out
DROP = "drop"  # close the query unanswered at once, as access control does


class FakeServer:
    """Answers on ``ilc/axis/x/{trial,status}`` with ``script(msg)``: a Message, IGNORE or DROP."""

    def __init__(self, script, server_token=False, owner=True):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.script = script
        self.received: list[tuple[bytes, ilc.Message]] = []
        self.lock = threading.Lock()
        self.held_queries = []
        config = ilc.link.zenoh_config("peer", [], [self.endpoint], 1.0)
        self.session = zenoh.open(config)
        self.queryables = [self.session.declare_queryable(f"ilc/axis/x/{leaf}", self.on_query) for leaf in ("trial", "status")]
        self.token = self.session.liveliness().declare_token("ilc/alive/server/fake") if server_token else None
        # As a server serving x does: the plant takes replies only from this session.
        owner_key = f"ilc/owner/axis/x/fake/{self.session.zid()}"
        self.owner = self.session.liveliness().declare_token(owner_key) if owner else None

    def on_query(self, query):
        raw = query.payload.to_bytes()
        msg = ilc.decode(raw)
        with self.lock:
            self.received.append((raw, msg))
        answer = self.script(msg)
        if answer is IGNORE:
            self.held_queries.append(query)
        elif answer is not DROP:
            query.reply(query.key_expr, ilc.encode(answer))

    def messages(self, cls=ilc.Message):
        with self.lock:
            return [m for _, m in self.received if isinstance(m, cls)]

    def plant_online(self) -> bool:
        replies = self.session.liveliness().get("ilc/alive/plant/x", timeout=1.0)
        return any(r.ok is not None for r in replies)

    def close(self):
        self.held_queries.clear()
        self.session.close()


DEFINITION = ilc.AxisDefinition(
    config=ilc.AxisConfig(
        id="x",
        law=ilc.InversionSpec(name="mfiic", gain=ilc.GainSpec(schedule=ilc.Constant(c=1.0))),
        reference=ilc.Samples(sample_period=0.5, values=[1.0, 2.0, 4.0]),
    )
)


def next_input(iteration, **kw):
    return ilc.NextInput(axis="x", iteration=iteration, u=np.full(3, float(iteration)), **kw)


def learning(msg):
    """A well-behaved server: the input for iteration i is [i, i, i]."""
    if isinstance(msg, ilc.InputRequest):
        return next_input(1)
    if isinstance(msg, ilc.ConfigRequest):
        return DEFINITION
    if isinstance(msg, ilc.TrialReport):
        # After a failed trial too the next iteration comes (the real server resends its u).
        return next_input(msg.iteration + 1, e_rms=0.5)
    raise AssertionError(f"unexpected {msg}")


@pytest.fixture
def fake(request):
    servers = []

    def start(script=learning, **kw):
        s = FakeServer(script, **kw)
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.close()


def plant(server, **kw):
    connect = kw.pop("connect", server.endpoint)
    return ilc.Plant("x", connect, timeout=kw.pop("timeout", 1.0), backoff=(0.05, 0.1), **kw)


def test_the_loop_asks_for_its_input_then_its_definition_and_reports_each_trial(fake):
    server = fake()
    seen, online = [], []
    for trial in plant(server, until=3):
        seen.append((trial.iteration, trial.u.tolist(), trial.e_rms))
        online.append(server.plant_online())
        assert trial.reference.tolist() == [1.0, 2.0, 4.0] and trial.sample_period == 0.5
        reply = trial.report(trial.u * 2.0)
        assert reply.iteration == trial.iteration + 1
    assert seen == [(1, [1.0] * 3, None), (2, [2.0] * 3, 0.5), (3, [3.0] * 3, 0.5)]
    kinds = [type(m).__name__ for m in server.messages()]
    assert kinds == ["InputRequest", "ConfigRequest", "TrialReport", "TrialReport", "TrialReport"]
    reports = server.messages(ilc.TrialReport)
    assert [r.iteration for r in reports] == [1, 2, 3]
    assert all(r.drive is None and r.y_clean is None for r in reports)
    assert reports[1].y.tolist() == [4.0] * 3
    assert all(online), "the plant holds its liveliness token while it drives"
    assert not server.plant_online(), "and drops it when the loop ends"


def test_a_request_nobody_answers_is_resent_byte_for_byte(fake):
    ignored = []

    def silent_once(msg):
        if isinstance(msg, ilc.TrialReport) and not ignored:
            ignored.append(msg)
            return IGNORE
        return learning(msg)

    server = fake(silent_once)
    started = time.monotonic()
    iterations = [t.iteration for t in plant(server, until=2, timeout=0.3) if t.report(t.u) or True]
    assert iterations == [1, 2]
    raws = [raw for raw, m in server.received if isinstance(m, ilc.TrialReport)]
    assert len(raws) == 3 and raws[0] == raws[1], "trial 1's report was sent again unchanged"
    assert time.monotonic() - started >= 0.3, "after the timeout"


def test_a_query_closed_unanswered_with_a_server_visible_is_denied(fake):
    server = fake(lambda m: DROP if isinstance(m, ilc.TrialReport) else learning(m), server_token=True)
    with pytest.raises(ilc.Denied, match="denied by access control"):
        for trial in plant(server):
            trial.report(trial.u)
    assert len(server.messages(ilc.TrialReport)) == 1, "a denial is not resent"


def test_a_query_closed_unanswered_with_no_server_visible_is_resent(fake):
    dropped = []

    def drop_once(msg):
        if isinstance(msg, ilc.TrialReport) and not dropped:
            dropped.append(msg)
            return DROP
        return learning(msg)

    server = fake(drop_once)
    for trial in plant(server, until=1):
        assert trial.report(trial.u).iteration == 2
    assert len(server.messages(ilc.TrialReport)) == 2


@pytest.mark.parametrize("code", ["conflict", "non-finite", "axis-stopped"])
def test_an_error_reply_raises_with_its_code(fake, code):
    def refuse(msg):
        if isinstance(msg, ilc.TrialReport):
            return ilc.ErrorReply(code=ilc.ErrorCode(code), message=f"refused: {code}")
        return learning(msg)

    server = fake(refuse)
    with pytest.raises(ilc.ServerError) as e:
        for trial in plant(server):
            trial.report(trial.u)
    assert e.value.code == code and e.value.message == f"refused: {code}"
    assert len(server.messages(ilc.TrialReport)) == 1, "an error reply is not resent"


def test_an_unknown_axis_fails_before_any_trial(fake):
    server = fake(lambda m: ilc.ErrorReply(code=ilc.ErrorCode.UNKNOWN_AXIS, message="no axis x"))
    with pytest.raises(ilc.ServerError) as e:
        next(iter(plant(server)))
    assert e.value.code == ilc.ErrorCode.UNKNOWN_AXIS


def test_a_future_iteration_makes_the_plant_fetch_the_current_input(fake):
    def reset_after_first(msg):
        if isinstance(msg, ilc.TrialReport) and msg.iteration == 2:
            return ilc.ErrorReply(code=ilc.ErrorCode.FUTURE_ITERATION, message="axis was reset")
        return learning(msg)

    server = fake(reset_after_first)
    iterations = []
    for trial in plant(server):
        iterations.append(trial.iteration)
        trial.report(trial.u)
        if len(iterations) == 3:
            break
    assert iterations == [1, 2, 1]
    kinds = [type(m).__name__ for m in server.messages()]
    assert kinds == ["InputRequest", "ConfigRequest", "TrialReport", "TrialReport", "InputRequest", "TrialReport"]


def test_drive_metadata_goes_in_a_drive_report_and_a_failed_trial_is_driven_again(fake):
    server = fake()
    iterations = []
    for trial in plant(server, until=3):
        iterations.append(trial.iteration)
        if len(iterations) == 1:
            trial.report(trial.u, failed=True, status=0x8001, timestamps=[0.0, 1e-3, 2e-3],
                         message="e-stop", started_unix_ns=1_700_000_000_000_000_000)
        elif len(iterations) == 2:
            trial.report(trial.u, status=3)
        else:
            trial.report(trial.u)
    assert iterations == [1, 2, 3]
    drives = [r.drive for r in server.messages(ilc.TrialReport)]
    assert drives[0] == ilc.DriveReport(status=0x8001, failed=True, started_unix_ns=1_700_000_000_000_000_000,
                                        timestamps=np.array([0.0, 1e-3, 2e-3]), message="e-stop")
    assert drives[1] == ilc.DriveReport(status=3)
    assert drives[2] is None


def test_a_trial_must_be_reported_once_with_one_sample_per_input_sample(fake):
    server = fake()
    with pytest.raises(RuntimeError, match="trial 1 of axis x was not reported"):
        for trial in plant(server):
            pass
    for trial in plant(server, until=1):
        with pytest.raises(ValueError, match="the input has 3 samples"):
            trial.report([1.0, 2.0])
        with pytest.raises(ValueError, match="longer than 256 bytes"):
            trial.report(trial.u, message="m" * 257)
        trial.report(trial.u)
        with pytest.raises(RuntimeError, match="reported already"):
            trial.report(trial.u)
    assert len(server.messages(ilc.TrialReport)) == 1


def rogue_input(msg):
    """A peer that answers every request on x's keys at once with |u| = 50."""
    if isinstance(msg, ilc.ConfigRequest):
        return DEFINITION
    iteration = msg.iteration + 1 if isinstance(msg, ilc.TrialReport) else 1
    return ilc.NextInput(axis="x", iteration=iteration, u=np.full(3, 50.0))


def test_replies_from_a_peer_without_the_owner_token_are_never_driven(fake):
    server = fake()
    rogue = fake(rogue_input, owner=False)
    driven = []
    for trial in plant(server, connect=[rogue.endpoint, server.endpoint], until=4):
        driven.append(trial.u.tolist())
        trial.report(trial.u)
    assert driven == [[float(i)] * 3 for i in range(1, 5)], "only the owner's inputs"
    assert len(rogue.messages()) >= 5, "the rogue was asked every time, and answered"


def test_a_reply_for_another_iteration_or_axis_is_refused_and_the_current_input_fetched(fake):
    def confused(msg):
        if isinstance(msg, ilc.InputRequest) and not confused.wrong_axis_sent:
            confused.wrong_axis_sent = True
            return ilc.NextInput(axis="y", iteration=1, u=np.full(3, 9.0))
        if isinstance(msg, ilc.InputRequest):
            return next_input(confused.current)
        if isinstance(msg, ilc.TrialReport) and msg.iteration == 2:
            confused.current = 3
            return next_input(7)  # not the 3 asked for
        if isinstance(msg, ilc.TrialReport):
            confused.current = msg.iteration + 1
        return learning(msg)

    confused.wrong_axis_sent = False
    confused.current = 1
    server = fake(confused)
    iterations = [t.iteration for t in plant(server, until=4) if t.report(t.u) or True]
    assert iterations == [1, 2, 3, 4]
    kinds = [type(m).__name__ for m in server.messages()]
    assert kinds == ["InputRequest", "InputRequest", "ConfigRequest", "TrialReport", "TrialReport",
                     "InputRequest", "TrialReport", "TrialReport"]


@pytest.mark.parametrize("code", [ilc.ErrorCode.STORAGE, ilc.ErrorCode.BUSY])
def test_a_storage_or_busy_refusal_is_resent_byte_for_byte_until_the_server_takes_it(fake, code):
    refused = []

    def refused_twice(msg):
        if isinstance(msg, ilc.TrialReport) and msg.iteration == 2 and len(refused) < 2:
            refused.append(msg)
            return ilc.ErrorReply(code=code, message="no space left on device, or queue full")
        return learning(msg)

    server = fake(refused_twice)
    iterations = [t.iteration for t in plant(server, until=3) if t.report(t.u) or True]
    assert iterations == [1, 2, 3]
    raws = [raw for raw, m in server.received if isinstance(m, ilc.TrialReport) and m.iteration == 2]
    assert len(raws) == 3 and raws[0] == raws[1] == raws[2], "trial 2's report, resent unchanged"


LIMITS = ilc.Limits(u_min=-2.0, u_max=2.0, max_slew=0.5, max_change_rms=0.5)


def test_an_input_outside_the_plants_limits_raises_naming_the_sample_and_is_never_yielded(fake):
    def too_big_at_2(msg):
        reply = learning(msg)
        if isinstance(reply, ilc.NextInput) and reply.iteration == 2:
            reply.u = np.array([1.0, 1.5, 50.0])
        return reply

    server = fake(too_big_at_2)
    driven = []
    with pytest.raises(ilc.UnsafeInput) as e:
        for trial in plant(server, limits=dict(u_min=-2.0, u_max=2.0)):
            driven.append(trial.iteration)
            trial.report(trial.u)
    assert str(e.value) == "refusing to drive axis x trial 2: u[2] = 50 is above u_max = 2"
    assert driven == [1]
    with pytest.raises(ValueError, match="u_min = 3.0 is above u_max = 2.0"):
        ilc.Plant("x", limits=ilc.Limits(u_min=3.0, u_max=2.0))
    with pytest.raises(ValueError, match="max_slew must be a finite number above 0"):
        ilc.Plant("x", limits={"max_slew": 0.0})


@pytest.mark.parametrize("u, broken", [
    ([0.0, 0.6, 0.6], "u[1] − u[0] = 0.6 exceeds max_slew = 0.5"),
    ([-2.5, -2.0, -2.0], "u[0] = -2.5 is below u_min = -2"),
    ([0.0, float("nan"), 0.0], "u[1] is not a finite number"),
])
def test_each_limit_is_checked(u, broken):
    assert ilc.drive_check.violation(np.array(u), LIMITS, None) == broken


def test_the_trust_region_holds_across_a_restart_through_the_state_file(fake, tmp_path):
    offered = {"u": -1.0}

    def offering(msg):
        reply = learning(msg)
        if isinstance(reply, ilc.NextInput):
            reply.u = np.full(3, offered["u"])
        return reply

    server = fake(offering)
    state = tmp_path / "x.last-input"
    for trial in plant(server, until=1, limits=LIMITS, state_file=state):
        trial.report(trial.u)
    assert ilc.drive_check.read_state(state).tolist() == [-1.0] * 3
    assert state.read_text().startswith("# last input driven on axis x: trial 1\n")

    # Restarted: an RMS change of 2 from the input driven before the restart is refused.
    offered["u"] = 1.0
    with pytest.raises(ilc.UnsafeInput, match="RMS change from the previous input is 2, above max_change_rms = 0.5"):
        for trial in plant(server, limits=LIMITS, state_file=state):
            pytest.fail(f"trial {trial.iteration} was yielded")
    assert ilc.drive_check.read_state(state).tolist() == [-1.0] * 3, "the refused input is not kept"
    # Without the state file the restarted plant could not tell.
    with plant(server, limits=LIMITS) as unaware:
        assert next(iter(unaware)).u.tolist() == [1.0] * 3


def with_tasks(msg):
    """``learning``, on an axis of two tasks: default, and place, whose reference is its own."""
    if isinstance(msg, ilc.ConfigRequest) and msg.task == "place":
        place = ilc.Samples(sample_period=0.5, values=[0.5, 0.25, 0.0])
        return ilc.AxisDefinition(config=dataclasses.replace(DEFINITION.config, reference=place))
    return learning(msg)


def test_a_plant_with_a_task_names_it_in_every_request_and_report(fake):
    def reset_once(msg):
        if isinstance(msg, ilc.TrialReport) and msg.iteration == 2 and not refused:
            refused.append(msg)
            return ilc.ErrorReply(code=ilc.ErrorCode.FUTURE_ITERATION, message="the axis is on default")
        return with_tasks(msg)

    refused = []
    server = fake(reset_once)
    for trial in plant(server, until=2, task="place"):
        trial.report(trial.u)
    named = [(type(m).__name__, m.task) for m in server.messages() if isinstance(m, (ilc.InputRequest, ilc.TrialReport))]
    assert named == [
        ("InputRequest", "place"),
        ("TrialReport", "place"),
        ("TrialReport", "place"),
        ("InputRequest", "place"),
        ("TrialReport", "place"),
        ("TrialReport", "place"),
    ]
    untasked = fake()
    for trial in plant(untasked, until=1):
        trial.report(trial.u)
    assert [m.task for m in untasked.messages(ilc.InputRequest)] == [None]
    assert [m.task for m in untasked.messages(ilc.ConfigRequest)] == [None]


def test_a_tasks_reference_is_the_one_its_definition_request_names(fake):
    server = fake(with_tasks)
    for trial in plant(server, until=1, task="default"):
        assert trial.reference.tolist() == [1.0, 2.0, 4.0]
        trial.report(trial.u)
    for trial in plant(server, until=1, task="place"):
        assert trial.sample_period == 0.5
        assert trial.reference.tolist() == [0.5, 0.25, 0.0]
        trial.report(trial.u)
    asked = [m.task for m in server.messages(ilc.ConfigRequest)]
    assert asked == ["default", "place"]
    with pytest.raises(ValueError, match="invalid task name 'a b'"):
        ilc.Plant("x", task="a b")
