"""Property-based tests: random but valid configs either run a short horizon or fail with a
named reason (a ConfigError naming the source and key, or a stop reason) — never a crash.

Perturbs the paper scenario's gains, initial joints, camera pose and the realism options
(camera rate, latency, noise, saturation, friction).
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import experiment_from_dict

BASE, _ = load_yaml(None)
SOURCE = "<hypothesis>"
SETTINGS = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

positive = st.floats(0.2, 8.0, allow_nan=False)
small = st.floats(-0.3, 0.3, allow_nan=False)


@st.composite
def configs(draw, realism: bool):
    data = copy.deepcopy(BASE)
    data["simulation"]["duration"] = 0.05
    kin = data["kinematic_loop"]["params"]
    kin["K_k"] = draw(positive)
    kin["K_o"] = draw(positive)
    data["dynamic_loop"]["params"]["K_D"] = draw(positive)
    data["dynamic_loop"]["params"]["gamma_d"] = draw(positive)
    data["robot"]["q0"] = [q + draw(small) for q in data["robot"]["q0"]]
    data["camera"]["position"] = [c + 0.3 * draw(small) for c in data["camera"]["position"]]
    data["camera"]["rotation"] = [["x", 180.0 + 60 * draw(small)], ["z", 300 * draw(small)]]
    if realism:
        sensing = {"seed": draw(st.integers(0, 2**31))}
        sensing["frame_rate"] = draw(st.sampled_from([30.0, 60.0, 250.0, 1000.0]))
        sensing["latency_frames"] = draw(st.integers(0, 3))
        sensing["pixel_noise"] = draw(st.floats(0.0, 2.0))
        sensing["area_noise"] = draw(st.floats(0.0, 0.05))
        sensing["quantize"] = draw(st.booleans())
        sensing["projection"] = draw(st.sampled_from(["law7", "exact"]))
        sensing["on_target_lost"] = draw(st.sampled_from(["stop", "hold"]))
        data["sensing"] = sensing
        data["simulation"]["controller_rate"] = draw(st.sampled_from([1000.0, 4000.0]))
        data["actuation"] = {
            "torque_limit": draw(st.floats(1.0, 300.0)),
            "friction": {"viscous": draw(st.floats(0.0, 1.0))},
        }
    return data


def check_runs_or_names_a_reason(data):
    try:
        exp = experiment_from_dict(data, SOURCE)
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith(f"{SOURCE}: ") and "\n" not in message, message
        assert len(message) > len(SOURCE) + 10
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = exp.run()
    reason = result.stop_reason
    assert reason is None or (isinstance(reason, str) and reason), reason
    assert len(result.t) >= 1
    if reason is None:
        assert result.t[-1] == 0.05
        assert np.all(np.isfinite(result["q"]))


@SETTINGS
@given(configs(realism=False))
def test_random_ideal_configs_run_or_fail_with_a_named_reason(data):
    check_runs_or_names_a_reason(data)


@SETTINGS
@given(configs(realism=True))
def test_random_realistic_configs_run_or_fail_with_a_named_reason(data):
    check_runs_or_names_a_reason(data)
