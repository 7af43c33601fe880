"""Bad bytes get a clear WireError naming the code the server would answer with, and never an
allocation sized by a length prefix; values that do not fit are refused when encoding."""

import struct
import time

import numpy as np
import pytest

import ilc


def encoded(msg) -> bytearray:
    return bytearray(ilc.encode(msg))


def wire_error(data) -> ilc.WireError:
    with pytest.raises(ilc.WireError) as e:
        ilc.decode(bytes(data))
    return e.value


def test_bad_magic_short_payloads_and_versions():
    assert wire_error(b"hello world").code == "malformed"
    assert "magic" in str(wire_error(b"hello world"))
    for short in (b"", b"I", b"ILC\0\x05"):
        assert "header" in str(wire_error(short))
    data = encoded(ilc.InputRequest(axis="x"))
    data[4:6] = struct.pack("<H", 9)
    err = wire_error(data)
    assert err.code == "bad-version" and "ours is 8, theirs is 9" in str(err)


def test_trailing_bytes_and_unknown_variants_are_malformed():
    data = encoded(ilc.InputRequest(axis="x")) + b"\0\0"
    assert "2 trailing bytes after a InputRequest" in str(wire_error(data))
    data = encoded(ilc.InputRequest(axis="x"))
    data[6:10] = struct.pack("<I", 99)
    assert "unknown variant 99 of Message" in str(wire_error(data))
    data = encoded(ilc.ErrorReply(code=ilc.ErrorCode.CONFLICT, message=""))
    data[10:14] = struct.pack("<I", 99)
    assert "unknown variant 99 of ErrorCode" in str(wire_error(data))


def test_bad_bool_option_tag_and_utf8_are_malformed():
    report = ilc.TrialReport(axis="x", iteration=1, y=[1.0], drive=ilc.DriveReport(failed=True))
    data = encoded(report)
    # drive Some, then status u32, then the failed bool.
    at = 6 + 4 + 9 + 8 + 16 + 1 + 1 + 4
    assert data[at] == 1
    data[at] = 2
    assert "bool byte is 2" in str(wire_error(data))
    data = encoded(ilc.StatusRequest(axis=None))
    data[10] = 3
    assert "option tag is 3" in str(wire_error(data))
    data = encoded(ilc.InputRequest(axis="x"))
    data[-2] = 0xFF  # the axis id's one byte, before the task's option tag
    assert "UTF-8" in str(wire_error(data))


def test_oversize_payloads_are_refused_before_decoding():
    data = bytearray(ilc.MAX_MESSAGE_BYTES + 1)
    data[:4] = ilc.MAGIC
    assert wire_error(data).code == "oversize"
    too_long = ilc.TrialReport(axis="x", iteration=1, y=np.zeros(ilc.MAX_MESSAGE_BYTES // 8))
    with pytest.raises(ilc.WireError) as e:
        ilc.encode(too_long)
    assert e.value.code == "oversize"


def test_the_largest_legal_messages_fit():
    full = np.ones(ilc.MAX_SAMPLES)
    drive = ilc.DriveReport(status=1, timestamps=full, message="m" * ilc.MAX_DRIVE_MESSAGE_LEN)
    signals = ilc.Signals(
        axis="a" * 64, run=2**64 - 1, iteration=2**64 - 1, sample_period=1e-3,
        reference=full, u=full, y=full, drive=drive,
    )
    assert ilc.decode(ilc.encode(signals)) == signals


def test_lying_length_prefixes_fail_at_once():
    for claimed in (2**64 - 1, 2**40, ilc.MAX_MESSAGE_BYTES + 1):
        data = encoded(ilc.InputRequest(axis=""))
        data[10:18] = struct.pack("<Q", claimed)
        assert "claims" in str(wire_error(data))
    # A y of 2^40 samples carrying one, and a record list of 2^60 records carrying none:
    # refused from the prefix alone, so in far less time than reading them would take.
    data = encoded(ilc.TrialReport(axis="", iteration=1, y=[1.0]))
    data[26:34] = struct.pack("<Q", 2**40)
    started = time.monotonic()
    assert "f64 array claims 1099511627776 elements" in str(wire_error(data))
    data = encoded(ilc.History(axis="", records=[]))
    data[18:26] = struct.pack("<Q", 2**60)
    assert "a list claims" in str(wire_error(data))
    assert time.monotonic() - started < 1.0


def test_values_that_do_not_fit_are_refused():
    for bad in (-1, 2**64):
        with pytest.raises(ilc.WireError) as e:
            ilc.encode(ilc.TrialReport(axis="x", iteration=bad, y=[1.0]))
        assert "TrialReport.iteration" in str(e.value)
    with pytest.raises(ilc.WireError):
        clamp = ilc.ClampSummary(samples=2**32, max_shift=0.0, rms_shift=0.0)
        ilc.encode(ilc.NextInput(axis="x", iteration=1, u=[0.0], clamp=clamp))
    with pytest.raises(ilc.WireError):
        ilc.encode(ilc.TrialReport(axis="x", iteration=1, y=[[1.0, 2.0]]))
    with pytest.raises(ilc.WireError):
        ilc.encode(ilc.ErrorReply(code="no-such-code", message=""))


def test_error_codes_are_named_by_their_kebab_name():
    assert ilc.ErrorCode("conflict") is ilc.ErrorCode.CONFLICT
    assert ilc.ErrorCode.CONFLICT == "conflict" and str(ilc.ErrorCode.FUTURE_ITERATION) == "future-iteration"
    err = ilc.ServerError(ilc.ErrorCode.CONFLICT, "trial 3 was recorded with another y", "ilc/axis/x/trial")
    assert err.code == "conflict"
    assert str(err) == "server refused on ilc/axis/x/trial: conflict: trial 3 was recorded with another y"


def test_y_hash_is_fnv1a_64_of_the_le_bytes():
    # The published FNV-1a offset basis is the hash of nothing; then the definition, by hand,
    # over the eight bytes of 1.0.
    assert ilc.y_hash([]) == 0xCBF29CE484222325
    h = 0xCBF29CE484222325
    for b in (0, 0, 0, 0, 0, 0, 0xF0, 0x3F):
        h = ((h ^ b) * 0x100000001B3) % 2**64
    assert ilc.y_hash([1.0]) == h
    assert ilc.y_hash([1.0, 2.0]) != ilc.y_hash([2.0, 1.0])
    assert ilc.y_hash([0.0]) != ilc.y_hash([-0.0])


def test_decoded_arrays_are_float64_and_writable():
    msg = ilc.decode(ilc.encode(ilc.NextInput(axis="x", iteration=1, u=[1, 2, 3])))
    assert msg.u.dtype == np.float64 and msg.u.flags.writeable
    assert msg.u.tolist() == [1.0, 2.0, 3.0]


def test_a_task_is_named_in_reports_requests_and_exports_and_left_out_as_none():
    plain = encoded(ilc.InputRequest(axis="x"))
    named = encoded(ilc.InputRequest(axis="x", task="place"))
    # Option<String>: one byte 00 for None, else 01, a u64 length and the bytes.
    assert named[: len(plain) - 1] == plain[:-1] and plain[-1] == 0
    assert named[len(plain) - 1 :] == b"\x01" + struct.pack("<Q", 5) + b"place"
    for msg in (
        ilc.TrialReport(axis="x", iteration=1, y=[1.0], task="b"),
        ilc.ExportRequest(axis="x", task="b"),
        ilc.AddTask(axis="x", name="b", reference=ilc.chirp(n=4)),
        ilc.RemoveTask(axis="x", name="b"),
    ):
        back = ilc.decode(ilc.encode(msg))
        assert type(back) is type(msg) and ilc.encode(back) == ilc.encode(msg)
        assert getattr(back, "task", None) == getattr(msg, "task", None)
    record = ilc.TrialRecord(iteration=3, e_rms=0.5, unix_ms=0, task=2, task_start=ilc.WarmStart(modelled_bins=9, excited_bins=10))
    back = ilc.decode(ilc.encode(ilc.Progress(axis="x", record=record))).record
    assert (back.task, back.task_start) == (2, ilc.WarmStart(modelled_bins=9, excited_bins=10))
    assert ilc.ErrorCode("unknown-task") is ilc.ErrorCode.UNKNOWN_TASK
    with pytest.raises(ValueError, match="invalid task name 'a/b'"):
        ilc.validate_task_name("a/b")
