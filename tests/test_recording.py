"""vservo.simulation.recording: output times, bounded signal buffers, and the reasons a run
stops."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers.base import StopSimulation
from vservo.simulation.recording import Recorder, RunStop, record_times


def test_record_times_include_both_ends_and_survive_roundoff() -> None:
    np.testing.assert_allclose(record_times(1.0, 0.1), np.arange(11) * 0.1)
    assert len(record_times(30.0, 0.01)) == 3001  # 30 / 0.01 is 2999.9999… in floats
    for bad in ((0.0, 0.1), (1.0, 0.0), (np.nan, 0.1), (1.0, np.inf)):
        with pytest.raises(ValueError, match="must be > 0 s"):
            record_times(*bad)


def test_the_recorder_allocates_once_and_keeps_only_the_rows_given() -> None:
    calls = []
    rec = Recorder(5, 2.0, lambda t, d: calls.append((t, d)))
    assert rec.signals().keys() == {"t"} and rec.signals()["t"].size == 0
    for k in range(3):
        rec.add(0.5 * k, {"t": 0.5 * k, "q": [k, -k]})
    buffers = {name: id(buf) for name, buf in rec.buffers.items()}
    assert rec.buffers["q"].shape == (5, 2)  # sized for the whole run at the first row
    out = rec.signals()
    np.testing.assert_array_equal(out["q"], [[0, 0], [1, -1], [2, -2]])
    assert calls == [(0.0, 2.0), (0.5, 2.0), (1.0, 2.0)]
    rec.add(1.5, {"t": 1.5, "q": [3, -3]})
    assert {name: id(buf) for name, buf in rec.buffers.items()} == buffers


@pytest.mark.parametrize(
    ("error", "reason"),
    [
        (StopSimulation("singular Ĵ* at t = 0.1 s"), "singular Ĵ* at t = 0.1 s"),
        (KeyboardInterrupt(), "interrupted"),
        (FloatingPointError("overflow"), "numerical failure: FloatingPointError: overflow"),
        (np.linalg.LinAlgError("Singular matrix"), "numerical failure: LinAlgError: Singular"),
    ],
)
def test_a_run_stop_keeps_the_reason(error, reason) -> None:
    with RunStop() as stop:
        raise error
    assert stop.reason.startswith(reason)


def test_a_programming_error_is_not_swallowed() -> None:
    with pytest.raises(TypeError), RunStop():
        raise TypeError("a bug")
    with RunStop() as stop:
        pass
    assert stop.reason is None


def test_given_buffers_are_filled_in_place_and_returned_contiguous() -> None:
    packed = np.full((4, 3), np.nan)  # two signals as column views of one packed array
    rec = Recorder(4, 1.0, None, {"t": packed[:, 0], "q": packed[:, 1:]})
    rec.add(0.0, {"t": 0.0, "q": [1.0, 2.0]})
    rec.add(0.5, {"t": 0.5, "q": [3.0, 4.0]})
    np.testing.assert_array_equal(packed[:2], [[0.0, 1.0, 2.0], [0.5, 3.0, 4.0]])
    out = rec.signals()
    assert list(out) == ["t", "q"] and all(a.flags.c_contiguous for a in out.values())
    np.testing.assert_array_equal(out["q"], [[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(KeyError):  # a name outside the given layout is refused
        rec.add(1.0, {"t": 1.0, "q": [0.0, 0.0], "x": 1.0})
