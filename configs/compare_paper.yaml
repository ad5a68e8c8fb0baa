# Controller comparison on the paper scenario (configs/paper_3r.yaml): the indirect adaptive
# cascade against the other kinematic loops (direct MRAC, calibrated IBVS, unit-vector VS IBVS,
# all given the same 120 deg camera prior) and the other dynamic loops.
#
#   vservo compare compare_paper.yaml --out runs/compare_paper
#
# Each variant is a deep-merge override of the base (mappings merge, other values replace,
# null deletes a key, {__replace__: true, ...} replaces a mapping whole; a changed loop `type`
# drops the base's params, prior and basis of that loop). All variants run on the base's time
# grid (30 s, recorded every 10 ms) with its integrator (adaptive dopri5).
name: compare_paper
description: >-
  Paper scenario (3R arm, camera above, prior rotated by 120 deg): the indirect adaptive
  kinematic loop against direct MRAC and calibrated IBVS (true and misaligned camera belief),
  each in cascade with Slotine-Li; and the indirect kinematic loop against other dynamic loops.
base: paper_3r.yaml

variants:
  # ---- kinematic loops, all in cascade with the paper's Slotine-Li dynamic loop
  indirect + Slotine-Li (paper): {}

  direct MRAC (prior 120 deg) + Slotine-Li:
    kinematic_loop:
      type: direct_mrac_ibvs
      params: {focal: 581.816, beta: 0.1, phi0: 120.0, placement: above, k_xy: 2.0, k_a: 2.0}

  calibrated IBVS (true camera) + Slotine-Li:
    kinematic_loop:
      type: calibrated_ibvs
      params:
        focal: [581.816, 581.816]
        rotation: [[x, 180.0], [z, 0.0]]
        position: [0.0, 0.0, 1.0]
        beta: 0.1
        K_k: 2.0

  calibrated IBVS (prior 120 deg) + Slotine-Li:
    kinematic_loop:
      type: calibrated_ibvs
      params:
        focal: [581.816, 581.816]
        rotation: [[x, 180.0], [z, 120.0]]   # the same belief the adaptive schemes start from
        position: [0.0, 0.0, 1.0]
        beta: 0.1
        K_k: 2.0

  VS IBVS (prior 120 deg) + Slotine-Li:
    kinematic_loop:
      type: variable_structure_ibvs
      params: {focal: 581.816, beta: 0.1, phi0: 120.0, placement: above}

  indirect + damped safeguard + Slotine-Li:
    kinematic_loop:
      params: {safeguard: {type: damped, lambda: [20.0, 30.0, 50.0]}}

  # ---- the indirect kinematic loop with other dynamic loops
  indirect + sliding mode:
    dynamic_loop:
      type: sliding_mode
      params:
        regressor: paper_3r
        a_d0: [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]   # the paper's prior, fixed
        delta: [0.03, 0.05, 0.003, 0.003, 0.6, 0.04]          # >= |a_d0 - a_d|
        K_D: 2.0
        eta: 0.1
        epsilon: 0.5           # boundary layer [rad/s]; 0.05 diverges at RK4 1 ms (t = 0.41 s)

  indirect + VS relay:
    dynamic_loop:
      type: vs_relay
      params:
        regressor: paper_3r
        a_bar: [0.2, 0.35, 0.015, 0.015, 12.0, 0.5]         # > |a_d|
        K_D: 2.0
        epsilon: 0.01          # no epsilon tried (0.01-5) survives RK4 1 ms: see the report

  indirect + computed torque (nominal = plant):
    dynamic_loop: {type: computed_torque, params: {K_v: 10.0}}

  indirect + PD + gravity:
    dynamic_loop: {type: pd_gravity, params: {K_D: 20.0}}

  indirect + velocity servo (ideal):
    dynamic_loop: {type: velocity_servo, params: {time_constant: 0.0}}
