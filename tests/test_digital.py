"""vservo.simulation.digital: the cascade as a digital controller, the code the runner's sampled
clock runs.

The decisive check: a plain loop written as a robot's control program would be — read the
encoders and the camera, ``step``, hold the torque, let the plant move one period — gives the
same trajectory as the simulator's sampled run, to rounding.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    StateBlock,
    StopSimulation,
)
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.kernels import compiled
from vservo.simulation.digital import DigitalController, TickError
from vservo.testing import check_controller

CALIBRATED = {"a_perp0": [15.127216, 15.127216, 0.0, 0.0], "a_z0": [0.026, 0.026]}


def paper(rate: float = 1000.0, duration: float = 0.3, **sensing):
    data, _ = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    data["simulation"] = {
        "duration": duration,
        "integrator": "rk4",
        "dt": 1.0 / rate,  # one plant RK4 step per control period
        "record_dt": 1.0 / rate,
        "controller_rate": rate,
    }
    if sensing:
        data["sensing"] = sensing
    return experiment_from_dict(data, "<digital>")


@pytest.mark.parametrize("integration", ["euler", "rk4"])
def test_a_plain_control_loop_reproduces_the_simulator(integration):
    exp = paper()
    exp.clock = dataclasses.replace(exp.clock, integration=integration)
    simulated = exp.run()

    ctrl = DigitalController.from_experiment(exp)
    plant, camera, n = exp.plant, exp.camera, exp.plant.n
    data = plant.new_data()
    beta = exp.target.beta_for(camera)
    h = ctrl.period
    x = np.concatenate([exp.q0, exp.v0])
    qs = []
    for k in range(round(exp.duration / h) + 1):
        t = k * h
        q, v = x[:n].copy(), x[n:].copy()
        qs.append(q)
        kin = plant.target_kinematics(q, v, data)
        features, a_dot = camera.measure(kin.p, kin.p_dot, beta)  # an ideal camera
        tau = ctrl.step(t, q, v, features, a_dot).tau

        def f(s, x, tau=tau):
            return np.concatenate([x[n:], plant.forward_dynamics(x[:n], x[n:], tau, data)])

        k1 = f(t, x)
        k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = f(t + h, x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    np.testing.assert_allclose(np.array(qs), simulated["q"], rtol=0, atol=1e-12)
    assert ctrl.ticks == len(simulated.t)


def test_the_first_tick_is_the_loops_at_t0_and_the_state_moves_by_euler():
    exp = paper()
    ctrl = DigitalController.from_experiment(exp)
    runner = exp.runner()
    x0 = runner.initial_state()
    q, v = exp.q0, exp.v0
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    p, a_dot = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    cmd = ctrl.step(0.0, q, v, p, a_dot)
    ref, tau, xk_dot, xd_dot, *_ = runner._loops(0.0, q, v, p, a_dot, x0[6:14], x0[14:])
    np.testing.assert_array_equal(cmd.u, ref.u)
    np.testing.assert_array_equal(cmd.tau, tau)
    np.testing.assert_array_equal(cmd.x, x0[6:])
    np.testing.assert_allclose(ctrl.x, x0[6:] + ctrl.period * np.concatenate([xk_dot, xd_dot]))


def test_a_filtered_area_rate_needs_no_rate_from_the_camera():
    exp = paper(frame_rate=1000.0, area_rate="filtered", area_rate_filter=0.02)
    ctrl = DigitalController.from_experiment(exp)
    assert ctrl.area_rate_filter == 0.02
    q, v = exp.q0, exp.v0
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    p, _ = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    assert ctrl.step(0.0, q, v, p).a_dot == 0.0  # the filter starts at the first area
    moved = p + np.array([0.0, 0.0, 2.0])
    assert ctrl.step(0.001, q, v, moved).a_dot == pytest.approx(2.0 / 0.02)


def test_errors_are_clear():
    exp = paper()
    ctrl = DigitalController.from_experiment(exp)
    with pytest.raises(ValueError, match="a_dot is needed"):
        ctrl.step(0.0, exp.q0, exp.v0, np.array([214.0, 0.0, 100.0]))
    with pytest.raises(StopSimulation, match="non-finite controller output"):
        ctrl.step(0.0, exp.q0, exp.v0, np.array([np.nan, 0.0, 100.0]), 0.0)
    with pytest.raises(ValueError, match="not one of: euler, rk4"):
        DigitalController.from_experiment(exp, integration="midpoint")
    data, label = load_yaml("paper_3r.yaml")
    with pytest.raises(ValueError, match="give the control rate"):
        DigitalController.from_experiment(experiment_from_dict(data, label))


# --------------------------------------------------------------------- lag and prediction
def _features(exp, q, v):
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    return exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))


@pytest.mark.parametrize("config", ["paper_3r.yaml", "ur5_camera_only.yaml"])
def test_the_indirect_loops_feature_jacobian_is_the_true_one_with_true_estimates(config):
    """``Ĵ*`` at the true parameters and the true features = ∂p/∂θ by central differences."""
    data, label = load_yaml(config)
    exp = experiment_from_dict(data, label)
    runner = exp.runner()
    truth = runner.kinematic.true_state(exp.plant, exp.camera, exp.target.beta_for(exp.camera))
    rng = np.random.default_rng(4)
    n = exp.plant.n
    for _ in range(3):
        q = exp.q0 + 0.05 * rng.standard_normal(n)
        p, _ = _features(exp, q, np.zeros(n))
        xk = np.concatenate([p[:2], truth["a_perp"], truth["a_z"]])
        J = runner.feature_jacobian(0.0, q, np.zeros(n), p, xk)
        h = 1e-6
        fd = np.column_stack(
            [
                (
                    _features(exp, q + h * e, np.zeros(n))[0]
                    - _features(exp, q - h * e, np.zeros(n))[0]
                )
                / (2 * h)
                for e in np.eye(n)
            ]
        )
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def _ticks(ctrl, exp, qs, frame=None, frame_time=None):
    """Step ``ctrl`` at 1 ms ticks through joint positions ``qs`` (zero velocity at t = 0)."""
    cmds = []
    for k, q in enumerate(qs):
        v = (qs[k] - qs[k - 1]) / ctrl.period if k else np.zeros_like(q)
        p, a_dot = frame if frame is not None else _features(exp, q, v)
        cmds.append(ctrl.step(k * ctrl.period, q, v, p, a_dot, frame_time))
    return cmds


def test_a_lagged_kinematic_loop_runs_on_the_encoders_of_t_minus_L():
    exp = paper()
    runner = exp.runner()
    lag = 0.0025  # 2.5 ticks: the encoders are interpolated between ticks 2 and 3 back
    ctrl = DigitalController(runner, runner.initial_state()[6:], 8, 1000.0, lag=lag)
    qs = [exp.q0 + 0.01 * k * np.array([1.0, -0.5, 0.3]) for k in range(6)]
    cmds = _ticks(ctrl, exp, qs)
    k = 5
    q_s = 0.5 * (qs[2] + qs[3])  # t − L = 2.5 ms
    v_s = 0.5 * ((qs[2] - qs[1]) + (qs[3] - qs[2])) / ctrl.period
    p, a_dot = _features(exp, qs[k], (qs[k] - qs[k - 1]) / ctrl.period)
    ref, *_ = runner.kinematic_step(k * 1e-3 - lag, q_s, v_s, p, a_dot, cmds[k].x[:8])
    np.testing.assert_allclose(cmds[k].u, ref.u + lag * ref.u_dot, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cmds[k].u_dot, ref.u_dot, rtol=1e-12, atol=1e-15)
    # before t = L the history's first entry stands for the past
    ref0, *_ = runner.kinematic_step(
        -lag, qs[0], np.zeros(3), *_features(exp, qs[0], np.zeros(3)), cmds[0].x[:8]
    )
    np.testing.assert_allclose(cmds[0].u, ref0.u + lag * ref0.u_dot, rtol=1e-12)


@pytest.mark.skipif(compiled is None, reason="the bound tick needs the compiled kernels")
@pytest.mark.parametrize("config", ["paper_3r.yaml", "panda_camera_only.yaml", "camera angle"])
@pytest.mark.parametrize(
    "options",
    [{}, {"integration": "rk4"}, {"lag": 0.0025}, {"prediction": True, "lag": 0.001}],
    ids=["euler", "rk4", "lag", "lag+prediction"],
)
def test_the_bound_tick_is_the_loops_compute_bit_for_bit(config, options):
    """The built-in indirect IBVS + Slotine-Li tick runs through its kernels bound once
    (DigitalController._bind_evaluate); every output equals the loops' compute to the bit.
    "camera angle": the 60 Hz config's loops with the camera-angle structure, without the
    bandwidth option (which keeps compute)."""
    if config == "camera angle":
        data, label = load_yaml("paper_3r_camera_60hz.yaml")
        del data["dynamic_loop"]["params"]["adaptation_bandwidth"]
    else:
        data, label = load_yaml(config)
    exp = experiment_from_dict(data, label)
    runner = exp.runner()
    n = exp.plant.n
    nk = runner._sk.stop - runner._sk.start
    x0 = runner.initial_state()[2 * n :]
    bound = DigitalController(runner, x0, nk, 1000.0, **options)
    plain = DigitalController(runner, x0, nk, 1000.0, **options)
    assert "_evaluate" in vars(bound)  # the bound path is on
    del plain._evaluate  # the loops' compute
    rng = np.random.default_rng(4)
    qs = [exp.q0 + 0.003 * k * rng.normal(size=n) for k in range(8)]
    frame_time = 0.0 if options.get("prediction") else None
    for a, b in zip(
        _ticks(bound, exp, qs, None, frame_time),
        _ticks(plain, exp, qs, None, frame_time),
        strict=True,
    ):
        for field in ("u", "u_dot", "tau_cmd", "tau", "x", "p"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        assert a.kinematic_diagnostics.keys() == b.kinematic_diagnostics.keys()
        for key, value in a.kinematic_diagnostics.items():
            np.testing.assert_array_equal(value, b.kinematic_diagnostics[key], err_msg=key)
        np.testing.assert_array_equal(
            a.dynamic_diagnostics["sigma"], b.dynamic_diagnostics["sigma"]
        )
    np.testing.assert_array_equal(bound.x, plain.x)


def test_the_bound_tick_is_off_for_another_loop_or_option():
    exp = paper()
    runner = exp.runner()
    bound = "_evaluate" in vars(DigitalController(runner, runner.initial_state()[6:], 8, 1000.0))
    assert bound == (compiled is not None)  # the bound tick is the kernels'
    runner.dynamic.adaptation_bandwidth = 300.0  # outside the Slotine-Li kernel step
    runner.dynamic.configure(ControllerContext(exp.nominal))
    assert "_evaluate" not in vars(DigitalController(runner, runner.initial_state()[6:], 8, 1000.0))


def test_prediction_leaves_a_fresh_frame_and_moves_an_old_one_by_the_model():
    exp = paper()
    runner = exp.runner()
    x0 = runner.initial_state()[6:]
    qs = [exp.q0 + 0.01 * k * np.array([1.0, -0.5, 0.3]) for k in range(5)]
    plain = _ticks(DigitalController(runner, x0, 8, 1000.0), exp, qs)
    fresh = []
    predicted = DigitalController(runner, x0, 8, 1000.0, prediction=True)
    for k, q in enumerate(qs):  # every frame taken at its tick: prediction changes nothing
        v = (qs[k] - qs[k - 1]) / 1e-3 if k else np.zeros(3)
        fresh.append(predicted.step(k * 1e-3, q, v, *_features(exp, q, v), k * 1e-3))
    for a, b in zip(plain, fresh, strict=True):
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.tau, b.tau)
    # one frame taken at t = 0 and used for 4 ms: moved by Ĵ*(θ(t), p0) (θ(t) − θ(0))
    frame = _features(exp, qs[0], np.zeros(3))
    ctrl = DigitalController(runner, x0, 8, 1000.0, prediction=True)
    cmds = _ticks(ctrl, exp, qs, frame, 0.0)
    k = 4
    J = runner.feature_jacobian(k * 1e-3, qs[k], np.zeros(3), frame[0], cmds[k].x[:8])
    np.testing.assert_allclose(cmds[k].p, frame[0] + J @ (qs[k] - qs[0]), rtol=1e-12)
    np.testing.assert_array_equal(cmds[0].p, frame[0])
    with pytest.raises(ValueError, match="capture time p_time"):
        ctrl.step(0.005, qs[0], np.zeros(3), *frame)


def _paper_with(**simulation):
    data, _ = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    data["simulation"].update(simulation)
    return data


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"kinematic_lag": 0.004}, "kinematic_lag: only used with sampled-data control"),
        ({"frame_prediction": "model"}, "frame_prediction: only used with sampled-data"),
        ({"controller_rate": 1000, "kinematic_lag": "soon"}, "expected seconds or 'latency'"),
        ({"controller_rate": 1000, "kinematic_lag": -0.001}, "must be >= 0 s or 'latency'"),
        ({"controller_rate": 1000, "frame_prediction": "kalman"}, "kalman"),
    ],
)
def test_bad_digital_options_are_named(change, message):
    from vservo.experiments.config import ConfigError

    with pytest.raises(ConfigError, match=message):
        experiment_from_dict(_paper_with(**change), "<digital>")


def test_prediction_needs_a_loop_with_a_jacobian_model():
    from vservo.experiments.config import ConfigError

    data, label = load_yaml("paper_3r_calibrated.yaml")
    data["simulation"].update(controller_rate=1000.0, frame_prediction="model")
    with pytest.raises(ConfigError, match="CalibratedIBVS has none"):
        experiment_from_dict(data, label)


# --------------------------------------------------------------------- the shipped cases
PAPER_OPTIONS = {
    ("simulation", "controller_rate"),
    ("simulation", "kinematic_lag"),
    ("simulation", "frame_prediction"),
    ("dynamic_loop", "params", "adaptation_bandwidth"),
    ("kinematic_loop", "params", "structure", "type"),
    ("kinematic_loop", "params", "structure", "min_fraction"),
}
SAMPLED_CASES = [
    "paper_3r_controller_1khz.yaml",
    "paper_3r_camera_250hz.yaml",
    "paper_3r_camera_60hz.yaml",
]


def _leaves(tree, path=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, (*path, key))
    else:
        yield path, tree


@pytest.mark.parametrize("config", SAMPLED_CASES)
def test_a_sampled_case_is_the_paper_scenario_plus_its_sampling_and_options(config):
    paper_cfg, _ = load_yaml("paper_3r.yaml")
    case, _ = load_yaml(config)
    base = {p: v for p, v in _leaves(paper_cfg) if p[0] not in ("name", "description")}
    mine = {p: v for p, v in _leaves(case) if p[0] not in ("name", "description", "sensing")}
    extra = set(mine) - set(base)
    assert extra <= PAPER_OPTIONS, extra
    assert {p for p in base if base[p] != mine.get(p)} == set()  # paper values untouched


@pytest.mark.parametrize(
    ("config", "max_exy", "max_ea"),
    [
        ("paper_3r_controller_1khz.yaml", 0.4, 0.2),
        ("paper_3r_camera_250hz.yaml", 0.4, 0.2),
        ("paper_3r_camera_60hz.yaml", 0.4, 0.25),
    ],
)
def test_the_paper_scenario_converges_with_a_real_controller_and_camera(config, max_exy, max_ea):
    """Issue goals: RMS ‖e_xy‖ ≤ 1 px and |e_a| ≤ 0.5 px² over the last 10 s, peak |τ| ≤
    100 N·m; the bounds here are tighter, about 1.5× what was measured (0.253 px / 0.104 px² /
    9.4 N·m, 0.249 / 0.111 / 9.3 and 0.240 / 0.132 / 9.4)."""
    data, label = load_yaml(config)
    result = experiment_from_dict(data, label).run()
    s = result.summary
    assert s["stop_reason"] is None
    assert s["rms_exy_window"] <= max_exy
    assert s["rms_ea_window"] <= max_ea
    assert np.abs(result["tau"]).max() <= 100.0


# ----------------------------------------------------------------------------- discrete time
class _IntegralDamping(DynamicController):
    """τ = −K σ − K_I ξ with ξ̇ = σ (continuous time): the discrete twin's reference."""

    def __init__(self, K: float = 5.0, K_I: float = 1.0) -> None:
        self.K = K
        self.K_I = K_I

    def configure(self, ctx: ControllerContext) -> None:
        self.n_, self.period_ = ctx.n, ctx.period

    def state_blocks(self) -> list[StateBlock]:
        return [StateBlock("xi", np.zeros(self.n_))]

    def compute(self, t, x, inp):
        sigma = inp.v - inp.u
        return -self.K * sigma - self.K_I * x, sigma.copy(), {}


class _DiscreteIntegralDamping(_IntegralDamping):
    """The same law in discrete time: ξ⁺ = ξ + T σ."""

    time_domain = "discrete"

    def compute(self, t, x, inp):
        sigma = inp.v - inp.u
        return -self.K * sigma - self.K_I * x, x + self.period_ * sigma, {}


def _with_dynamic(cls: type, integration: str = "euler", rate: float | None = 1000.0):
    exp = paper()
    exp.dynamic = cls()
    if rate is None:
        exp.clock = None
    else:
        exp.clock = dataclasses.replace(exp.clock, rate=rate, integration=integration)
    return exp


def test_a_discrete_loop_passes_check_controller() -> None:
    passed = check_controller(_DiscreteIntegralDamping)
    assert "purity" in passed and "finite" in passed


def test_a_discrete_loop_is_its_forward_euler_twin_bit_for_bit() -> None:
    """ξ⁺ = ξ + Tσ taken as the next state is what Euler integration of ξ̇ = σ gives."""
    twin = _with_dynamic(_IntegralDamping).run()
    discrete = _with_dynamic(_DiscreteIntegralDamping).run()
    assert discrete.stop_reason is None and twin.stop_reason is None
    for key in ("q", "xi", "a_perp", "tau"):
        assert np.array_equal(discrete[key], twin[key]), key
    assert np.abs(discrete["xi"][-1]).max() > 1e-4  # the integral did move


def test_a_discrete_state_is_held_through_the_rk4_stages_of_a_continuous_loop() -> None:
    exp = _with_dynamic(_DiscreteIntegralDamping, integration="rk4")
    ctrl = DigitalController.from_experiment(exp)
    runner, nk = exp.runner(), ctrl._nk
    q, v = exp.q0, exp.v0 + 0.1
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    p, a_dot = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    x0 = ctrl.x.copy()
    cmd = ctrl.step(0.0, q, v, p, a_dot)
    sigma = v - cmd.u
    assert np.array_equal(ctrl.x[nk:], x0[nk:] + ctrl.period * sigma)  # exactly x⁺
    euler = x0[:nk] + ctrl.period * runner.kinematic_step(0.0, q, v, p, a_dot, x0[:nk])[1]
    assert not np.allclose(ctrl.x[:nk], euler, rtol=0, atol=1e-15)  # RK4 moved the kinematic one


def test_a_discrete_loop_gets_the_period_and_is_refused_in_continuous_time() -> None:
    exp = _with_dynamic(_DiscreteIntegralDamping, rate=500.0)
    assert exp.runner().dynamic.period_ == pytest.approx(1 / 500.0)
    assert _with_dynamic(_IntegralDamping, rate=None).runner().dynamic.period_ is None
    with pytest.raises(
        ValueError, match="discrete-time dynamic loop: it runs only at a controller"
    ):
        _with_dynamic(_DiscreteIntegralDamping, rate=None).runner()


def test_a_discrete_loop_in_a_config_without_a_rate_is_a_config_error() -> None:
    data, _ = load_yaml("paper_3r.yaml")
    data["dynamic_loop"] = {"type": "test_digital:_DiscreteIntegralDamping"}
    with pytest.raises(ConfigError, match=r"<t>: _DiscreteIntegralDamping is a discrete-time"):
        experiment_from_dict(data, "<t>")


def test_an_unknown_time_domain_is_refused() -> None:
    class Odd(_IntegralDamping):
        time_domain = "hybrid"

    with pytest.raises(ValueError, match="time_domain = 'hybrid'"):
        _with_dynamic(Odd).runner()


# --------------------------------------------------------------------- refused ticks
def _tick_inputs(exp, k, period=1e-3):
    """The inputs of tick ``k`` along a smooth joint motion (1 ms ticks)."""
    q = exp.q0 + 0.01 * k * np.array([1.0, -0.5, 0.3])
    v = np.array([10.0, -5.0, 3.0]) if k else np.zeros(3)
    p, a_dot = _features(exp, q, v)
    return k * period, q, v, p, a_dot


def _state(ctrl):
    return ctrl.x.copy(), ctrl.ticks, ctrl._w, list(ctrl._encoders)


@pytest.mark.parametrize(
    ("change", "argument", "message"),
    [
        ({"t": 0.0005}, "t", r"t = 0.0005 s is before the previous tick's t = 0.001 s"),
        ({"t": 1e9}, "t", r"more than 1 s after the previous tick"),
        ({"t": float("nan")}, "t", r"t must be a finite time"),
        ({"q": np.zeros(2)}, "q", r"q must be 3 numbers, got shape \(2,\)"),
        ({"v": np.zeros((3, 1))}, "v", r"v must be 3 numbers, got shape \(3, 1\)"),
        ({"p": np.zeros(4)}, "p", r"p must be 3 numbers"),
        ({"q": ["a", "b", "c"]}, "q", r"q must be 3 numbers, got \['a', 'b', 'c'\]"),
        ({"q": np.array([0.0, np.nan, 0.0])}, "q", r"q is not finite \(\[0.0, nan, 0.0\]\)"),
        ({"v": np.array([np.inf, 0.0, 0.0])}, "v", r"v is not finite"),
        ({"a_dot": float("nan")}, "a_dot", r"a_dot must be a finite area rate"),
        ({"p_time": float("nan")}, "p_time", r"p_time must be a finite capture time"),
        ({"p_time": 0.5}, "p_time", r"not after t = 0.002 s, got 0.5"),
    ],
    ids=[
        "t-backwards",
        "t-jump",
        "t-nan",
        "q-short",
        "v-2d",
        "p-long",
        "q-text",
        "q-nan",
        "v-inf",
        "a_dot-nan",
        "p_time-nan",
        "p_time-future",
    ],
)
def test_a_refused_tick_names_its_argument_and_changes_nothing(change, argument, message):
    """Validated first (one exception type, the argument named), and the controller is left
    as it was: the next good tick gives the bits it gives without the refused one."""
    exp = paper()
    runner = exp.runner()
    x0 = runner.initial_state()[6:]
    refused = DigitalController(runner, x0, 8, 1000.0, lag=0.0025, prediction=True)
    clean = DigitalController(runner, x0, 8, 1000.0, lag=0.0025, prediction=True)
    for k in range(2):
        for ctrl in (refused, clean):
            t, q, v, p, a_dot = _tick_inputs(exp, k)
            ctrl.step(t, q, v, p, a_dot, t)
    t, q, v, p, a_dot = _tick_inputs(exp, 2)
    bad = {"t": t, "q": q, "v": v, "p": p, "a_dot": a_dot, "p_time": t, **change}
    before = _state(refused)
    with pytest.raises(TickError, match=message) as info:
        refused.step(**bad)
    assert info.value.argument == argument
    assert isinstance(info.value, ValueError) and isinstance(info.value, StopSimulation)
    after = _state(refused)
    assert np.array_equal(after[0], before[0]) and after[1:3] == before[1:3]
    assert len(after[3]) == len(before[3])
    for k in range(2, 8):
        t, q, v, p, a_dot = _tick_inputs(exp, k)
        a, b = refused.step(t, q, v, p, a_dot, t), clean.step(t, q, v, p, a_dot, t)
        for field in ("u", "u_dot", "tau", "x", "p"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (k, field)


def test_a_nan_encoder_refused_under_lag_does_not_fail_a_later_tick():
    """The issue's case: NaN q at tick 10 with a kinematic lag of 4 ticks. Its encoders
    stayed in the history, and tick 14 (whose kinematic loop runs at tick 10's time) failed."""
    exp = paper()
    runner = exp.runner()
    ctrl = DigitalController(runner, runner.initial_state()[6:], 8, 1000.0, lag=0.004)
    for k in range(16):
        t, q, v, p, a_dot = _tick_inputs(exp, k)
        if k == 10:
            with pytest.raises(TickError, match="q is not finite"):
                ctrl.step(t, np.full(3, np.nan), v, p, a_dot)
        cmd = ctrl.step(t, q, v, p, a_dot)
        assert np.all(np.isfinite(cmd.tau)), k
    assert ctrl.ticks == 16


def test_a_refused_tick_leaves_the_area_filter_as_it_was():
    exp = paper(frame_rate=1000.0, area_rate="filtered", area_rate_filter=0.02)
    refused, clean = DigitalController.from_experiment(exp), DigitalController.from_experiment(exp)
    t, q, v, p, _ = _tick_inputs(exp, 0)
    for ctrl in (refused, clean):
        ctrl.step(t, q, v, p)
    t, q, v, p, _ = _tick_inputs(exp, 1)
    with pytest.raises(TickError, match="q is not finite"):
        refused.step(t, np.array([np.nan, 0.0, 0.0]), v, p + np.array([0.0, 0.0, 50.0]))
    assert refused.step(t, q, v, p).a_dot == clean.step(t, q, v, p).a_dot


def test_image_points_are_checked_against_their_own_size():
    data, label = load_yaml("ur5_eye_in_hand_points.yaml")
    data = copy.deepcopy(data)
    data["simulation"] = {"duration": 0.1, "integrator": "rk4", "dt": 1e-3,
                          "controller_rate": 1000.0}  # fmt: skip
    exp = experiment_from_dict(data, label)
    ctrl = DigitalController.from_experiment(exp)
    n_p = exp.runner().sensor.size
    with pytest.raises(TickError, match=rf"p must be {n_p} numbers, got shape \(3,\)"):
        ctrl.step(0.0, exp.q0, exp.v0, np.zeros(3))
