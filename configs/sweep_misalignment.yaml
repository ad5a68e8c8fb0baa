# The paper's central claim under test: convergence over the camera misalignment.
#
#   vservo sweep sweep_misalignment.yaml --out runs/sweep_misalignment [--workers N]
#
# As in docs/paper-scenario.md "Sensitivity": the prior stays at phi_hat = 120 deg
# (the paper's a_perp0, and the same belief for direct MRAC and calibrated IBVS) and the TRUE
# camera angle is phi = phi_hat - misalignment, with theta1(0) = -phi so that the image at
# t = 0 is the paper's. Each kinematic loop runs in the full cascade (Slotine-Li) and alone
# (an ideal velocity-controlled robot, theta_dot = u); the indirect scheme also with its rank
# safeguard (damped inverse; lambda in px/rad, px/rad, px^2/rad per row).
#
# Resolution: 15 deg steps, a 20 s horizon (window: the last 5 s) to keep the sweep to a minute
# on 2 cores; the paper runs 30 s. The error-controlled integrator, as in the shipped runs: with
# RK4 at 1 ms (the paper's) a diverging run may "run to the end" with absurd values, and whether
# it does changes with the last bits of the arithmetic; the adaptive one stops it on step-size
# underflow, the same way on every machine (verdicts unchanged by the compiled kernels).
name: sweep_misalignment
description: >-
  Convergence region over camera misalignment -180..180 deg (15 deg steps): indirect adaptive
  (with and without the damped safeguard), direct MRAC and calibrated IBVS, cascade and
  kinematic loop alone.
base: paper_3r.yaml
overrides:
  simulation: {duration: 20.0, metrics_window: 5.0, integrator: adaptive}
seed: 2024

parameters:
  misalignment:                    # phi_hat - phi [deg]
    grid: {start: -180.0, stop: 180.0, step: 15.0}
    effect: paper_camera_angle
    prior_angle: 120.0             # phi_hat of the prior (atan2 of the paper's a_perp0)

variants:
  indirect / cascade: {}
  indirect / kinematic loop:
    dynamic_loop: {type: velocity_servo, params: {time_constant: 0.0}}

  # the indirect scheme with its rank safeguard (damped least-squares inverse of J*_hat)
  indirect + damped safeguard / cascade:
    kinematic_loop: &damped
      params: {safeguard: {type: damped, lambda: [20.0, 30.0, 50.0]}}
  indirect + damped safeguard / kinematic loop:
    kinematic_loop: *damped
    dynamic_loop: {type: velocity_servo, params: {time_constant: 0.0}}

  direct MRAC / cascade:
    kinematic_loop: &mrac
      type: direct_mrac_ibvs
      params: {focal: 581.816, beta: 0.1, phi0: 120.0, placement: above}
  direct MRAC / kinematic loop:
    kinematic_loop: *mrac
    dynamic_loop: {type: velocity_servo, params: {time_constant: 0.0}}

  calibrated (prior 120 deg) / cascade:
    kinematic_loop: &calibrated
      type: calibrated_ibvs
      params:
        focal: [581.816, 581.816]
        rotation: [[x, 180.0], [z, 120.0]]
        position: [0.0, 0.0, 1.0]
        beta: 0.1
  calibrated (prior 120 deg) / kinematic loop:
    kinematic_loop: *calibrated
    dynamic_loop: {type: velocity_servo, params: {time_constant: 0.0}}
