"""Every sample message of the Rust codec (ilc_proto::samples), as Rust encoded it: Python
decodes each to the values Rust serialised and encodes it back to the same bytes."""

import json

import pytest

import ilc
from serde_shape import to_serde


@pytest.fixture(scope="module")
def samples(wire_samples_path):
    return json.loads(wire_samples_path.read_text())


def test_the_samples_cover_every_variant(samples):
    names = [s["name"] for s in samples]
    assert sorted(set(names), key=names.index) == [cls.__name__ for cls in ilc.Message._variants]


def test_every_sample_decodes_to_rusts_values_and_encodes_to_rusts_bytes(samples):
    for sample in samples:
        data = bytes.fromhex(sample["hex"])
        msg = ilc.decode(data)
        assert type(msg).__name__ == sample["name"]
        assert to_serde(msg) == sample["value"], sample["name"]
        assert ilc.encode(msg) == data, sample["name"]


def test_every_truncation_of_every_sample_fails(samples):
    for sample in samples:
        data = bytes.fromhex(sample["hex"])
        for cut in range(len(data)):
            with pytest.raises(ilc.WireError) as e:
                ilc.decode(data[:cut])
            assert e.value.code == "malformed", (sample["name"], cut)
