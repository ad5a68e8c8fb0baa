# Monte Carlo robustness of the paper cascade: random prior errors, plant mass and pixel noise.
#
#   vservo sweep sweep_uncertainty.yaml --out runs/sweep_uncertainty [--workers N]
#
# 2 variants x 2 prior misalignments x 3 noise levels x 10 random draws = 120 runs. With
# common_draws, sample k is drawn from SeedSequence(seed, spawn_key=(k,)): every variant and
# every grid point sees the same 10 draws and noise seeds (common random numbers), so the
# columns compare on paired samples, on any number of workers.
name: sweep_uncertainty
description: >-
  Monte Carlo robustness of the paper cascade: prior f*alpha and beta errors, plant mass
  scale, Slotine-Li initial estimates and pixel noise, from the paper's 120 deg prior
  misalignment and from a milder 30 deg one (120 runs).
base: paper_3r.yaml
overrides:
  simulation: {duration: 20.0, metrics_window: 5.0, integrator: rk4, dt: 0.001}
  sensing: {frame_rate: 1000.0, pixel_noise: 0.0}   # a 1 kHz camera (100 Hz destabilizes the
                                                    # nominal loop); noise set per run
seed: 7
samples: 10
common_draws: true
seed_path: sensing.seed            # each run's noise seed

parameters:
  misalignment:                    # [deg] prior camera angle minus the true one; the prior
    values: [30.0, 120.0]          # stays the paper's (120 deg), the true camera turns and
    effect: paper_camera_angle     # theta1(0) with it, so the first image is the paper's
    prior_angle: 120.0
  pixel_noise:                     # [px], standard deviation of the centroid noise
    values: [0.0, 0.5, 2.0]
    set: sensing.pixel_noise
    unit: px
  focal_error:                     # prior fα off by up to +-30 %
    uniform: [-0.3, 0.3]
    effect: prior_focal_error
  beta_error:                      # prior β off by -10 % .. +30 % (below about -12 %,
    uniform: [-0.1, 0.3]           # |a_z(0)| starts under the projection bound 0.03)
    effect: prior_beta_error
  mass_scale:                      # plant link masses x [0.7, 1.4] (log-uniform)
    loguniform: [0.7, 1.4]
    effect: mass_scale
  dynamic_prior_scale:             # Slotine-Li initial estimates x N(1, 0.2)
    normal: [1.0, 0.2]
    scale: dynamic_loop.params.a_d0
    variants: [indirect + Slotine-Li]   # computed torque has no estimates

variants:
  indirect + Slotine-Li: {}
  indirect + computed torque (nominal model):
    dynamic_loop: {type: computed_torque, params: {K_v: 10.0}}
