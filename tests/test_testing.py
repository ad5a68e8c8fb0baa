"""vservo.testing.check_controller: built-ins pass, broken controllers are named and rejected."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers import (
    DynamicController,
    IndirectAdaptiveIBVS,
    KinematicController,
    SlotineLiAdaptive,
    StateBlock,
    VelocityReference,
)
from vservo.controllers.base import rate_along_known_rates
from vservo.controllers.gains import as_spd_matrix
from vservo.model.robot import Robot
from vservo.testing import check_controller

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
    assert check_controller(IndirectAdaptiveIBVS, params=PAPER_KIN) == ALL_CHECKS
    assert check_controller(SlotineLiAdaptive, params=PAPER_DYN) == DYNAMIC_CHECKS


def test_instances_and_user_classes_pass_and_are_not_modified():
    ctrl = IndirectAdaptiveIBVS(**PAPER_KIN)
    assert check_controller(ctrl) == ALL_CHECKS
    assert not hasattr(ctrl, "regressor_")  # the checker works on a clone
    assert check_controller(GoodKinematic, params={"k": 2.0}) == ALL_CHECKS
    assert check_controller(GoodDynamic(K_D=[1.0, 2.0, 3.0])) == DYNAMIC_CHECKS


def test_other_robot():
    ur5 = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])
    ctrl = IndirectAdaptiveIBVS(a_perp0=[58.0, 0, 0, 0, -58.0, 0], a_z0=[0, 0, -0.1])
    assert check_controller(ctrl, robot=ur5) == ALL_CHECKS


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


def test_a_subclass_that_forwards_kwargs_passes():
    assert check_controller(ScaledIndirect, params={**PAPER_KIN, "scale": 0.5}) == ALL_CHECKS
    assert check_controller(ScaledIndirect(**PAPER_KIN, scale=0.5)) == ALL_CHECKS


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
