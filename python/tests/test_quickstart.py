"""The Python drive of README.md's quick start runs as written against a real server, creating
its own axis, twice; and the Python presets are the Rust client's laws."""

import re
import subprocess
from pathlib import Path

import pytest

import ilc
from conftest import TIMEOUT, _env_path

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def quick_start_block() -> str:
    section = README[README.index("### A drive in Python") :]
    return re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)


def test_the_readme_python_drive_runs_and_learns_and_run_again_drives_30_more(server, capsys):
    code = quick_start_block()
    assert code.count('SERVER = "tcp/127.0.0.1:7447"') == 1, "the snippet talks to the default endpoint"
    assert "ilc.create_axis(" in code, "the snippet creates its own axis"
    assert "limits=limits" in code, "the snippet drives with limits of its own"
    runnable = compile(code.replace("tcp/127.0.0.1:7447", server.endpoint), "README.md", "exec")
    for run, until in [(1, 30), (2, 60)]:
        exec(runnable, {})
        printed = capsys.readouterr().out
        first, last, trials = re.fullmatch(r"E_rms (\S+) at trial 1, (\S+) at trial (\d+)\n", printed).groups()
        assert int(trials) == until and float(last) < float(first) / 5, (run, printed)
    status = ilc.status("x", connect=server.endpoint, timeout=TIMEOUT)
    assert (status.iteration, status.n, status.law) == (60, 2000, "ag-mfiic")


def test_every_python_preset_is_the_law_the_rust_client_creates(server):
    client = _env_path("ILC_CLIENT_BIN", "the path of a built ilc-client, e.g. target/debug/ilc-client")
    for name in ilc.PRESETS:
        eps = ["--eps", "0.25"] if name == "nliic" else []
        rust_axis, python_axis = f"r-{name}", f"p-{name}"
        subprocess.run(
            [str(client), "axis", "create", "--id", rust_axis, "--preset", name, *eps, "--connect", server.endpoint],
            check=True, timeout=60, stdout=subprocess.DEVNULL,
        )
        law = ilc.preset(name, eps=0.25) if name == "nliic" else ilc.preset(name)
        ilc.create_axis(python_axis, law=law, connect=server.endpoint, timeout=TIMEOUT)
        with ilc.Client(server.endpoint, timeout=TIMEOUT) as c:
            rust, python = c.definition(rust_axis), c.definition(python_axis)
        assert python.law == rust.law, name
        assert python.reference == rust.reference, name
    with pytest.raises(ValueError, match="unknown preset 'pid'"):
        ilc.preset("pid")
    with pytest.raises(ValueError, match="nliic needs"):
        ilc.preset("nliic")


def test_create_axis_refuses_an_existing_axis_unless_told_to_keep_it(server):
    first = ilc.create_axis("k", law="mfiic", connect=server.endpoint, timeout=TIMEOUT)
    with pytest.raises(ilc.ServerError) as e:
        ilc.create_axis("k", law="ag-mfiic", connect=server.endpoint, timeout=TIMEOUT)
    assert e.value.code == "axis-exists"
    kept = ilc.create_axis("k", law="ag-mfiic", exist_ok=True, connect=server.endpoint, timeout=TIMEOUT)
    assert (kept.law, kept.iteration) == (first.law, first.iteration) == ("mfiic", first.iteration)
