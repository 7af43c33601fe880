"""Fixtures: Rust's sample messages and a real ilc-server on a free loopback port.

Both come from the environment, which tests/tests/python.rs (run by `cargo test --workspace`)
sets: ILC_WIRE_SAMPLES (a file of `ilc_proto::samples::json()`) and ILC_SERVER_BIN. Run by
hand without them, the tests that need them are skipped, saying what to set; the Rust test
refuses any skip.
"""

import os
import queue
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

import ilc

#: Seconds a test's one-shot request waits: the server fsyncs every trial, and on a loaded
#: 2-core machine (CI builds beside it) a commit can stall far longer than the 5 s default.
TIMEOUT = 30.0


def _env_path(name: str, how: str) -> Path:
    value = os.environ.get(name)
    if not value:
        pytest.skip(f"{name} is not set ({how})")
    path = Path(value)
    if not path.exists():
        pytest.fail(f"{name}={value} does not exist")
    return path


@pytest.fixture(scope="session")
def wire_samples_path() -> Path:
    return _env_path(
        "ILC_WIRE_SAMPLES",
        "cargo run -p ilc-proto --features samples --example wire_samples > samples.json",
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """ilc-server listening on a free loopback port, state in a temporary directory."""

    def __init__(self, binary: Path, state_dir: Path, *args: str):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        #: http://…/metrics, as the server printed it, when started with --metrics-listen.
        self.metrics_url = None
        self.proc = subprocess.Popen(
            [str(binary), "--listen", self.endpoint, "--state-dir", str(state_dir), *args],
            stdout=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
        )
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(l) for l in self.proc.stdout], daemon=True).start()
        # The metrics line, when asked for, comes right after the listening line.
        waiting = {"ilc-server listening on"} | ({"ilc-server metrics on"} if "--metrics-listen" in args else set())
        deadline = time.monotonic() + 30
        while waiting:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                self.stop()
                raise RuntimeError(f"ilc-server did not say {sorted(waiting)} within 30 s")
            for said in [w for w in waiting if w in line]:
                waiting.discard(said)
                if said == "ilc-server metrics on":
                    self.metrics_url = line.split()[-1]

    def client(self, **options) -> ilc.Client:
        return ilc.Client(self.endpoint, **{"timeout": TIMEOUT, **options})

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def server_binary() -> Path:
    return _env_path("ILC_SERVER_BIN", "the path of a built ilc-server, e.g. target/debug/ilc-server")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(server_binary(), tmp_path_factory.mktemp("state"))
    yield s
    s.stop()
