"""The package against the real ilc-server: an axis created from Python, a Python plant
learning for 30 trials, and what status, history and the server's refusals say about it."""

import dataclasses
import math

import numpy as np
import pytest

import ilc
from conftest import TIMEOUT

N, T = 400, 1e-3
TRIALS = 30
NOISE = 0.01

# The server side of these lands with the protocol-4 server work (conflicts, failed trials,
# SignalsRequest); strict, so the suite says so the moment it does: then remove the mark.


def config(axis: str) -> ilc.AxisConfig:
    return ilc.AxisConfig(
        id=axis,
        law=ilc.InversionSpec(name="ag-mfiic", gain=ilc.GainSpec(schedule=ilc.Harmonic())),
        reference=ilc.Chirp(amplitude=1.0, f0=0.0, f1=50.0, n=N, sample_period=T),
        stop=ilc.StopRule(max_trials=1000),
        limits=ilc.Limits(u_min=-3.0, u_max=3.0, max_change_rms=2.0),
        guard=ilc.Guard(diverge_factor=50.0),
        detector=ilc.DetectorConfig(),
    )


def delayed_motor(seed: int):
    """A drive: y[k] = 0.9·u[k − 1] (periodic), plus white measurement noise."""
    rng = np.random.default_rng(seed)
    return lambda u: 0.9 * np.roll(u, 1) + NOISE * rng.standard_normal(len(u))


def rms(e) -> float:
    return math.sqrt(float(np.mean(np.square(e))))


@pytest.fixture(scope="module")
def client(server):
    with server.client() as c:
        yield c


@pytest.fixture(scope="module")
def learned(server, client):
    """Axis `py` created from Python and driven by a Python plant for TRIALS trials."""
    created = client.create_axis(config("py"))
    drive = delayed_motor(1)
    run = {"u": [], "y": [], "e_rms": [], "told_e_rms": [], "reference": None, "created": created}
    for trial in ilc.Plant("py", server.endpoint, until=TRIALS):
        y = drive(trial.u)
        run["reference"] = trial.reference
        run["u"].append(trial.u.copy())
        run["y"].append(y)
        run["e_rms"].append(rms(trial.reference - y))
        run["told_e_rms"].append(trial.e_rms)
        # Every fifth trial says something about itself (a DriveReport): its status word is
        # recorded. The others send no DriveReport.
        trial.report(y, status=trial.iteration if trial.iteration % 5 == 0 else 0)
    return run


def test_an_axis_created_from_python_reads_back_as_created(client, learned):
    created = learned["created"]
    assert (created.id, created.law, created.n, created.iteration) == ("py", "ag-mfiic", N, 0)
    assert created.limits == config("py").limits and created.guard == config("py").guard
    assert client.definition("py") == config("py")
    with pytest.raises(ilc.ServerError) as e:
        client.create_axis(config("py"))
    assert e.value.code == "axis-exists"


def test_the_plant_is_given_the_reference_the_server_tracks(learned):
    # Trial 1's input is the reference itself (the limits do not bind on it).
    assert np.allclose(learned["u"][0], learned["reference"], rtol=0, atol=1e-12)
    assert learned["reference"].shape == (N,)
    assert learned["reference"][0] == 1.0


def test_a_python_plant_learns_and_the_history_agrees(server, learned):
    history = ilc.history("py", connect=server.endpoint, timeout=TIMEOUT)
    assert history.iteration.tolist() == list(range(1, TRIALS + 1))
    # The server's E_rms is ours, computed from the y we sent and the reference we were given.
    assert np.allclose(history.e_rms, learned["e_rms"], rtol=1e-12, atol=0)
    assert learned["told_e_rms"][1:] == pytest.approx(learned["e_rms"][:-1], rel=1e-12)
    assert learned["told_e_rms"][0] is None
    e = history.e_rms
    assert e[0] > 0.1, "a 0.9 gain and a one-sample delay leave a large first error"
    assert e[-5:].max() < 3 * NOISE, f"learning settles near the noise: {e[-5:]}"
    assert e[-1] < e[0] / 10
    assert set(history.outcome.tolist()) == {"learned"}
    statuses = [float(i) if i % 5 == 0 else None for i in range(1, TRIALS + 1)]
    assert [None if math.isnan(s) else s for s in history.drive_status] == statuses
    assert [r.y_hash for r in history.records] == [ilc.y_hash(y) for y in learned["y"]]
    assert np.isnan(history.e_rms_noise_free).all(), "a real plant sends no y_clean"


def test_status_of_one_axis_and_of_all(server, learned, client):
    one = ilc.status("py", connect=server.endpoint, mode="client", timeout=TIMEOUT)
    assert (one.iteration, one.trials_done, one.run) == (TRIALS, TRIALS, 1)
    assert one.last_e_rms == pytest.approx(learned["e_rms"][-1], rel=1e-12)
    assert one.best_e_rms == pytest.approx(min(learned["e_rms"]), rel=1e-12)
    assert one.server, "names the server that answered"
    client.create_axis(config("other"))
    every = ilc.status(connect=server.endpoint, timeout=TIMEOUT)
    assert [s.id for s in every] == ["other", "py"]
    assert (every[1].iteration, every[0].iteration) == (TRIALS, 0)


def test_a_resent_report_gets_the_same_answer(client, learned):
    report = ilc.TrialReport(axis="py", iteration=TRIALS, y=learned["y"][-1])
    first = client.link.request(client.keys.trial("py"), report)
    again = client.link.request(client.keys.trial("py"), report)
    assert isinstance(first, ilc.NextInput) and first == again
    assert first.iteration == TRIALS + 1


@pytest.mark.parametrize(
    "y, iteration, code",
    [
        ([float("nan")] * N, TRIALS + 1, "non-finite"),
        ([0.0] * (N - 1), TRIALS + 1, "wrong-length"),
        ([0.0] * N, TRIALS + 5, "future-iteration"),
    ],
)
def test_bad_reports_are_refused_by_name(client, learned, y, iteration, code):
    with pytest.raises(ilc.ServerError) as e:
        client.link.request(client.keys.trial("py"), ilc.TrialReport(axis="py", iteration=iteration, y=y))
    assert e.value.code == code
    assert client.status("py").iteration == TRIALS, "and change nothing"


def test_an_unknown_axis_is_refused_by_name(server):
    with pytest.raises(ilc.ServerError) as e:
        ilc.status("nope", connect=server.endpoint, timeout=TIMEOUT)
    assert e.value.code == ilc.ErrorCode.UNKNOWN_AXIS


def test_a_request_nobody_serves_is_no_reply(server):
    link = ilc.Link(f"tcp/127.0.0.1:{server.endpoint.rsplit(':', 1)[1]}", namespace="elsewhere", timeout=0.5)
    with link, pytest.raises(ilc.NoReply, match="no reply on elsewhere/axis/py/trial"):
        link.request(link.keys.trial("py"), ilc.InputRequest(axis="py"))


def drive_fresh_axis(server, client, axis: str, trials: int):
    client.create_axis(config(axis))
    drive = delayed_motor(2)
    ys = {}
    for trial in ilc.Plant(axis, server.endpoint, until=trials):
        ys[trial.iteration] = (trial.u.copy(), drive(trial.u))
        trial.report(ys[trial.iteration][1])
    return ys


def test_a_different_report_of_a_recorded_trial_is_a_conflict(server, client):
    ys = drive_fresh_axis(server, client, "conflicted", 2)
    other = ilc.TrialReport(axis="conflicted", iteration=2, y=ys[2][1] + 1.0)
    with pytest.raises(ilc.ServerError) as e:
        client.link.request(client.keys.trial("conflicted"), other)
    assert e.value.code == "conflict"
    assert client.status("conflicted").conflicts == 1


def test_a_failed_trial_is_recorded_not_learned_and_driven_again(server, client):
    drive_fresh_axis(server, client, "failing", 1)
    for trial in ilc.Plant("failing", server.endpoint):
        reply = trial.report(np.zeros(N), failed=True, status=0x8001, message="e-stop")
        break
    # Not learned: the same input comes back, for the next iteration.
    assert trial.iteration == 2 and reply.iteration == 3
    assert np.array_equal(reply.u, trial.u)
    last = client.history("failing").records[-1]
    assert (last.iteration, last.outcome, last.drive_status) == (2, ilc.TrialOutcome.FAILED, 0x8001)


def test_signals_are_what_was_driven_and_measured(server, client):
    ys = drive_fresh_axis(server, client, "signalled", 3)
    s = ilc.signals("signalled", 2, connect=server.endpoint, timeout=TIMEOUT)
    assert (s.axis, s.run, s.iteration, s.sample_period) == ("signalled", 1, 2, T)
    assert np.array_equal(s.u, ys[2][0]) and np.array_equal(s.y, ys[2][1])
    assert np.allclose(s.reference, ilc.reference_samples(config("x").reference), rtol=0, atol=1e-12)


def test_an_initial_input_is_projected_units_shown_and_the_frf_read(server, client):
    start = 4.0 * np.sin(np.linspace(0.0, 6.0, N))
    frf_law = ilc.FrfSpec(name="ag-frf", gain=ilc.GainSpec(schedule=ilc.Harmonic()), forgetting=1.0)
    cfg = config("warm")
    cfg.law, cfg.units, cfg.input_units = frf_law, "mm", "V"
    made = client.create_axis(cfg, initial_input=start)
    assert (made.units, made.input_units) == ("mm", "V")
    # |start| reaches 4, the limits ±3: the first input sent is projected onto them.
    assert made.clamps.inputs == 1
    first = client.export("warm")
    assert np.max(np.abs(first.u)) <= 3.0 and first.clamp is not None
    with pytest.raises(ilc.ServerError) as e:
        client.frequency_response("warm")
    assert e.value.code == "no-model"
    drive = delayed_motor(3)
    for trial in ilc.Plant("warm", server.endpoint, until=5):
        trial.report(drive(trial.u))
    frf = client.frequency_response("warm")
    assert (frf.law, frf.n, len(frf.bins), frf.trials) == ("ag-frf", N, N // 2 + 1, 5.0)
    # y[k] = 0.9·u[k − 1]: G(f_k) = 0.9·e^{−2πjk/N}, where the input excites bin k.
    k = 3
    re, im = frf.bins[k].response
    want = 0.9 * np.exp(-2j * np.pi * k / N)
    assert abs(complex(re, im) - want) < 4 * math.sqrt(frf.bins[k].variance) + 1e-6
    with pytest.raises(ilc.ServerError) as e:
        client.create_axis(config("short"), initial_input=np.zeros(N - 1))
    assert e.value.code == "wrong-length"
    assert "short" not in [s.id for s in client.status()]


class Rogue:
    """A peer of its own that answers every trial-key query at once with |u| = 50 for the
    iteration the plant expects, holding no owner token."""

    def __init__(self):
        from conftest import free_port
        import zenoh

        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.answered = 0
        self.session = zenoh.open(ilc.link.zenoh_config("peer", [], [self.endpoint], 1.0))
        self.queryable = self.session.declare_queryable("ilc/axis/*/trial", self.on_query)

    def on_query(self, query):
        msg = ilc.decode(query.payload.to_bytes())
        iteration = msg.iteration + 1 if isinstance(msg, ilc.TrialReport) else 1
        forged = ilc.NextInput(axis=msg.axis, iteration=iteration, u=np.full(N, 50.0))
        query.reply(query.key_expr, ilc.encode(forged))
        self.answered += 1

    def close(self):
        self.session.close()


def test_a_rogue_peer_racing_the_server_is_never_driven(server, client):
    client.create_axis(config("raced"))
    rogue = Rogue()
    drive = delayed_motor(3)
    driven = []
    try:
        limits = ilc.Limits(u_min=-3.0, u_max=3.0)
        for trial in ilc.Plant("raced", [rogue.endpoint, server.endpoint], until=10, limits=limits, timeout=TIMEOUT):
            driven.append(float(np.max(np.abs(trial.u))))
            trial.report(drive(trial.u))
    finally:
        rogue.close()
    assert len(driven) == 10 and max(driven) <= 3.0, driven
    assert rogue.answered >= 10, "the rogue raced every request"
    assert client.status("raced").iteration == 10


def test_a_python_plant_runs_a_task_added_from_python_on_its_own_reference(server, client):
    frf = ilc.FrfSpec(name="ag-frf", gain=ilc.GainSpec(schedule=ilc.Harmonic()), forgetting=1.0)
    client.create_axis(dataclasses.replace(config("tasked"), law=frf, detector=None))
    place = ilc.Chirp(amplitude=0.5, f0=0.0, f1=20.0, n=N, sample_period=T)
    added = client.add_task("tasked", "place", place)
    assert [t.name for t in added.tasks] == ["default", "place"] and added.task == "default"
    with pytest.raises(ilc.ServerError) as e:
        client.add_task("tasked", "slow", dataclasses.replace(place, n=N // 2))
    assert e.value.code == "invalid-config" and str(N // 2) in str(e.value)
    drive = delayed_motor(4)
    for task, until in [("default", 10), ("place", 12)]:
        for trial in ilc.Plant("tasked", server.endpoint, until=until, task=task):
            y = drive(trial.u)
            e_rms = rms(trial.reference - y)
            trial.report(y)
    # The first trial of place, warm from default's ten trials: at the noise floor, where
    # u = r would leave the plant's delay and gain in the error, several times the floor.
    records = client.history("tasked").records
    first = records[10]
    assert (first.task, first.task_start.__class__.__name__) == (1, "WarmStart")
    reference = ilc.reference_samples(place)
    cold = rms(reference - drive(reference))
    assert first.e_rms < 1.5 * NOISE < cold / 3, (first.e_rms, cold)
    assert e_rms < 1.5 * NOISE
    status = client.status("tasked")
    assert status.task == "place" and [t.trials for t in status.tasks] == [10, 2]
    with pytest.raises(ilc.ServerError) as e:
        client.remove_task("tasked", "place")
    assert e.value.code == "axis-in-use"
    with pytest.raises(ilc.ServerError) as e:
        list(ilc.Plant("tasked", server.endpoint, until=13, task="nope", timeout=TIMEOUT))
    assert e.value.code == "unknown-task"
