"""vservo.simulation.compiled: the ideal cascade's compiled right-hand side is the Python
evaluation.

For every shipped scene it serves, ẋ from the kernels equals ``CascadeRunner._evaluate`` to
1e-9 at random states; runners it must not serve fall back to the Python evaluation; a state
the kernel cannot evaluate gives the Python path's stop; and ``VSERVO_KERNELS=0`` turns the
kernels off.
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from vservo import load_experiment
from vservo.controllers.base import StopSimulation
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.spec import ExperimentSpec
from vservo.kernels import compiled

# every test here compares the kernel path with the Python one: none without the kernels
pytestmark = pytest.mark.skipif(
    compiled is None, reason="the compiled kernels are not built or are switched off"
)


@pytest.mark.parametrize(
    "config",
    [
        "paper_3r.yaml",
        "paper_3r_vs.yaml",
        "ur5_camera_only.yaml",
        "panda_camera_only.yaml",
        "ur5_eye_in_hand_sphere.yaml",
    ],
)
def test_the_compiled_rhs_is_the_python_evaluation(config):
    exp = load_experiment(config)
    runner = exp.runner()
    if runner._compiled is None:
        assert type(runner.kinematic).__name__ != "IndirectAdaptiveIBVS"
        return
    # the camera-only scenes take the regressor's J and J̇ from the plant's own pass
    assert runner._compiled.shared_pass == ("camera_only" in config or "eye_in_hand" in config)
    # a camera on the hand: the target relative to its frame
    assert (runner._compiled.frame_id is not None) == ("eye_in_hand" in config)
    _check_against_python(exp, runner)


def test_a_camera_on_the_hand_with_its_own_nominal_robot_uses_the_regressors_jacobians():
    """Eye-in-hand with a stated nominal robot (a separate model): no shared pass."""
    spec = ExperimentSpec.load("ur5_eye_in_hand_sphere.yaml")
    robot = {k: v for k, v in spec.to_dict()["robot"].items() if k not in ("q0", "v0")}
    exp = spec.set("nominal_robot", robot).build()
    runner = exp.runner()
    assert runner._compiled.frame_id is not None and not runner._compiled.shared_pass
    _check_against_python(exp, runner)


@pytest.mark.parametrize(
    "params",
    [{}, {"adaptation_bandwidth": 300.0}, "subclass", "own law"],
    ids=["built-in", "bandwidth option", "subclass", "subclass with its own law"],
)
def test_slotine_li_skips_its_compute_only_where_its_kernel_is_its_law(params):
    """The hot path calls the loop's kernel_step, which the loop offers only where the kernel
    is its law: not with an option outside it, nor for a subclass that overrides compute (a
    subclass that does not keeps the kernel). Every case gives the Python evaluation's ẋ."""
    from vservo.controllers import SlotineLiAdaptive

    class Mine(SlotineLiAdaptive):
        pass

    class OwnLaw(SlotineLiAdaptive):
        def compute(self, t, x, inp):
            tau, x_dot, diagnostics = super().compute(t, x, inp)
            return tau, x_dot, diagnostics

    exp = load_experiment("panda_camera_only.yaml")
    dyn = exp.dynamic
    if params in ("subclass", "own law"):
        cls = Mine if params == "subclass" else OwnLaw
        exp.dynamic = cls(dyn.a_d0, dyn.regressor, dyn.K_D, dyn.gamma_d)
    else:
        for key, value in params.items():
            setattr(dyn, key, value)
    runner = exp.runner()
    kernel_expected = params in ({}, "subclass")
    assert (runner._compiled.dynamic_step is not None) == kernel_expected
    _check_against_python(exp, runner)


def test_each_rhs_is_a_fresh_array():
    """The integrators keep every stage: a later evaluation must not overwrite an earlier."""
    runner = load_experiment("panda_camera_only.yaml").runner()
    x = runner.initial_state()
    first = runner.rhs(0.1, x)
    kept = first.copy()
    runner.rhs(0.7, x * 1.01)
    np.testing.assert_array_equal(first, kept)


def test_a_separate_nominal_robot_keeps_its_own_jacobians():
    """A stated nominal robot (here the same URDF, a separate model) gets its own J and J̇."""
    spec = ExperimentSpec.load("ur5_camera_only.yaml")
    robot = {k: v for k, v in spec.to_dict()["robot"].items() if k not in ("q0", "v0")}
    exp = spec.set("nominal_robot", robot).build()
    runner = exp.runner()
    assert runner._compiled is not None and not runner._compiled.shared_pass
    _check_against_python(exp, runner)


def _check_against_python(exp, runner):
    rng = np.random.default_rng(1)
    x0 = runner.initial_state()
    n = exp.plant.n
    for _ in range(25):
        x = x0.copy()
        x[: 2 * n] += rng.normal(0.0, 0.05, 2 * n)
        x[2 * n :] *= 1.0 + rng.normal(0.0, 0.05, x.size - 2 * n)
        t = float(rng.uniform(0.0, 30.0))
        fast, fast_parts, _ = runner._evaluate(t, x)
        python, python_parts, _ = runner._evaluate_full(t, x)
        atol = 1e-9 * np.abs(python).max()
        np.testing.assert_allclose(fast, python, rtol=1e-9, atol=atol)
        # the integrators' path (the built-in Slotine-Li straight to its kernels)
        np.testing.assert_allclose(runner.rhs(t, x), python, rtol=1e-9, atol=atol)
        fast_sig, python_sig = _signals(fast_parts), _signals(python_parts)
        assert fast_sig.keys() == python_sig.keys()
        for name, value in python_sig.items():
            np.testing.assert_allclose(fast_sig[name], value, rtol=1e-9, atol=1e-9, err_msg=name)


def _signals(parts):
    kin, p_v, p_d, ref, tau, kdiag, ddiag = parts
    base = {"p": kin.p, "p_v": p_v, "p_d": p_d, "u": ref.u, "u_dot": ref.u_dot, "tau": tau}
    return base | kdiag | ddiag


def _paper(**changes):
    data, label = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    return experiment_from_dict(data, label)


@pytest.mark.parametrize(
    "changes",
    [
        {"simulation": {"controller_rate": 1000.0}},  # the sampled clock
        {"actuation": {"torque_limit": 50.0}},
        {
            "kinematic_loop": {
                "params": {
                    **_paper().config["kinematic_loop"]["params"],
                    "safeguard": {"type": "hadamard", "min_ratio": 0.1},
                }
            }
        },
    ],
)
def test_other_runners_use_the_python_evaluation(changes):
    assert _paper(**changes).runner()._compiled is None


@pytest.mark.parametrize("where", ["non-finite joint", "zero estimates"])
def test_a_state_the_kernel_cannot_evaluate_stops_as_the_python_path_does(where):
    runner = _paper().runner()
    x = runner.initial_state()
    if where == "non-finite joint":
        x[1] = np.nan
    else:
        x[runner.state_slices["a_perp"]] = 0.0  # Ĵ* singular
    with pytest.raises(StopSimulation) as fast:
        runner.rhs(0.0, x)
    with pytest.raises(StopSimulation) as python:
        runner._evaluate_full(0.0, x)
    assert str(fast.value) == str(python.value)


def test_vservo_kernels_0_turns_the_kernels_off():
    code = (
        "from vservo import load_experiment; from vservo.kernels import compiled; "
        "r = load_experiment('paper_3r.yaml').runner(); "
        "print(compiled is None, r._compiled is None, r.kinematic.kernel_ is None)"
    )
    env = {**os.environ, "VSERVO_KERNELS": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split() == ["True", "True", "True"]


def test_a_strided_state_is_evaluated_as_its_values():
    """solve_ivp hands out columns of its solution array: not contiguous."""
    runner = _paper().runner()
    x = runner.initial_state()
    strided = np.repeat(x, 3)[::3]
    assert not strided.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(runner.rhs(0.2, strided), runner.rhs(0.2, x))


def _bounded_paper(x_max: float = 800.0):
    """The paper scene with the camera 0.3 m above the shoulder (within the arm's 0.52 m
    reach) and image bounds, the right border at ``x_max`` [px]."""
    camera = {"position": [0.0, 0.0, 0.3], "image_bounds": [[-800.0, x_max], [-300.0, 300.0]]}
    return _paper(camera=camera).runner()


@pytest.mark.parametrize(
    ("q", "stop"),
    [
        (None, None),  # q0: imaged at x_c ≈ 713 px
        ("inf", "non-finite state"),
        ([0.0, np.pi / 2, 0.0], "target behind the camera"),  # the arm straight up: z 0.52 m
        ([0.0, 0.0, 0.0], "target outside the image"),  # stretched out: x_c ≈ 1008 px
    ],
)
def test_the_per_step_check_stops_where_the_python_check_does(q, stop):
    runner = _bounded_paper()
    assert runner._compiled is not None
    x = runner.initial_state()
    if q == "inf":
        x[-1] = np.inf
    elif q is not None:
        x[:3] = q
    messages = []
    for check in (runner._check, runner._compiled.check):
        try:
            check(0.5, x)
            messages.append(None)
        except StopSimulation as exc:
            messages.append(str(exc))
    assert messages[0] == messages[1]
    assert messages[0] is None if stop is None else messages[0].startswith(stop), messages[0]


def test_a_centroid_exactly_on_the_image_border_passes_as_in_python():
    """The kernel only passes states clearly inside; the border is the Python check's call."""
    runner = _bounded_paper()
    x = runner.initial_state()
    x_c = runner.camera.features(runner.plant.target_position(x[:3]), 1.0)[0]
    on_border = _bounded_paper(x_max=float(x_c))
    on_border._check(0.0, x)  # Python: visible (the bounds are inclusive)
    on_border._compiled.check(0.0, x)


def test_bindings_that_copy_frame_placements_turn_the_compiled_rhs_off(monkeypatch):
    """The hot path reads the target's position and its joint's motion from views of
    Pinocchio's data; a Pinocchio returning copies gets the Python evaluation (the same
    results), with a warning."""
    from vservo.simulation import compiled

    monkeypatch.setattr(compiled, "_data_views", lambda *args: None)
    with pytest.warns(RuntimeWarning, match="frame placements as copies"):
        runner = _paper().runner()
    assert runner._compiled is None
    x = runner.initial_state()
    assert np.isfinite(runner.rhs(0.3, x)).all()


@pytest.mark.parametrize("config", ["paper_3r.yaml", "panda_camera_only.yaml"])
def test_the_data_views_follow_the_data_and_give_getframevelocity_to_the_bit(config):
    """The kernel's ṗ = R (v + ω × arm) from the views equals Pinocchio's LOCAL_WORLD_ALIGNED
    frame velocity bit for bit (the operations in the order of its Eigen, no fused
    multiply-adds), so the compiled runs keep their bits."""
    import pinocchio as pin

    runner = load_experiment(config).runner()
    compiled, plant = runner._compiled, runner.plant
    model, fid = plant.model, plant.target_frame_id
    rng = np.random.default_rng(7)
    x0 = runner.initial_state()
    for _ in range(50):
        x = x0.copy()
        x[: 2 * plant.n] += rng.normal(0.0, 0.5, 2 * plant.n)
        compiled._kinematic(float(rng.uniform(0, 30)), x)
        q, v = x[: plant.n], x[plant.n : 2 * plant.n]
        np.testing.assert_allclose(compiled.position, plant.target_position(q), rtol=0, atol=0)
        # the same data the kernel read (the Panda's comes from the Jacobian-rate pass)
        expected = pin.getFrameVelocity(model, runner._data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_array_equal(compiled.p_dot, expected.linear)
        fresh = pin.Data(model)
        pin.forwardKinematics(model, fresh, q, v)
        linear = pin.getFrameVelocity(model, fresh, fid, pin.LOCAL_WORLD_ALIGNED).linear
        np.testing.assert_allclose(compiled.p_dot, linear, rtol=1e-12, atol=1e-14)


def _camera_angle_continuous():
    """The paper scene with the kinematic loop's camera-angle structure."""
    params = _paper().config["kinematic_loop"]["params"]
    structure = {"type": "camera_angle", "min_fraction": 0.9}
    return _paper(kinematic_loop={"params": {**params, "structure": structure}})


def _recorded_both_ways(exp, monkeypatch):
    """The run's Result through its CompiledRecorder and through the runner's signals."""
    from vservo.simulation.compiled import CompiledRecorder, CompiledRHS

    runner = exp.runner()
    assert isinstance(runner._compiled.recorder(3, 1.0, None), CompiledRecorder)
    fast = exp.run()
    monkeypatch.setattr(CompiledRHS, "recorder", lambda self, *args: None)
    return fast, exp.run()


@pytest.mark.parametrize(
    "config",
    [
        "paper_3r.yaml",
        "ur5_camera_only.yaml",
        "panda_camera_only.yaml",
        "camera angle",
        "ur5_eye_in_hand_sphere.yaml",
    ],
)
def test_the_compiled_recorder_records_what_signals_records_bit_for_bit(config, monkeypatch):
    exp = _camera_angle_continuous() if config == "camera angle" else load_experiment(config)
    exp.duration = 1.5
    fast, python = _recorded_both_ways(exp, monkeypatch)
    assert list(fast.signals) == list(python.signals)  # the same names, in the same order
    assert ("camera_angle" in fast.signals) == (config == "camera angle")
    for name, value in python.signals.items():
        got = fast.signals[name]
        assert got.dtype == value.dtype and got.flags.c_contiguous, name
        np.testing.assert_array_equal(got, value, err_msg=name)
    for key in ("rms_exy_window", "rms_ea_window", "peak_tau", "converged"):
        assert fast.summary[key] == python.summary[key], key


def test_a_run_stopped_early_keeps_the_same_rows_either_way(monkeypatch):
    """The target leaves a narrow image mid-run: the same stop, the same rows (no NaN row)."""
    exp = _paper(camera={"image_bounds": [[-800.0, 225.0], [-300.0, 300.0]]})
    fast, python = _recorded_both_ways(exp, monkeypatch)
    assert fast.summary["stop_reason"] == python.summary["stop_reason"]
    assert "image" in fast.summary["stop_reason"]
    assert 0 < len(fast.signals["t"]) == len(python.signals["t"]) < 3001
    for name, value in python.signals.items():
        np.testing.assert_array_equal(fast.signals[name], value, err_msg=name)


def test_a_row_the_kernel_flags_is_recorded_through_the_runner():
    """Ĵ* singular at an output time: the recorder asks the runner, which raises its stop."""
    runner = _paper().runner()
    recorder = runner._compiled.recorder(3, 1.0, None)
    x = runner.initial_state()
    recorder.sample(0.0, x)
    x[runner.state_slices["a_perp"]] = 0.0
    with pytest.raises(StopSimulation) as fast:
        recorder.sample(0.01, x)
    with pytest.raises(StopSimulation) as python:
        runner.signals(0.01, x)
    assert str(fast.value) == str(python.value)
    assert recorder.count == 1 and len(recorder.signals()["t"]) == 1
