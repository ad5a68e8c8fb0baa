# Issue 14, case 4: every camera misalignment -180..180 deg (15 deg steps), 30 s, with the
# paper's 120 deg prior and gains, in continuous time and with a real camera and controller.
#
#   vservo sweep sweep_misalignment_sampled.yaml --out runs/sweep_misalignment_sampled [--workers N]
#
# As in sweep_misalignment.yaml, the prior stays at phi_hat = 120 deg and the TRUE camera angle
# is phi = phi_hat - misalignment, with theta1(0) = -phi so that the image at t = 0 is the
# paper's. The sampled variants are the shipped paper_3r_controller_1khz.yaml and
# paper_3r_camera_250hz.yaml options (docs/sampled-data.md); the last two variants add the
# camera-angle structure of the kinematic estimates, with which every angle converges in both
# conditions. About 2.5 minutes on 2 cores.
name: sweep_misalignment_sampled
description: >-
  Convergence over camera misalignment -180..180 deg (15 deg steps, 30 s), the paper's
  prior and gains: continuous time (as printed, and with the bounded adaptation bandwidth),
  a 1 kHz controller, and a 250 Hz camera with one frame of latency; then continuous time and
  the 250 Hz camera with the camera-angle structure of the kinematic estimates.
base: paper_3r.yaml
seed: 2024

parameters:
  misalignment:                    # phi_hat - phi [deg]
    grid: {start: -180.0, stop: 180.0, step: 15.0}
    effect: paper_camera_angle
    prior_angle: 120.0             # phi_hat of the prior (atan2 of the paper's a_perp0)

variants:
  continuous / paper: {}
  continuous / bandwidth:
    dynamic_loop: {params: {adaptation_bandwidth: 300.0}}
  1 kHz controller / bandwidth:
    dynamic_loop: {params: {adaptation_bandwidth: 300.0}}
    simulation: {controller_rate: 1000.0}
  250 Hz camera + 1 frame / bandwidth + lag + prediction:
    dynamic_loop: {params: {adaptation_bandwidth: 300.0}}
    simulation: {controller_rate: 1000.0, kinematic_lag: latency, frame_prediction: model}
    sensing: {frame_rate: 250.0, latency_frames: 1}
  continuous / camera angle:
    kinematic_loop: {params: {structure: {type: camera_angle, min_fraction: 0.9}}}
  250 Hz camera + 1 frame / camera angle + bandwidth + lag + prediction:
    kinematic_loop: {params: {structure: {type: camera_angle, min_fraction: 0.9}}}
    dynamic_loop: {params: {adaptation_bandwidth: 300.0}}
    simulation: {controller_rate: 1000.0, kinematic_lag: latency, frame_prediction: model}
    sensing: {frame_rate: 250.0, latency_frames: 1}
