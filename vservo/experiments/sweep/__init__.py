"""Monte Carlo and grid sweeps on Dask distributed, resumable, results streamed to disk.

A sweep file (``configs/sweep_misalignment.yaml`` is the annotated example)::

    name: sweep_misalignment
    base: paper_3r.yaml            # experiment: relative to this file, or a shipped name
    overrides: {simulation: {duration: 15.0, integrator: adaptive, dt: null}}  # every run
    variants:                      # as in `vservo compare` (deep-merge overrides)
      indirect/cascade: {}
    seed: 2024                     # sweep seed (default 0)
    samples: 1                     # random draws per grid point (default 1)
    parameters:                    # name -> a source and a target
      misalignment:
        grid: {start: -180, stop: 180, step: 30}   # or: values: [...], grid: {.., num: N}
        effect: paper_camera_angle                 # a built-in effect (see EFFECTS)
      gain:
        uniform: [1.0, 3.0]        # or normal: [mean, std], loguniform: [lo, hi],
        set: kinematic_loop.params.K_k             # integers: [lo, hi]; or scale:/add: PATH
    seed_path: null                # optional config path that receives each run's seed
    common_draws: false            # true: every grid point gets the same random draws
    keep_results: false            # true: every run's result folder under results/

Runs are the Cartesian product ``variants × grid points × samples``. Random parameters are
drawn from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(point,)))`` where
``point`` numbers the (grid point, sample) pairs, so every variant sees the same draws
(common random numbers) and a run's values depend only on (sweep seed, its point index) —
never on the number of workers or the order in which runs finish. With ``common_draws: true``
the key is the sample number instead, ``spawn_key=(sample,)``: every grid point then sees the
same draws too, so grid levels (a noise level, say) compare on paired samples. Run ``index =
point × n_variants + variant``; its id is the zero-padded index. The run's own integer seed
(for ``seed_path``, e.g. pixel noise) comes from the same sequence.

Built-in effects (``effect:``; the value's unit is in the name's description):

``paper_camera_angle`` [deg]
    docs/paper-scenario.md "Sensitivity": the misalignment ``m = φ̂ − φ`` between the prior's
    camera angle (``atan2(â⊥3(0), â⊥1(0))``, or ``prior_angle:`` [deg]) and the true camera
    angle φ; sets the true ``camera.rotation = R_x(π) R_z(φ)`` and ``θ1(0) = θ1_base − (φ −
    φ_base)`` so the image at t = 0 is unchanged. The prior stays.
``prior_rotation`` [deg]
    The kinematic loop's prior becomes ``prior: {rotate: {axis, angle: value, frame}}``
    (:mod:`vservo.experiments.priors`, its sign convention): the true camera turned by the
    value about ``axis:`` (x, y, z or a vector ``[x, y, z]``; default z, the optical axis) of
    ``frame:`` (``camera``, the default, or ``world``) — a misaligned prior for any arm and
    parameterization. Its options are checked when the sweep is loaded.
``prior_focal_error`` [fraction]
    ``a_perp0 ← (1 + value) a_perp0`` (a wrong fα in the prior).
``prior_beta_error`` [fraction]
    ``a_perp0 ← (1 + value) a_perp0``, ``a_z0 ← (1 + value) a_z0`` (a wrong β in the prior).
``mass_scale`` [factor]
    The plant's link masses and rotational inertias times the value (the controllers' nominal
    model is unchanged).

Generic targets: ``set: PATH`` (the value replaces the config entry), ``scale: PATH`` (the
entry, a number or list, is multiplied), ``add: PATH`` (added); ``PATH`` is dotted with
``[i]`` list indices, e.g. ``robot.q0[0]``. ``unit: px`` names a parameter's unit for plots
(built-in effects have theirs: deg, relative, ×). A parameter with ``variants: [names]`` changes
only those variants (its value is still drawn and recorded for every run).

Output folder: ``sweep.json`` (the config and its hash), ``runs/<run_id>.json`` (one file per
run: parameters, seed, status, every metric; written atomically), ``index.jsonl`` (one line per
finished run, appended by the coordinator, which keeps nothing else), ``index.csv``,
``summary.md`` / ``summary.json`` (success rate, metric quantiles and the success region per
variant; converged / ran-to-the-end / runs per grid point) and plots
(``success_region.png``, ``rms_exy_box.png``, ``rms_exy_hist.png``).

A run's ``status`` is ``ok`` (reached the final time; ``success`` says whether it converged),
``stopped`` (ended early: diverged, singular Ĵ*, target lost; ``message`` says why) or
``failed`` (invalid config or an exception, with its message; a lost worker too). A failed run
never stops the others.

Rerunning the same command resumes: runs already in the index (or with a run file) are not
redone; a changed config is refused unless ``--force`` (which starts over).

The package, one concern per module:

* :mod:`vservo.experiments.sweep.spec` — the sweep file: :class:`Sweep`, :func:`load_sweep`, the
  tasks.
* :mod:`vservo.experiments.sweep.effects` — what a parameter does: :class:`SweepEffect`, the
  :data:`EFFECTS` family.
* :mod:`vservo.experiments.sweep.tasks` — one run: :func:`build_run`, :func:`run_task`.
* :mod:`vservo.experiments.sweep.storage` — the output folder: run files, :func:`read_index`,
  recovery.
* :mod:`vservo.experiments.sweep.progress` — the progress bar or log lines.
* :mod:`vservo.experiments.sweep.execution` — the coordinator: :func:`run_sweep`,
  :class:`SweepReport`.
* :mod:`vservo.experiments.sweep.summary` — :func:`summarize_sweep`, ``summary.md``, plots.
"""

from vservo.experiments.sweep.effects import EFFECTS, SweepEffect
from vservo.experiments.sweep.execution import SweepReport, run_sweep
from vservo.experiments.sweep.spec import Sweep, load_sweep
from vservo.experiments.sweep.storage import read_index
from vservo.experiments.sweep.summary import (
    print_summary as print_summary,  # the CLI's; not in __all__
)
from vservo.experiments.sweep.summary import summarize_sweep
from vservo.experiments.sweep.tasks import build_run, run_task

__all__ = [
    "EFFECTS",
    "Sweep",
    "SweepEffect",
    "SweepReport",
    "build_run",
    "load_sweep",
    "read_index",
    "run_sweep",
    "run_task",
    "summarize_sweep",
]
