"""The Python drive of README.md's quick start runs as written, against a real server, after
the `ilc-client axis create` its first line names."""

import re
import shlex
import subprocess
from pathlib import Path

import ilc
from conftest import TIMEOUT, _env_path

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def quick_start_block() -> str:
    section = README[README.index("### A drive in Python") :]
    return re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)


def test_the_readme_python_drive_runs_and_learns(server, capsys):
    code = quick_start_block()
    create = re.search(r"ilc-client -- (axis create .*)$", code, flags=re.M).group(1)
    client = _env_path("ILC_CLIENT_BIN", "the path of a built ilc-client, e.g. target/debug/ilc-client")
    subprocess.run([str(client), *shlex.split(create), "--connect", server.endpoint], check=True, timeout=60)
    assert code.count("tcp/127.0.0.1:7447") == 2, "the snippet talks to the default endpoint"
    assert "limits=limits" in code, "the snippet drives with limits of its own"
    exec(compile(code.replace("tcp/127.0.0.1:7447", server.endpoint), "README.md", "exec"), {})
    printed = capsys.readouterr().out
    first, last, trials = re.fullmatch(r"E_rms (\S+) at trial 1, (\S+) at trial (\d+)\n", printed).groups()
    assert int(trials) == 30 and float(last) < float(first) / 5, printed
    status = ilc.status("x", connect=server.endpoint, timeout=TIMEOUT)
    assert (status.iteration, status.n, status.law) == (30, 2000, "ag-mfiic")
