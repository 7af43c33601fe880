"""proto/README.md is the spec: its worked examples and its tables, read out of the file."""

import re
from pathlib import Path

import ilc

README = (Path(__file__).resolve().parents[2] / "proto" / "README.md").read_text()


def hex_blocks():
    """The ```text blocks of the worked example, as bytes."""
    section = README[README.index("### Worked example") :]
    blocks = re.findall(r"```text\n(.*?)```", section, flags=re.S)
    return [bytes.fromhex(b.replace("\n", " ")) for b in blocks]


def test_the_trial_report_example_is_byte_for_byte_ours():
    data = hex_blocks()[0]
    msg = ilc.TrialReport(axis="x", iteration=3, y=[0.5, -1.0])
    assert "54\nbytes" in README or "54 bytes" in README
    assert len(data) == 54
    assert ilc.encode(msg) == data
    assert ilc.decode(data) == msg


def test_the_next_input_example_is_byte_for_byte_ours():
    data = hex_blocks()[1]
    gain = ilc.GainSummary(iteration_gain=0.5, min=0.5, mean=0.5, max=0.5, bins_updated=1)
    msg = ilc.NextInput(axis="x", iteration=4, u=[0.25], gain=gain, e_rms=0.75)
    assert ilc.encode(msg) == data
    decoded = ilc.decode(data)
    assert decoded == msg
    assert decoded.u.dtype.name == "float64" and decoded.u.tolist() == [0.25]


def table(heading: str) -> list[tuple[int, str]]:
    section = README[README.index(heading) :]
    rows = []
    for line in section.splitlines()[1:]:
        m = re.match(r"\| (\d+) \| `([^`]+)` \|", line)
        if m:
            rows.append((int(m.group(1)), m.group(2)))
        elif line.startswith("#"):
            break
    return rows


def test_every_message_variant_has_the_readme_index():
    rows = table("### Message variants")
    assert len(rows) == 29
    assert [(i, cls.__name__) for i, cls in enumerate(ilc.Message._variants)] == rows


def test_every_error_code_has_the_readme_index():
    rows = table("### Error codes")
    assert [(i, code.value) for i, code in enumerate(ilc.ErrorCode)] == rows


def test_version_and_limit_are_the_readme_ones():
    assert f"currently `0{ilc.PROTOCOL_VERSION} 00`" in README
    assert f"`MAX_MESSAGE_BYTES` = {ilc.MAX_MESSAGE_BYTES:,}" in README
