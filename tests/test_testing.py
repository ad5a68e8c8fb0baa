"""vservo.testing.check_controller: built-ins pass, broken controllers are named and rejected."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

from vservo.controllers import (
    DynamicController,
    IndirectAdaptiveIBVS,
    KinematicController,
    PointIBVS,
    SlotineLiAdaptive,
    StateBlock,
    VelocityReference,
)
from vservo.controllers.base import FeatureInput, rate_along_known_rates
from vservo.controllers.gains import as_spd_matrix
from vservo.model.robot import Robot
from vservo.testing import check_controller, documented_options

PAPER_KIN = dict(
    parameterization={"type": "paper_3r", "placement": "above"},
    a_perp0=[-5.67, -4.35, 9.82, 7.53],
    a_z0=[0.027, 0.021],
    p_xyo0=[210.0, 0.0],
    gamma_perp=[0.6, 0.6, 0.2, 0.2],
    gamma_z=[3e-6, 6e-6],
    bounds_perp=[2.0, 28.28],
    bounds_z=[0.03, 0.13],
)
PAPER_DYN = dict(regressor="paper_3r", a_d0=[0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136])
DYNAMIC_CHECKS = [
    "loop",
    "init_stores_params",
    "params_roundtrip",
    "configure",
    "state_spec",
    "dimensions",
    "finite",
    "purity",
    "yaml_roundtrip",
    "true_state",
]
ALL_CHECKS = [*DYNAMIC_CHECKS[:8], "u_dot", *DYNAMIC_CHECKS[8:]]  # kinematic loops
# the indirect loop's documented option values whose u̇ is exact (area_rate: model follows the
# modelled area rate, not the measured one, so it is not: check_controller flags it)
INDIRECT_OPTIONS = {"projection": ["gamma"], "az_law": ["printed"]}


class GoodKinematic(KinematicController):
    """u = −k J⁺-free toy: u = −k q, with a first-order filter state on the area."""

    def __init__(self, k=1.0, tau=0.1) -> None:
        self.k = k
        self.tau = tau

    def configure(self, ctx) -> None:
        self.k_ = np.asarray(self.k, float)
        self.n_ = ctx.n

    def state_blocks(self):
        return [StateBlock("a_filt", [100.0])]

    def compute(self, t, x, inp):
        u = -self.k_ * inp.q
        x_dot = np.array([(inp.a - x[0]) / self.tau])
        return VelocityReference(u, -self.k_ * inp.v), x_dot, {"a_filt_error": inp.a - x[0]}


class Counter(GoodKinematic):
    """Impure: its output depends on how often it was called."""

    def configure(self, ctx) -> None:
        super().configure(ctx)
        self.calls_ = 0

    def compute(self, t, x, inp):
        self.calls_ += 1
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(u * (1 + 1e-3 * self.calls_), u_dot), x_dot, diag


class Mutator(GoodKinematic):
    """Impure: writes into its state argument."""

    def compute(self, t, x, inp):
        x[0] = inp.a
        return super().compute(t, x, inp)


class SneakyMutator(GoodKinematic):
    """Impure: lifts the read-only flag of its input and writes into it."""

    def compute(self, t, x, inp):
        inp.q.setflags(write=True)
        inp.q[0] += 1.0
        return super().compute(t, x, inp)


class WrongShape(GoodKinematic):
    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(u[:2], u_dot), x_dot, diag


class NonFinite(GoodKinematic):
    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(u, np.full_like(u_dot, np.nan)), x_dot, diag


class DuplicateBlocks(GoodKinematic):
    def state_blocks(self):
        return [StateBlock("f", [1.0]), StateBlock("f", [2.0])]

    def compute(self, t, x, inp):
        (u, u_dot), _, diag = super().compute(t, x[:1], inp)
        return VelocityReference(u, u_dot), np.zeros(2), diag


class ReservedBlock(GoodKinematic):
    def state_blocks(self):
        return [StateBlock("u", [1.0])]


class DerivedInInit(GoodKinematic):
    def __init__(self, k=1.0, tau=0.1) -> None:
        super().__init__(k, tau)
        self.k_ = float(k)


class ConvertsInInit(GoodKinematic):
    def __init__(self, k=1.0, tau=0.1) -> None:
        self.k = np.asarray(k, float)
        self.tau = tau


class ClashingDiagnostic(GoodKinematic):
    def compute(self, t, x, inp):
        cmd, x_dot, _ = super().compute(t, x, inp)
        return cmd, x_dot, {"e_xy": 0.0}


class GoodDynamic(DynamicController):
    """τ = −K_D (θ̇ − u), stateless."""

    def __init__(self, K_D=2.0) -> None:
        self.K_D = K_D

    def configure(self, ctx) -> None:
        self.K_D_ = as_spd_matrix(self.K_D, ctx.n, "K_D")

    def state_blocks(self):
        return []

    def compute(self, t, x, inp):
        return -self.K_D_ @ (inp.v - inp.u), np.zeros(0), {}


class TimeDependentState(GoodDynamic):
    """Impure: configure draws a random state initial value (not reproducible)."""

    def configure(self, ctx) -> None:
        super().configure(ctx)
        self.x0_ = np.random.default_rng().standard_normal(1)

    def state_blocks(self):
        return [StateBlock("w", self.x0_)]

    def compute(self, t, x, inp):
        return -self.K_D_ @ (inp.v - inp.u), np.zeros(1), {}


def test_builtins_pass():
    passed = check_controller(IndirectAdaptiveIBVS, params=PAPER_KIN, options=INDIRECT_OPTIONS)
    assert passed == [*ALL_CHECKS, "options"]
    assert check_controller(SlotineLiAdaptive, params=PAPER_DYN) == DYNAMIC_CHECKS


def test_instances_and_user_classes_pass_and_are_not_modified():
    ctrl = IndirectAdaptiveIBVS(**PAPER_KIN)
    assert check_controller(ctrl, options=INDIRECT_OPTIONS) == [*ALL_CHECKS, "options"]
    assert not hasattr(ctrl, "regressor_")  # the checker works on a clone
    assert check_controller(GoodKinematic, params={"k": 2.0}) == ALL_CHECKS
    assert check_controller(GoodDynamic(K_D=[1.0, 2.0, 3.0])) == DYNAMIC_CHECKS


def test_other_robot():
    ur5 = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])
    ctrl = IndirectAdaptiveIBVS(a_perp0=[58.0, 0, 0, 0, -58.0, 0], a_z0=[0, 0, -0.1])
    assert check_controller(ctrl, robot=ur5, options={}) == ALL_CHECKS


@pytest.mark.parametrize(
    ("bad", "check", "match"),
    [
        (Counter, "purity", "hidden state"),
        (Mutator, "purity", "writes into its inputs"),
        (WrongShape, "dimensions", r"u must be an ndarray of shape \(3,\)"),
        (NonFinite, "finite", "u_dot is not finite"),
        (DuplicateBlocks, "state_spec", r"duplicate state block names \['f'\]"),
        (ReservedBlock, "state_spec", "reserved"),
        (DerivedInInit, "init_stores_params", r"derived attributes \['k_'\]"),
        (ConvertsInInit, "init_stores_params", "unchanged"),
        (ClashingDiagnostic, "dimensions", "clash"),
        (TimeDependentState, "configure", "second time"),
    ],
)
def test_broken_controllers_are_rejected_with_the_check_named(bad, check, match):
    with pytest.raises(AssertionError, match=rf"check_controller\[{check}\]: .*{match}"):
        check_controller(bad, params={"k": 1.0} if issubclass(bad, GoodKinematic) else {})


def test_sneaky_mutation_of_read_only_inputs_is_caught():
    with pytest.raises(AssertionError, match=r"check_controller\[purity\]"):
        check_controller(SneakyMutator)


def test_non_yaml_params_are_rejected():
    ctrl = GoodKinematic(k=np.array([2.0, 1.0, 1.0]), tau=0.1)
    with pytest.raises(AssertionError, match=r"check_controller\[yaml_roundtrip\]"):
        check_controller(ctrl)


class ScaledIndirect(IndirectAdaptiveIBVS):
    """A plugin subclass: one parameter of its own, the rest forwarded with ``**kwargs``."""

    def __init__(self, scale=1.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.scale = scale

    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(self.scale * u, self.scale * u_dot), x_dot, diag


class IssueSignature(IndirectAdaptiveIBVS):
    """The signature of the report: the prior named, one parameter added, the rest forwarded."""

    def __init__(self, a_perp0, a_z0, u_max=1.0, **kwargs) -> None:
        super().__init__(a_perp0, a_z0, **kwargs)
        self.u_max = u_max


def test_a_subclass_that_forwards_kwargs_passes():
    # was check_controller[configure]: a_perp0: expected 6 numbers, got shape (4,) (the clone
    # lost parameterization)
    passed = check_controller(IssueSignature, params={**PAPER_KIN, "u_max": 2.0}, options={})
    assert passed == ALL_CHECKS
    passed = check_controller(ScaledIndirect, params={**PAPER_KIN, "scale": 0.5}, options={})
    assert passed == ALL_CHECKS
    assert check_controller(ScaledIndirect(**PAPER_KIN, scale=0.5), options={}) == ALL_CHECKS


def test_a_forwarded_required_parameter_is_named_when_missing():
    params = {k: v for k, v in PAPER_KIN.items() if k != "a_z0"}
    with pytest.raises(AssertionError, match=r"needs parameters \['a_z0'\]"):
        check_controller(ScaledIndirect, params=params)


def test_missing_required_params_is_a_clear_error():
    with pytest.raises(AssertionError, match=r"needs parameters \['a_perp0', 'a_z0'\]"):
        check_controller(IndirectAdaptiveIBVS)


def test_unknown_param_override_is_rejected():
    with pytest.raises(ValueError, match="unknown parameter"):
        check_controller(GoodKinematic(), params={"gain": 1.0})


class HalfRate(IndirectAdaptiveIBVS):
    """The likeliest plugin bug: a hand-derived u̇ that is wrong (here by a factor 2)."""

    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(u, 0.5 * u_dot), x_dot, diag


def test_a_wrong_u_dot_is_caught():
    with pytest.raises(AssertionError, match=r"check_controller\[u_dot\]: HalfRate"):
        check_controller(HalfRate, params=PAPER_KIN)


class ByDifference(GoodKinematic):
    """A plugin with no closed-form u̇: u = −k (q − q_a) with q_a driven by the area filter."""

    def _u(self, t, x, inp):
        return -self.k_ * (inp.q - 1e-3 * x[0]) + np.sin(t) * inp.p_d[0] * 1e-3

    def compute(self, t, x, inp):
        x_dot = np.array([(inp.a - x[0]) / self.tau])
        u_dot = rate_along_known_rates(self._u, t, x, inp, x_dot)
        return VelocityReference(self._u(t, x, inp), u_dot), x_dot, {}


def test_u_dot_by_difference_passes_the_check():
    assert check_controller(ByDifference, params={"k": 2.0}) == ALL_CHECKS


def test_a_loop_that_declares_an_approximate_u_dot_skips_that_check():
    from vservo.controllers import CalibratedIBVS

    belief = dict(focal=[581.816, 581.816], rotation=[["x", 180.0]], beta=0.1,
                  position=[0.0, 0.0, 1.0])  # fmt: skip
    assert "u_dot" not in check_controller(CalibratedIBVS, params=belief)


class Saturated(IndirectAdaptiveIBVS):
    """``u`` clipped to ``±u_max`` [rad/s]; ``u̇`` is 0 where a component is clipped and
    ``rate`` × the loop's inside (1: right)."""

    rate = 1.0

    def __init__(self, u_max=1.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.u_max = u_max

    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        inside = np.abs(u) < self.u_max
        u_sat = np.clip(u, -self.u_max, self.u_max)
        return VelocityReference(u_sat, np.where(inside, self.rate * u_dot, 0.0)), x_dot, diag


class HalfRateSaturated(Saturated):
    rate = 0.5


def test_a_saturation_active_at_every_sample_does_not_hide_a_wrong_u_dot():
    # at the random states |u| ≈ 3 rad/s: a 0.5 rad/s saturation holds every component
    with pytest.raises(
        AssertionError, match=r"check_controller\[u_dot\]: HalfRateSaturated: u\[0, 1, 2\] does "
        "not change along the known rates at any of the 6 samples"
    ):  # fmt: skip
        check_controller(HalfRateSaturated, params={**PAPER_KIN, "u_max": 0.5}, options={})


def test_near_the_experiments_operating_point_a_saturated_u_dot_is_checked():
    from vservo.experiments.experiment import load_experiment

    exp = load_experiment("paper_3r.yaml")
    params = {**exp.kinematic.get_params(), "u_max": 2.5}  # |u| <= 2.4 rad/s there, 3 at random
    passed = check_controller(Saturated, params=params, experiment=exp, options=INDIRECT_OPTIONS)
    assert passed == [*ALL_CHECKS, "options"]
    with pytest.raises(AssertionError, match=r"check_controller\[u_dot\]: HalfRateSaturated\.com"):
        check_controller(HalfRateSaturated, params=params, experiment="paper_3r.yaml", options={})


class RatedPointIBVS(PointIBVS):
    """Point IBVS whose u̇ is doubled for one documented option value.

    Parameters
    ----------
    rate_error : {"none", "doubled"}
        A u̇ model right (``none``) or wrong.
    """

    def __init__(self, rate_error="none", **kwargs) -> None:
        super().__init__(**kwargs)
        self.rate_error = rate_error

    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        factor = 2.0 if self.rate_error == "doubled" else 1.0
        return VelocityReference(u, factor * u_dot), x_dot, diag


def test_documented_option_values_are_read_from_the_numpy_docstrings():
    assert documented_options(RatedPointIBVS) == {
        "rate_error": ["none", "doubled"],
        "interaction": ["current", "desired", "mean"],  # from PointIBVS
    }
    assert documented_options(GoodKinematic) == {}


def test_every_documented_option_value_is_checked():
    sweep = {"rate_error": ["none", "doubled"]}
    with pytest.raises(
        AssertionError, match=r"check_controller\[u_dot_model\]: RatedPointIBVS.*"
        r"\[with rate_error='doubled'\]$"
    ):  # fmt: skip
        check_controller(RatedPointIBVS, options=sweep)
    passed = check_controller(RatedPointIBVS, options={"rate_error": ["none"]})
    assert passed == [*ALL_CHECKS[:8], "u_dot_model", *ALL_CHECKS[9:]]  # an approximate u̇
    # an exact-u̇ loop: a wrong u̇ at a documented value only
    with pytest.raises(AssertionError, match=r"check_controller\[u_dot\].*\[with mode='sloppy'\]"):
        check_controller(Moded, params={"k": 1.0})
    assert check_controller(Moded, params={"k": 1.0}, options={"mode": ["exact"]}) == ALL_CHECKS


class Moded(GoodKinematic):
    """GoodKinematic with an option.

    Parameters
    ----------
    mode : {"exact", "sloppy"}
        ``sloppy`` returns 0.9 × the right u̇.
    """

    def __init__(self, k=1.0, tau=0.1, mode="exact") -> None:
        super().__init__(k, tau)
        self.mode = mode

    def compute(self, t, x, inp):
        (u, u_dot), x_dot, diag = super().compute(t, x, inp)
        return VelocityReference(u, u_dot * (0.9 if self.mode == "sloppy" else 1.0)), x_dot, diag


def test_a_loop_of_a_plugin_feature_kind_gets_inputs_of_its_kind():
    from feature_plugins import JacobianIBVS, NormalizedPoints

    class Recording(JacobianIBVS):
        seen: ClassVar[list] = []

        def compute(self, t, x, inp):
            self.seen.append(inp)
            return super().compute(t, x, inp)

    passed = check_controller(Recording, features=NormalizedPoints)
    assert passed[:8] == ALL_CHECKS[:8] and passed[-2:] == ["yaml_roundtrip", "true_state"]
    assert all(isinstance(inp, FeatureInput) and inp.s.size == 8 for inp in Recording.seen)
    assert max(np.abs(inp.s).max() for inp in Recording.seen) < 1.0  # normalized, not pixels
    with pytest.raises(
        AssertionError, match=r"check_controller\[configure\]: JacobianIBVS consumes "
        "'normalized_points' features, which no registered feature model gives: pass features="
    ):  # fmt: skip
        check_controller(JacobianIBVS)


def test_an_experiment_gives_the_robot_and_the_inputs_of_both_loops():
    passed = check_controller(SlotineLiAdaptive, params=PAPER_DYN, experiment="paper_3r.yaml")
    assert passed == DYNAMIC_CHECKS
    with pytest.raises(TypeError, match="robot or experiment, not both"):
        check_controller(GoodDynamic, robot=Robot.load("paper_3r"), experiment="paper_3r.yaml")
    with pytest.raises(AssertionError, match=r"check_controller\[configure\]: PointIBVS consumes "
                       "'points' features; the experiment 'paper_3r' gives 'sphere'"):  # fmt: skip
        check_controller(PointIBVS, experiment="paper_3r.yaml")
