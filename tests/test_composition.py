"""Composition: every registered kinematic loop with every registered dynamic loop runs through
the same runner (0.1 s horizon): no exception, finite signals.

Sphere loops run the paper 3R scene, with their parameters from the shipped paper-3R configs
(one per kinematic type); image-point loops run the shipped UR5 point scene. A kinematic loop
without such a config is reported as missing rather than skipped silently.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from vservo.controllers.registry import available, resolve
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
PAPER_A_D0 = [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]
DYNAMIC_PARAMS = {
    "slotine_li": {"a_d0": PAPER_A_D0, "regressor": "paper_3r"},
    "sliding_mode": {"a_d0": PAPER_A_D0, "regressor": "paper_3r"},
    "vs_relay": {"a_bar": [0.3, 0.4, 0.02, 0.02, 15.0, 0.8], "regressor": "paper_3r"},
    "computed_torque": {},
    "pd_gravity": {"K_D": [5.0, 5.0, 0.5]},
    "velocity_servo": {"time_constant": 0.02},
}


def _paper_configs() -> dict[str, dict]:
    """One paper-3R config per kinematic-loop type (the first in name order)."""
    out: dict[str, dict] = {}
    for path in sorted(CONFIGS.glob("paper_3r*.yaml")):
        data = yaml.safe_load(path.read_text())
        if not isinstance(data, dict) or "kinematic_loop" not in data:
            continue
        out.setdefault(data["kinematic_loop"]["type"], data)
    return out


PAPER = _paper_configs()
BUILTIN_KINEMATIC = sorted(
    n for n, c in available("kinematic").items() if c.__module__.startswith("vservo.")
)
POINT_LOOPS = [k for k in BUILTIN_KINEMATIC if resolve("kinematic", k).consumes("points")]
POINT_SCENE = "ur5_eye_to_hand_points.yaml"
POINT_PARAMS = {  # the adaptive loop needs its prior camera (world -> camera, eye-to-hand)
    "adaptive_point_ibvs": {
        "focal": [720.0, 690.0],
        "rotation": [["x", 180.0], ["z", 15.0]],
        "position": [0.55, 0.15, 0.95],
        "principal_point": [300.0, 255.0],
    },
}
UR5_DYNAMIC = {  # the UR5's own priors (36 base parameters) for the adaptive loops
    "slotine_li": {"prior": {"from": "nominal", "scale": 1.25}, "params": {"regressor": "base"}},
    "sliding_mode": {"prior": {"from": "nominal", "scale": 1.25}, "params": {"regressor": "base"}},
    "pd_gravity": {"params": {"K_D": 5.0}},
}
BUILTIN_DYNAMIC = sorted(
    n for n, c in available("dynamic").items() if c.__module__.startswith("vservo.")
)


def test_every_builtin_has_a_scene():
    assert set(BUILTIN_DYNAMIC) <= set(DYNAMIC_PARAMS), "add the new dynamic loop to DYNAMIC_PARAMS"
    missing = [k for k in BUILTIN_KINEMATIC if k not in PAPER and k not in POINT_LOOPS]
    assert not missing, f"no configs/paper_3r*.yaml uses kinematic loop(s) {missing}"


@pytest.mark.parametrize("dynamic", BUILTIN_DYNAMIC)
@pytest.mark.parametrize("kinematic", [k for k in BUILTIN_KINEMATIC if k in PAPER])
def test_pair_runs(kinematic, dynamic):
    data = copy.deepcopy(PAPER[kinematic])
    data["dynamic_loop"] = {"type": dynamic, "params": DYNAMIC_PARAMS[dynamic]}
    data["simulation"] = {"duration": 0.1, "integrator": "rk4", "dt": 1e-3, "record_dt": 0.01}
    result = experiment_from_dict(data, f"<{kinematic} + {dynamic}>").run()
    assert result.stop_reason is None
    assert result.t[-1] == pytest.approx(0.1)
    for name in ("q", "v", "u", "u_dot", "tau", "p_v"):
        assert np.all(np.isfinite(result[name])), name


# vs_relay needs relay bounds ā_j > |a_j| for every one of the arm's parameters: given for the
# paper 3R's 6 (DYNAMIC_PARAMS), not written for the UR5's 36, so it is left out here.
@pytest.mark.parametrize("dynamic", [d for d in BUILTIN_DYNAMIC if d != "vs_relay"])
@pytest.mark.parametrize("kinematic", POINT_LOOPS)
def test_point_pair_runs(kinematic, dynamic):
    data = copy.deepcopy(load_yaml(POINT_SCENE)[0])
    data["kinematic_loop"] = {"type": kinematic, "params": POINT_PARAMS.get(kinematic, {})}
    data["dynamic_loop"] = {"type": dynamic, **UR5_DYNAMIC.get(dynamic, {})}
    data["simulation"] = {"duration": 0.1, "integrator": "rk4", "dt": 1e-3, "record_dt": 0.01}
    result = experiment_from_dict(data, f"<{kinematic} + {dynamic}>").run()
    assert result.stop_reason is None
    assert result.t[-1] == pytest.approx(0.1)
    for name in ("q", "v", "u", "u_dot", "tau", "s", "e_s"):
        assert np.all(np.isfinite(result[name])), name
