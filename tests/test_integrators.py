"""Tests of vservo.simulation.integrators: convergence order, error control, sampling, stopping,
errors."""

from __future__ import annotations

import itertools
import os
import shutil

import numpy as np
import pytest
import scipy.linalg

from vservo.controllers.base import StopSimulation
from vservo.simulation import integrators
from vservo.simulation.integrators import (
    RK4,
    EmbeddedRK,
    IntegrationStats,
    Integrator,
    _hermite,
    make_integrator,
)

# ẋ = A x: a damped oscillator (1 Hz, damping ratio 0.1), x = [position, velocity].
OMEGA = 2.0 * np.pi
ZETA = 0.1
A = np.array([[0.0, 1.0], [-(OMEGA**2), -2.0 * ZETA * OMEGA]])
X0 = np.array([1.0, 0.0])
T_END = 3.0
METHODS = ("dopri5", "bs23")

needs_c = pytest.mark.skipif(integrators.kernels is None, reason="the C extension is not built")


def linear(t: float, x: np.ndarray) -> np.ndarray:
    return A @ x


def exact(t: float) -> np.ndarray:
    return scipy.linalg.expm(A * t) @ X0


class Recorder:
    """Collects samples and accepted steps of one integration."""

    def __init__(self) -> None:
        self.samples: list[tuple[float, np.ndarray]] = []
        self.steps: list[tuple[float, np.ndarray]] = []
        self.stats = IntegrationStats()

    def on_sample(self, t: float, x: np.ndarray) -> None:
        self.samples.append((t, np.array(x, copy=True)))

    def on_step(self, t: float, x: np.ndarray) -> None:
        self.steps.append((t, np.array(x, copy=True)))

    @property
    def times(self) -> np.ndarray:
        return np.array([t for t, _ in self.samples])

    @property
    def states(self) -> np.ndarray:
        return np.array([x for _, x in self.samples])

    def max_error(self) -> float:
        return max(float(np.max(np.abs(x - exact(t)))) for t, x in self.samples)


def integrate(
    integrator: Integrator, sample_times, f=linear, t_end: float = T_END, on_step=None
) -> Recorder:
    rec = Recorder()
    integrator.integrate(
        f,
        0.0,
        X0.copy(),
        t_end,
        np.asarray(sample_times, float),
        rec.on_sample,
        on_step or rec.on_step,
        rec.stats,
    )
    return rec


def end_error(integrator: Integrator) -> tuple[float, int]:
    rec = integrate(integrator, [T_END])
    assert len(rec.samples) == 1
    return float(np.max(np.abs(rec.samples[0][1] - exact(T_END)))), rec.stats.evaluations


@pytest.mark.skipif(
    os.environ.get("VSERVO_KERNELS", "1") == "0"
    or not any(shutil.which(cc) for cc in ("cc", "gcc", "clang")),
    reason="no C compiler here, or the kernels are switched off",
)
def test_the_compiled_loop_is_there_where_a_compiler_is() -> None:
    """The compiled-loop tests below skip only on an install without a C compiler (or with
    VSERVO_KERNELS=0): where one exists, the extension must have been built."""
    assert integrators.kernels is not None, "a C compiler is on PATH but vservo._kernels is missing"


@pytest.fixture(params=[pytest.param("compiled", marks=needs_c), "reference"])
def loop(request, monkeypatch) -> str:
    """Run an EmbeddedRK test with its compiled accepted-step loop and with the Python one."""
    if request.param == "reference":
        monkeypatch.setattr(integrators, "kernels", None)
    return request.param


# ------------------------------------------------------------------------------- RK4
def test_rk4_is_fourth_order() -> None:
    errors = [end_error(RK4(dt))[0] for dt in (0.02, 0.01, 0.005)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    for ratio in ratios:
        assert ratio == pytest.approx(16.0, rel=0.1), (errors, ratios)
    orders = np.log2(ratios)
    assert np.all(np.abs(orders - 4.0) < 0.1)


def test_rk4_evaluations_and_steps_counted() -> None:
    rec = integrate(RK4(0.01), [T_END])
    assert rec.stats.steps == 300
    assert rec.stats.evaluations == 1 + 4 * 300
    assert rec.stats.rejected == 0
    step_times = np.array([t for t, _ in rec.steps])
    np.testing.assert_allclose(step_times, 0.01 * np.arange(1, 301), rtol=0, atol=1e-12)
    assert step_times[-1] == T_END  # the last step lands exactly on t_end


def test_rk4_dt_not_dividing_the_span_is_adjusted() -> None:
    rec = integrate(RK4(0.07), [T_END])  # 3 / 0.07 = 42.86 -> 43 equal steps
    assert rec.stats.steps == round(T_END / 0.07)
    assert rec.steps[-1][0] == T_END
    assert rec.samples[-1][0] == T_END


@pytest.mark.parametrize("dt", [0.01, 0.013])
def test_rk4_samples_at_exactly_the_requested_times(dt: float) -> None:
    sample_times = np.arange(301) * 0.01  # record_dt = 10 ms, like the runner
    rec = integrate(RK4(dt), sample_times)
    assert len(rec.samples) == len(sample_times)
    np.testing.assert_array_equal(rec.times, sample_times)  # exact floats, not step times
    np.testing.assert_array_equal(rec.samples[0][1], X0)  # t0 sample is x0 itself
    assert rec.max_error() < 1e-5


def test_rk4_sample_at_step_end_is_the_step_state() -> None:
    rec = integrate(RK4(0.1), np.arange(31) * 0.1)
    steps = dict(rec.steps)
    for t, x in rec.samples[1:]:
        t_step = min(steps, key=lambda s, t=t: abs(s - t))
        assert abs(t_step - t) < 1e-12
        np.testing.assert_allclose(x, steps[t_step], rtol=0, atol=1e-12)


def test_rk4_hermite_interpolation_between_steps_is_fourth_order() -> None:
    # Samples in the middle of every step: pure interpolation error, O(h^4) like Hermite.
    errs = []
    for dt in (0.04, 0.02):
        mids = (np.arange(round(T_END / dt)) + 0.5) * dt
        rec = integrate(RK4(dt), mids)
        np.testing.assert_array_equal(rec.times, mids)
        errs.append(rec.max_error())
    assert errs[1] < 1e-4
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.25), errs


def test_rk4_rejects_bad_dt() -> None:
    for dt in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt must be > 0"):
            RK4(dt)


# ------------------------------------------------------------------------ EmbeddedRK
@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize(
    ("method", "rtol"),
    # bs23 is 3rd order: 1e-8 would need ~30k evaluations, so it stops at 1e-7.
    [("dopri5", 1e-4), ("dopri5", 1e-6), ("dopri5", 1e-8), ("bs23", 1e-4), ("bs23", 1e-7)],
)
def test_embedded_meets_its_tolerance(method: str, rtol: float) -> None:
    integ = EmbeddedRK(method, rtol=rtol, atol=rtol * 1e-2)
    step_times = []
    rec = integrate(
        integ, [T_END], on_step=lambda t, x: step_times.append((t, np.array(x, copy=True)))
    )
    # Global error at every accepted step and at the end, within a small multiple of rtol
    # (|x| <= 1 here, so rtol is also the absolute scale).
    worst = max(float(np.max(np.abs(x - exact(t)))) for t, x in step_times)
    assert worst <= 10.0 * rtol, (method, rtol, worst)
    assert rec.samples[-1][0] == T_END
    assert step_times[-1][0] == T_END
    assert rec.stats.steps == len(step_times)


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize("method", METHODS)
def test_embedded_error_decreases_with_tolerance(method: str) -> None:
    loose, le = end_error(EmbeddedRK(method, rtol=1e-4, atol=1e-6))
    tight, te = end_error(EmbeddedRK(method, rtol=1e-7, atol=1e-9))
    assert tight < loose / 50.0
    assert te > le


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize(("method", "stages"), [("dopri5", 6), ("bs23", 3)])
def test_embedded_fsal_evaluation_count(method: str, stages: int) -> None:
    rec = integrate(EmbeddedRK(method, rtol=1e-6, atol=1e-8), [T_END])
    attempts = rec.stats.steps + rec.stats.rejected
    # 1 initial derivative + 1 for the starting-step rule + (stages - 1 new ones) per attempt
    # (first-same-as-last: the last stage of an accepted step is the next step's first).
    assert rec.stats.evaluations == 2 + stages * attempts


@pytest.mark.usefixtures("loop")
def test_dopri5_needs_far_fewer_evaluations_than_rk4_for_the_same_accuracy() -> None:
    err_a, evals_a = end_error(EmbeddedRK("dopri5", rtol=1e-8, atol=1e-10))
    # The largest RK4 step (halving from 10 ms) that is as accurate.
    dt = 0.01
    while True:
        err_r, evals_r = end_error(RK4(dt))
        if err_r <= err_a:
            break
        dt /= 2.0
        assert dt > 1e-5, "RK4 never reached the adaptive accuracy"
    assert evals_a * 2.5 < evals_r, (err_a, evals_a, dt, err_r, evals_r)


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize(("method", "rtol"), [("dopri5", 1e-6), ("bs23", 1e-5)])
def test_embedded_interpolates_between_steps(method: str, rtol: float) -> None:
    integ = EmbeddedRK(method, rtol=rtol, atol=rtol * 1e-2)
    coarse = integrate(integ, [T_END])
    dense_times = np.linspace(0.0, T_END, 3001)
    dense = integrate(integ, dense_times)
    # Recording never shortens a step: same steps with or without dense output.
    assert dense.stats.steps == coarse.stats.steps
    assert [t for t, _ in dense.steps] == [t for t, _ in coarse.steps]
    # Far more samples than steps, so most are interpolated, at exactly the requested times.
    assert len(dense_times) > 5 * dense.stats.steps
    np.testing.assert_array_equal(dense.times, dense_times)
    # Interpolation error is that of a cubic Hermite on the same steps with exact data.
    grid = [(0.0, X0), *dense.steps]
    hermite_err = 0.0
    for (t0, _), (t1, _) in itertools.pairwise(grid):
        e0, e1 = exact(t0), exact(t1)
        for s in (0.25, 0.5, 0.75):
            t = t0 + s * (t1 - t0)
            h = _hermite(t0, e0, A @ e0, t1, e1, A @ e1, t)
            hermite_err = max(hermite_err, float(np.max(np.abs(h - exact(t)))))
    err = dense.max_error()
    assert err <= 1.5 * hermite_err + 10.0 * rtol, (err, hermite_err)
    assert err < 50.0 * rtol
    # Samples that coincide with step ends are the step states.
    step_states = dict(dense.steps)
    for t, x in dense.samples:
        if t in step_states:
            np.testing.assert_array_equal(x, step_states[t])


@pytest.mark.usefixtures("loop")
def test_embedded_honours_h_max() -> None:
    rec = integrate(EmbeddedRK("dopri5", rtol=1e-3, atol=1e-5, h_max=0.01), [T_END])
    times = np.array([0.0] + [t for t, _ in rec.steps])
    assert np.max(np.diff(times)) <= 0.01 * (1 + 1e-12)


@pytest.mark.usefixtures("loop")
def test_embedded_step_size_underflow_stops() -> None:
    # ẋ = x², x(0) = 1 blows up at t = 1: the steps shrink without bound before it.
    integ = EmbeddedRK("dopri5", rtol=1e-8, atol=1e-10, h_min=1e-6)
    with pytest.raises(StopSimulation, match=r"step size underflow \(h = .*\) at t = 1\.0000 s"):
        integrate(integ, [2.0], f=lambda t, x: x * x, t_end=2.0)


# -------------------------------------------------------------------- stop conditions
@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize(
    "integrator",
    [RK4(0.01), EmbeddedRK("dopri5", h_max=0.02), EmbeddedRK("bs23", h_max=0.02)],
    ids=["rk4", "dopri5", "bs23"],
)
def test_on_step_stop_simulation_keeps_earlier_samples(integrator: Integrator) -> None:
    sample_times = np.arange(31) * 0.1
    rec = Recorder()
    accepted = []

    def on_step(t, x):
        if t >= 0.55 - 1e-12:
            raise StopSimulation(f"stop at t = {t:.3f}")
        accepted.append(t)

    with pytest.raises(StopSimulation) as info:
        integrator.integrate(
            linear, 0.0, X0.copy(), T_END, sample_times, rec.on_sample, on_step, rec.stats
        )
    assert info.value.reason.startswith("stop at t = 0.5")
    # Every sample up to the last accepted step was delivered, none after the stop.
    last = accepted[-1]
    expected = sample_times[sample_times <= last + 1e-12]
    np.testing.assert_array_equal(rec.times, expected)
    assert len(rec.samples) >= 6  # 0.0 ... 0.5
    for t, x in rec.samples:
        np.testing.assert_allclose(x, exact(t), atol=1e-4)


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_embedded_non_finite_derivative_stops_with_a_reason(method: str, bad: float) -> None:
    def f(t, x):
        return A @ x if t < 0.3 else np.array([bad, 0.0])

    rec = Recorder()
    with pytest.raises(StopSimulation) as info, np.errstate(invalid="ignore"):
        EmbeddedRK(method, h_max=0.05).integrate(
            f, 0.0, X0.copy(), T_END, np.arange(31) * 0.1, rec.on_sample, rec.on_step, rec.stats
        )
    assert "non-finite derivative" in info.value.reason
    assert "t = 0.2" in info.value.reason or "t = 0.3" in info.value.reason
    # The samples before the failure are there and finite.
    assert len(rec.samples) >= 3
    assert np.all(np.isfinite(rec.states))


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize("method", METHODS)
def test_embedded_non_finite_initial_derivative_stops(method: str) -> None:
    with pytest.raises(StopSimulation, match=r"non-finite derivative at t = 0\.0000 s"):
        integrate(EmbeddedRK(method), [T_END], f=lambda t, x: np.full(2, np.nan))


def _both_loops(monkeypatch, run):
    """``run()`` with the compiled accepted-step loop, then with the Python reference."""
    compiled = run()
    with monkeypatch.context() as m:
        m.setattr(integrators, "kernels", None)
        reference = run()
    return compiled, reference


@needs_c
@pytest.mark.parametrize("method", METHODS)
def test_compiled_loop_takes_the_reference_steps(method: str, monkeypatch) -> None:
    integ = EmbeddedRK(method, rtol=1e-6, atol=1e-8)
    times = np.linspace(0.0, T_END, 301)
    compiled, reference = _both_loops(monkeypatch, lambda: integrate(integ, times))
    assert compiled.stats == reference.stats
    assert [t for t, _ in compiled.steps] == pytest.approx([t for t, _ in reference.steps])
    np.testing.assert_allclose(compiled.states, reference.states, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(compiled.times, times)


@needs_c
def test_compiled_loop_agrees_on_the_paper_scenario(monkeypatch) -> None:
    from vservo.experiments.experiment import load_experiment

    exp = load_experiment("paper_3r.yaml")
    exp.duration = 2.0
    compiled, reference = _both_loops(monkeypatch, lambda: exp.run())
    for key in ("steps", "rejected_steps", "rhs_evaluations"):
        assert compiled.summary[key] == reference.summary[key], key
    for name in ("q", "v", "a_perp", "a_z", "a_d", "tau"):
        np.testing.assert_allclose(
            compiled.signals[name], reference.signals[name], rtol=1e-9, atol=1e-9, err_msg=name
        )


@needs_c
def test_compiled_loop_keeps_its_counts_when_a_callback_stops_it() -> None:
    rec = Recorder()

    def on_step(t, x):
        if t > 1.0:
            raise StopSimulation("enough")

    with pytest.raises(StopSimulation, match="enough"):
        EmbeddedRK(h_max=0.05).integrate(
            linear, 0.0, X0.copy(), T_END, np.array([T_END]), rec.on_sample, on_step, rec.stats
        )
    assert rec.stats.steps >= 20
    assert rec.stats.evaluations == 2 + 6 * (rec.stats.steps + rec.stats.rejected)


@pytest.mark.usefixtures("loop")
def test_embedded_accepts_a_derivative_that_is_not_a_float64_array() -> None:
    as_list = integrate(EmbeddedRK(), [T_END], f=lambda t, x: list(A @ x))
    as_array = integrate(EmbeddedRK(), [T_END])
    np.testing.assert_allclose(as_list.states, as_array.states, rtol=0, atol=1e-14)


@needs_c
def test_compiled_loop_refuses_a_derivative_of_the_wrong_size() -> None:
    with pytest.raises(ValueError, match="wrong size"):
        integrate(EmbeddedRK(), [T_END], f=lambda t, x: A @ x if t < 0.1 else np.zeros(3))


# ------------------------------------------------------------------------ factory
def test_make_integrator_builds_both() -> None:
    rk4 = make_integrator("rk4", dt=2e-3)
    assert isinstance(rk4, RK4) and rk4.dt == 2e-3
    assert rk4.describe() == "rk4 (dt = 2 ms)"
    emb = make_integrator("adaptive", method="bs23", rtol=1e-5, atol=1e-7)
    assert isinstance(emb, EmbeddedRK)
    assert (emb.method, emb.rtol, emb.atol) == ("bs23", 1e-5, 1e-7)
    assert "bs23" in emb.describe()
    assert make_integrator("adaptive").method == "dopri5"


def test_make_integrator_unknown_name() -> None:
    with pytest.raises(ValueError, match=r"unknown integrator 'euler'\. Valid: adaptive, rk4"):
        make_integrator("euler")


@pytest.mark.parametrize("dt", [0.0, -0.01])
def test_make_integrator_bad_dt(dt: float) -> None:
    with pytest.raises(ValueError, match="dt must be > 0"):
        make_integrator("rk4", dt=dt)


@pytest.mark.parametrize("name", ["rtol", "atol"])
@pytest.mark.parametrize("value", [0.0, -1e-6, float("nan")])
def test_make_integrator_bad_tolerance(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"{name} must be > 0"):
        make_integrator("adaptive", **{name: value})


def test_make_integrator_unknown_method() -> None:
    with pytest.raises(ValueError, match=r"unknown method 'rk45'; valid: dopri5, bs23"):
        make_integrator("adaptive", method="rk45")


def test_make_integrator_unknown_option_is_named() -> None:
    with pytest.raises(
        ValueError, match=r"unknown option 'rtol' for integrator 'rk4'\. Valid options: dt"
    ):
        make_integrator("rk4", dt=1e-3, rtol=1e-6)


class HalvedRK4(RK4):
    """A plugin integrator: RK4 at half the ``dt`` it is given (named in YAML by module:Class)."""

    def __init__(self, dt: float = 4e-3) -> None:
        super().__init__(dt / 2.0)


def _paper_with(**simulation):
    from vservo import ExperimentSpec

    spec = ExperimentSpec.load("paper_3r.yaml").set("simulation.duration", 0.2)
    sim = {
        k: v for k, v in spec.simulation.to_dict().items() if k not in ("method", "rtol", "atol")
    }
    return spec.set("simulation", {**sim, **simulation})


def test_a_plugin_integrator_named_in_yaml_runs_the_experiment():
    plugin = _paper_with(integrator={"type": "test_integrators:HalvedRK4", "dt": 0.004}).build()
    assert type(plugin.integrator) is HalvedRK4
    plain = _paper_with(integrator="rk4", dt=0.002).build()
    a, b = plugin.run(), plain.run()
    for key in ("q", "p_v", "a_perp"):
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize(
    ("simulation", "message"),
    [
        (
            {"integrator": {"type": "test_integrators:HalvedRK4", "step": 1}},
            "unknown option 'step'",
        ),
        ({"integrator": "rk5"}, r"'rk5'\. Did you mean 'rk4'\? Valid: adaptive, rk4"),
        (
            {"integrator": {"type": "test_integrators:HalvedRK4"}, "dt": 0.001},
            "simulation.dt: only used with",
        ),
    ],
)
def test_plugin_integrator_errors_name_the_key(simulation, message):
    from vservo.experiments.config import ConfigError

    with pytest.raises(ConfigError, match=message):
        _paper_with(**simulation).build()


@pytest.mark.parametrize("n", [1, 6, 7, 8, 9, 17, 64, 129, 300])
def test_the_starting_step_is_hairers_rule_with_numpys_rms_to_the_bit(n):
    """_initial_step's norms skip np.mean's Python-level cost, not its arithmetic."""
    rng = np.random.default_rng(n)
    integ = EmbeddedRK(rtol=1e-5, atol=1e-8)
    A = rng.normal(size=(n, n))
    x0 = rng.normal(size=n) * 10 ** rng.uniform(-3, 3, n)

    def f(t, x):
        return A @ x

    f0 = f(0.0, x0)
    scale = integ.atol + integ.rtol * np.abs(x0)
    d0, d1 = np.sqrt(np.mean((x0 / scale) ** 2)), np.sqrt(np.mean((f0 / scale) ** 2))
    h = min(1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1, 10.0)
    d2 = np.sqrt(np.mean(((f(h, x0 + h * f0) - f0) / scale) ** 2)) / h
    expected = min(100 * h, (0.01 / max(d1, d2)) ** (1.0 / 5), 10.0)
    assert integ._initial_step(f, 0.0, x0, f0, 10.0, IntegrationStats()) == expected


# -------------------------------------------------------------------- step-size collapse
def stiff(t: float, x: np.ndarray) -> np.ndarray:
    """A slow oscillator beside a mode at −10⁴ 1/s: stability, not accuracy, sets the step
    (≈ 3e-4 s, below COLLAPSE_STEP = 1 ms)."""
    return np.array([x[1], -x[0], x[0] - 1e4 * x[2]])


@pytest.mark.usefixtures("loop")
@pytest.mark.parametrize("method", METHODS)
def test_a_collapsed_step_size_warns_once_with_the_hint(method: str) -> None:
    integ = EmbeddedRK(method)
    integ.stiffness_hint = lambda: "joint 'wrist' is too light for its gain"
    rec = Recorder()

    def on_step(t: float, x: np.ndarray) -> None:
        rec.on_step(t, x)
        if len(rec.steps) >= 3 * integrators.COLLAPSE_BLOCK:
            raise StopSimulation("seen enough")

    with pytest.warns(integrators.StepSizeWarning) as caught, pytest.raises(StopSimulation):
        integ.integrate(
            stiff, 0.0, np.array([1.0, 0.0, 0.0]), 10.0, np.array([10.0]), rec.on_sample,
            on_step, rec.stats,
        )  # fmt: skip
    assert len(caught) == 1  # once per run, though every block of steps is as short
    text = str(caught[0].message)
    assert "collapsed to a mean" in text and "joint 'wrist' is too light" in text


@pytest.mark.usefixtures("loop")
def test_a_run_at_its_natural_pace_does_not_warn(recwarn) -> None:
    rec = integrate(EmbeddedRK("dopri5", rtol=1e-10, atol=1e-12), [T_END])
    assert rec.stats.steps > 0
    assert not [w for w in recwarn if issubclass(w.category, integrators.StepSizeWarning)]
