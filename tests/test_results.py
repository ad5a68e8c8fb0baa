"""Tests of vservo.simulation.results.Result: save/load round trip, JSON summary, errors, atomic
files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vservo.simulation.results import RESULT_FILE, SUMMARY_FILE, Result


def make_result(n: int = 25) -> Result:
    rng = np.random.default_rng(3)
    t = np.arange(n) * 0.01
    signals = {
        "t": t,
        "q": rng.normal(size=(n, 3)),
        "e_a": rng.normal(size=n),
        "e_xy": rng.normal(size=(n, 2)),
        "tensor": rng.normal(size=(n, 2, 3)),
        "count": np.arange(n, dtype=np.int64),
    }
    summary = {
        "name": "demo",
        "stop_reason": None,
        "rms_exy_window": 0.25,
        "peak_tau": [1.0, 2.5, -3.0],
        "steps": 300,
        "converged": True,
        "nested": {"a": {"b": [1, 2, 3]}, "label": "x"},
    }
    return Result(signals, summary)


def strict_json(text: str):
    """Parse JSON rejecting the non-standard NaN / Infinity literals."""

    def reject(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=reject)


def test_round_trip_arrays_and_summary(tmp_path: Path) -> None:
    result = make_result()
    folder = result.save(tmp_path / "run")
    assert folder == tmp_path / "run"
    loaded = Result.load(folder)
    assert set(loaded.signals) == set(result.signals)
    for name, arr in result.signals.items():
        np.testing.assert_array_equal(loaded[name], arr)
        assert loaded[name].shape == arr.shape
        assert loaded[name].dtype == arr.dtype
    assert loaded.summary == result.summary
    assert loaded.stop_reason is None
    np.testing.assert_array_equal(loaded.t, result.t)


def test_round_trip_converts_numpy_and_tuples_to_json(tmp_path: Path) -> None:
    summary = {
        "np_float": np.float64(1.5),
        "np_int": np.int64(7),
        "np_bool": np.bool_(True),
        "array": np.array([[1.0, 2.0], [3.0, 4.0]]),
        "tuple": (1, "two", 3.0),
        "int_keys": {1: "one"},
    }
    Result({"t": np.zeros(1)}, summary).save(tmp_path)
    loaded = Result.load(tmp_path).summary
    assert loaded == {
        "np_float": 1.5,
        "np_int": 7,
        "np_bool": True,
        "array": [[1.0, 2.0], [3.0, 4.0]],
        "tuple": [1, "two", 3.0],
        "int_keys": {"1": "one"},
    }
    assert isinstance(loaded["np_int"], int)


def test_non_finite_python_floats_become_null(tmp_path: Path) -> None:
    summary = {
        "rms_exy_window": float("nan"),
        "peak": float("inf"),
        "low": -math.inf,
        "nested": {"values": [1.0, float("nan"), 3.0]},
        "ok": 2.0,
    }
    Result({"t": np.zeros(2)}, summary).save(tmp_path)
    text = (tmp_path / SUMMARY_FILE).read_text()
    data = strict_json(text)  # standard JSON: no NaN / Infinity literals
    data.pop("result_sha256")
    assert data == {
        "rms_exy_window": None,
        "peak": None,
        "low": None,
        "nested": {"values": [1.0, None, 3.0]},
        "ok": 2.0,
    }
    assert Result.load(tmp_path).summary == data


def test_non_finite_numpy_values_become_null(tmp_path: Path) -> None:
    # Summaries hold numpy scalars and arrays too (e.g. metrics computed with numpy):
    # their NaN / inf must also be written as null, giving standard JSON.
    summary = {
        "np_nan": np.float64("nan"),
        "np_inf": np.float32("inf"),
        "array": np.array([1.0, np.nan, np.inf]),
    }
    Result({"t": np.zeros(1)}, summary).save(tmp_path)
    data = strict_json((tmp_path / SUMMARY_FILE).read_text())
    data.pop("result_sha256")  # the checksum of result.npz, tested below
    assert data == {"np_nan": None, "np_inf": None, "array": [1.0, None, None]}


def test_nan_signals_round_trip(tmp_path: Path) -> None:
    signals = {"t": np.arange(3.0), "x": np.array([1.0, np.nan, np.inf])}
    Result(signals, {}).save(tmp_path)
    loaded = Result.load(tmp_path)
    np.testing.assert_array_equal(loaded["x"], signals["x"])  # NaN == NaN for this helper


def test_stop_reason_round_trip(tmp_path: Path) -> None:
    result = make_result()
    result.summary["stop_reason"] = "target outside the image at t = 0.1000 s"
    result.save(tmp_path)
    loaded = Result.load(tmp_path)
    assert loaded.stop_reason == "target outside the image at t = 0.1000 s"
    assert "stop_reason = 'target outside the image" in repr(loaded)


def test_no_tmp_files_left(tmp_path: Path) -> None:
    make_result().save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([RESULT_FILE, SUMMARY_FILE])
    assert not list(tmp_path.rglob("*.tmp"))


def test_save_overwrites_an_existing_result(tmp_path: Path) -> None:
    make_result(25).save(tmp_path)
    second = make_result(7)
    second.summary["name"] = "second"
    second.save(tmp_path)
    loaded = Result.load(tmp_path)
    assert len(loaded.t) == 7
    assert loaded.summary["name"] == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([RESULT_FILE, SUMMARY_FILE])


def test_save_creates_nested_folders(tmp_path: Path) -> None:
    folder = tmp_path / "a" / "b" / "c"
    make_result().save(str(folder))  # str accepted too
    assert (folder / RESULT_FILE).is_file()
    assert (folder / SUMMARY_FILE).is_file()


def test_load_folder_without_result_npz(tmp_path: Path) -> None:
    (tmp_path / SUMMARY_FILE).write_text("{}\n")
    with pytest.raises(FileNotFoundError) as info:
        Result.load(tmp_path)
    message = str(info.value)
    assert str(tmp_path) in message
    assert RESULT_FILE in message
    assert "not a vservo result folder" in message


def test_load_nonexistent_folder(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"no result\.npz"):
        Result.load(tmp_path / "missing")


def test_load_without_summary_gives_empty_summary(tmp_path: Path) -> None:
    make_result().save(tmp_path)
    (tmp_path / SUMMARY_FILE).unlink()
    loaded = Result.load(tmp_path)
    assert loaded.summary == {}
    assert loaded.stop_reason is None
    assert "q" in loaded


def test_getitem_missing_signal_lists_available() -> None:
    result = make_result()
    with pytest.raises(KeyError) as info:
        result["tau"]
    message = info.value.args[0]
    assert "no signal 'tau'" in message
    assert "available: count, e_a, e_xy, q, t, tensor" in message


def test_contains_and_getitem() -> None:
    result = make_result()
    assert "q" in result
    assert "tau" not in result
    assert result["q"] is result.signals["q"]


def test_result_needs_time_signal() -> None:
    with pytest.raises(ValueError, match="time signal 't'"):
        Result({"q": np.zeros((2, 3))}, {})


def test_repr_of_empty_result() -> None:
    assert "0 samples to t = 0 s" in repr(Result({"t": np.zeros(0)}, {}))


def test_a_summary_of_another_result_is_refused(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    make_result().save(a)
    other = make_result()
    other.signals["t"] = other.signals["t"] + 1.0
    other.save(b)
    (a / SUMMARY_FILE).write_bytes((b / SUMMARY_FILE).read_bytes())  # a mixed folder
    with pytest.raises(ValueError, match=r"belongs to another result\.npz"):
        Result.load(a)


def test_a_summary_without_its_checksum_is_refused(tmp_path: Path) -> None:
    """Pairing is not opt-out: a summary that names no result_sha256 belongs to no archive."""
    make_result().save(tmp_path)
    data = json.loads((tmp_path / SUMMARY_FILE).read_text())
    del data["result_sha256"]
    (tmp_path / SUMMARY_FILE).write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"summary\.json: no result_sha256"):
        Result.load(tmp_path)


def test_a_folder_at_summary_json_is_neither_skipped_nor_half_replaced(tmp_path: Path) -> None:
    make_result().save(tmp_path)
    before = (tmp_path / RESULT_FILE).read_bytes()
    (tmp_path / SUMMARY_FILE).unlink()
    (tmp_path / SUMMARY_FILE).mkdir()
    with pytest.raises(ValueError, match=r"summary\.json: not a vservo result file"):
        Result.load(tmp_path)
    with pytest.raises(OSError, match=r"summary\.json: cannot replace: a folder is in the way"):
        make_result(7).save(tmp_path)
    assert (tmp_path / RESULT_FILE).read_bytes() == before  # not replaced alone
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_torn_archive_is_reported_as_torn_not_as_a_mixed_pair(tmp_path: Path) -> None:
    """The archive is checked before the checksum: a half-written result.npz (what a save
    without temporary file and rename leaves) is told apart from a pair of two runs."""
    make_result(2000).save(tmp_path)
    data = (tmp_path / RESULT_FILE).read_bytes()
    (tmp_path / RESULT_FILE).write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a vservo result") as info:
        Result.load(tmp_path)
    assert "mixes two runs" not in str(info.value)


def test_a_failed_save_keeps_the_previous_result_whole(tmp_path: Path, monkeypatch) -> None:
    """Written to a temporary file and renamed: a crash mid-write leaves the old files."""
    first = make_result()
    first.save(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    import vservo.files as files

    real = files.os.fsync

    def full_disk(fd):
        real(fd)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        make_result().save(tmp_path)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    Result.load(tmp_path)  # still a consistent pair


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"not a zip", "not a vservo result"), (b"PK\x03\x04garbage", "not a vservo result")],
)
def test_a_corrupt_result_file_is_a_clear_error(tmp_path: Path, content, message) -> None:
    (tmp_path / RESULT_FILE).write_bytes(content)
    with pytest.raises(ValueError, match=message):
        Result.load(tmp_path)


def test_an_archive_that_would_expand_beyond_the_bound_is_refused(tmp_path: Path) -> None:
    import zipfile

    with zipfile.ZipFile(tmp_path / RESULT_FILE, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("t.npy", b"\0" * (64 << 20))  # 64 MiB of zeros compress to ~64 KiB
    import vservo.simulation.results as results

    old = results.MAX_LOAD_BYTES
    results.MAX_LOAD_BYTES = 32 << 20
    try:
        with pytest.raises(ValueError, match="refused"):
            Result.load(tmp_path)
    finally:
        results.MAX_LOAD_BYTES = old


def test_concurrent_saves_never_crash_and_readers_never_see_a_torn_file(tmp_path: Path) -> None:
    """Three processes save 30 results each into one folder while this one reads it: between
    the two renames of a save a reader may find a mixed pair (told as such), never a torn
    archive (which writing in place, without temporary file and rename, would show)."""
    import subprocess
    import sys
    import time

    folder = tmp_path / "shared"
    Result({"t": np.zeros(1)}, {}).save(folder)
    writer = (
        "import sys, numpy as np\n"
        "from vservo.simulation.results import Result\n"
        "k = int(sys.argv[2])\n"
        "for i in range(30):\n"
        "    t = np.arange(2000.0) + 1e4 * k + i\n"
        "    Result({'t': t, 'x': np.sin(t)}, {'writer': k, 'i': i}).save(sys.argv[1])\n"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", writer, str(folder), str(k)]) for k in range(3)
    ]
    reads, mixed = 0, 0
    while any(p.poll() is None for p in procs):
        try:
            result = Result.load(folder)
        except ValueError as exc:
            assert "mixes two runs" in str(exc)  # detected, never silently accepted
            mixed += 1
            continue
        reads += 1
        if "writer" in result.summary:  # the pair belongs together
            k, i = result.summary["writer"], result.summary["i"]
            np.testing.assert_array_equal(result.t, np.arange(2000.0) + 1e4 * k + i)
        time.sleep(0.001)
    assert [p.wait(timeout=60) for p in procs] == [0, 0, 0]
    assert reads > 0
    assert not list(folder.glob("*.tmp"))
