"""Extending vservo: a user-defined dynamic loop, registered, checked and run from YAML.

The controller is PD + gravity compensation with integral action on the velocity error,

    τ = ĝ(θ) − K_D σ − K_I ξ,     ξ̇ = σ = θ̇ − u,

where ξ (rad) is the controller's only continuous state. The integral removes a constant
torque error (e.g. a wrong payload in ĝ) that plain PD + gravity leaves as a steady σ. With
``V = ½ σᵀMσ + ½ ξᵀK_I ξ`` along the plant, ``V̇ = −σᵀK_Dσ − σᵀ(M u̇ + C u)``: as for
PD + gravity, the cascade sees a bounded disturbance that shrinks as K_D grows.

The three steps every plugin takes:

1. subclass :class:`vservo.DynamicController` (or ``KinematicController``): ``__init__`` only
   stores parameters, ``configure`` validates them against the nominal robot, ``state_blocks``
   declares the state, ``compute`` is a pure function of ``(t, x, inputs)``;
2. ``vservo.register("name", Class)`` so that ``type: name`` works in YAML;
3. ``vservo.testing.check_controller(Class, params=...)`` before running it.

Run it::

    python examples/custom_controller.py                 # 10 s, examples/custom_controller.yaml
    python examples/custom_controller.py --duration 3    # shorter
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import vservo
from vservo import ControllerContext, DynamicController, DynamicInput, StateBlock
from vservo.controllers.gains import as_spd_matrix
from vservo.testing import check_controller

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "custom_controller.yaml"


class IntegralPDGravity(DynamicController):
    """PD + gravity with integral action on σ: ``τ = g(θ) − K_D σ − K_I ∫σ dt``.

    Parameters
    ----------
    K_D : gain (n×n)
        Damping on σ = θ̇ − u [N·m·s/rad] (a scalar, a diagonal or a matrix).
    K_I : gain (n×n)
        Integral gain on ξ = ∫σ dt [N·m/rad].
    """

    def __init__(self, K_D=5.0, K_I=1.0) -> None:
        # only store the parameters (get_params / set_params / clone rely on it)
        self.K_D = K_D
        self.K_I = K_I

    def configure(self, ctx: ControllerContext) -> None:
        # validate against the nominal robot; derived attributes end with "_"
        self.K_D_ = as_spd_matrix(self.K_D, ctx.n, "K_D")
        self.K_I_ = as_spd_matrix(self.K_I, ctx.n, "K_I")
        self.model_ = ctx.robot.model
        self.data_ = ctx.robot.new_data()  # a scratch workspace: no state is kept in it
        self.n_ = ctx.n

    def state_blocks(self) -> list[StateBlock]:
        # the runner owns the state; the block name is recorded as a signal
        return [StateBlock("sigma_integral", np.zeros(self.n_))]

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        gravity = pin.computeGeneralizedGravity(self.model_, self.data_, inp.q)
        tau = gravity - self.K_D_ @ sigma - self.K_I_ @ x
        return tau, sigma.copy(), {"sigma": sigma}


vservo.register("pd_gravity_integral", IntegralPDGravity)


def main(argv: list[str] | None = None) -> vservo.Result:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(CONFIG), help="experiment YAML")
    parser.add_argument("--duration", type=float, help="override simulation.duration [s]")
    args = parser.parse_args(argv)

    passed = check_controller(IntegralPDGravity, params={"K_D": [5.0, 5.0, 0.5], "K_I": 1.0})
    print(f"check_controller: {len(passed)} checks passed ({', '.join(passed)})")

    exp = vservo.load_experiment(args.config)  # dynamic_loop.type: pd_gravity_integral
    if args.duration is not None:
        exp.duration = args.duration
    result = exp.run()
    s = result.summary
    print(f"{exp.name}: {type(exp.dynamic).__name__}, {s['t_end']:g} s simulated")
    print(f"  RMS |e_xy| over the last {s['window']:g} s: {s['rms_exy_window']:.3f} px")
    print(f"  RMS |e_a|  over the last {s['window']:g} s: {s['rms_ea_window']:.3f} px²")
    print(f"  final |sigma_integral|: {np.linalg.norm(result['sigma_integral'][-1]):.4f} rad")
    print(f"  stopped early: {s['stop_reason'] or 'no'}")
    return result


if __name__ == "__main__":
    main()
