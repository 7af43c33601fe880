"""The server's Prometheus endpoint (`--metrics-listen`), scraped over real HTTP and read by an
independent parser, the `prometheus_client` package's OpenMetrics parser: the counts follow
what was driven, and the gauges agree with what `status` says."""

import urllib.error
import urllib.request

import numpy as np
import pytest
from prometheus_client.openmetrics.parser import text_string_to_metric_families

import ilc
from conftest import TIMEOUT, Server, server_binary
from test_live import N, drive_fresh_axis

LEARNED = 12


@pytest.fixture(scope="module")
def metered(tmp_path_factory):
    s = Server(server_binary(), tmp_path_factory.mktemp("state"), "--metrics-listen", "127.0.0.1:0")
    yield s
    s.stop()


def scrape(url: str):
    with urllib.request.urlopen(url, timeout=TIMEOUT) as reply:
        content_type = reply.headers["Content-Type"]
        body = reply.read().decode()
    families = {f.name: f for f in text_string_to_metric_families(body)}
    return content_type, families


def value(families, family: str, sample: str, **labels) -> float:
    found = [s.value for s in families[family].samples if s.name == sample and s.labels == labels]
    assert len(found) == 1, f"{sample}{labels}: {found} in {families[family].samples}"
    return found[0]


@pytest.fixture(scope="module")
def driven(metered):
    """Axis `m`: LEARNED learned trials, a conflicting report, a failed trial, then held and one
    trial recorded while held."""
    with metered.client() as client:
        ys = drive_fresh_axis(metered, client, "m", LEARNED)
        other = ilc.TrialReport(axis="m", iteration=2, y=ys[2][1] + 1.0)
        with pytest.raises(ilc.ServerError):
            client.link.request(client.keys.trial("m"), other)
        for trial in ilc.Plant("m", metered.endpoint):
            trial.report(np.zeros(N), failed=True, status=1, message="e-stop")
            break
        client.hold_axis("m")
        for trial in ilc.Plant("m", metered.endpoint):
            trial.report(np.zeros(N))
            break
        yield client


def test_trials_by_outcome_and_conflicts_are_counted(metered, driven):
    content_type, families = scrape(metered.metrics_url)
    assert content_type.startswith("application/openmetrics-text")
    counts = {
        outcome: value(families, "ilc_trials", "ilc_trials_total", axis="m", outcome=outcome)
        for outcome in ["learned", "failed", "held", "tripped", "restarted"]
    }
    # Outcomes that have not happened are there at 0, so an alert's increase() sees the first.
    assert counts == {"learned": LEARNED, "failed": 1, "held": 1, "tripped": 0, "restarted": 0}
    assert value(families, "ilc_conflicts", "ilc_conflicts_total", axis="m") == 1


def test_the_axis_gauges_agree_with_status(metered, driven):
    _, families = scrape(metered.metrics_url)
    status = driven.status("m")
    gauge = lambda name: value(families, name, name, axis="m")  # noqa: E731
    assert gauge("ilc_axis_e_rms_last") == status.last_e_rms
    assert gauge("ilc_axis_e_rms_best") == status.best_e_rms
    assert gauge("ilc_axis_iteration") == status.iteration == LEARNED + 2
    assert gauge("ilc_axis_held") == 1 and status.held is not None
    assert gauge("ilc_axis_plant_online") == int(status.plant_online)
    assert gauge("ilc_axis_stopped") == 0
    assert gauge("ilc_axis_queue_depth") == 0
    assert value(families, "ilc_axes", "ilc_axes") == 1
    assert value(families, "ilc_store_bytes", "ilc_store_bytes") == status.store_bytes
    assert value(families, "ilc_disk_free_bytes", "ilc_disk_free_bytes") == status.disk_free_bytes


def test_every_commit_is_in_the_latency_histogram(metered, driven):
    _, families = scrape(metered.metrics_url)
    samples = families["ilc_commit_duration_seconds"].samples
    count = next(s.value for s in samples if s.name.endswith("_count"))
    buckets = [(float(s.labels["le"]), s.value) for s in samples if s.name.endswith("_bucket")]
    # The axis made, each learned, failed and held trial, the conflict's count and the hold.
    assert count >= 1 + LEARNED + 1 + 1 + 1 + 1
    counts = [c for _, c in sorted(buckets)]
    assert counts == sorted(counts) and counts[-1] == count
    assert next(s.value for s in samples if s.name.endswith("_sum")) > 0


def test_resident_memory_is_the_processs_own(metered, driven):
    _, families = scrape(metered.metrics_url)
    rss = value(families, "process_resident_memory_bytes", "process_resident_memory_bytes")
    with open(f"/proc/{metered.proc.pid}/status") as f:
        line = next(l for l in f if l.startswith("VmRSS:"))
    now = int(line.split()[1]) * 1024
    assert 0.5 * now < rss < 2 * now


def test_any_other_path_is_not_found(metered):
    base = metered.metrics_url.rsplit("/", 1)[0]
    for path in ["/", "/metric", "/metrics/x", "/status"]:
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + path, timeout=TIMEOUT)
        assert e.value.code == 404, path
