"""Every shipped scenario has margin: its verdict survives perturbations at roundoff level.

For every shipped experiment and every variant of every shipped comparison, 5 reruns with
``q0`` perturbed by 1e-6 rad and the priors by 1e-6 relative
(:func:`vservo.experiments.robustness.perturbed`,
seeds 0-4) must give

* the same verdict (converged / ran to the end / stopped and why);
* RMS ‖e_xy‖ and |e_a| over the window within 25 % of the unperturbed run (for runs that reach
  the end);
* a minimum Hadamard ratio of Ĵ* of at least 0.05, for runs that reach the end with a loop
  that needs Ĵ* invertible. Exempt: a ``damped`` safeguard, whose point is to pass singular
  configurations (its ratio may go to 0 by design).

Such a test is what catches a config tuned to one machine's roundoff: the UR5 and Panda
scenarios failed it when their priors were numbers in a basis chosen by the BLAS kernel, and
the 150° damped-safeguard "rescue" failed it outright (see ``tests/test_safeguard.py``).
The same holds for the two hardest points of the case-4 sweep (``SWEEP_POINTS``) and for the
two cells of the misalignment sweep nearest a verdict boundary (``MARGIN_POINTS``). The runs
are spread over two processes (≈ 2 min on a 2-core machine).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest
import yaml

from vservo.experiments.compare import build_variant, load_comparison
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.robustness import perturbed, verdict
from vservo.experiments.sweep.spec import load_sweep
from vservo.experiments.sweep.tasks import build_run
from vservo.shipped import shipped_folder

SEEDS = (0, 1, 2, 3, 4)


def _shipped_cases() -> list[tuple[str, str]]:
    cases = []
    for path in sorted(shipped_folder("configs").glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        if "parameters" in data:  # a sweep: its runs are the variants of its base
            continue
        if "variants" in data:
            cases += [(path.name, variant) for variant in load_comparison(path.name).variants]
        else:
            cases.append((path.name, ""))
    return cases


# The hardest points of the case-4 sweep with the camera-angle structure (the smallest margin
# to the goal: 0.397 px² at -165 deg with the 250 Hz camera; -180 deg in continuous time)
SWEEP_POINTS = {
    ("sweep_misalignment_sampled.yaml", "250 Hz camera + 1 frame / camera angle + bandwidth "
     "+ lag + prediction @ misalignment=-165"),
    ("sweep_misalignment_sampled.yaml", "continuous / camera angle @ misalignment=-180"),
}  # fmt: skip
# The cells of the shipped misalignment sweep nearest a verdict boundary: the indirect cascade
# at -90 deg (RMS ‖e_xy‖ 0.963 px, converged: a 1e-6 perturbation moves it by up to 2e-3 px)
# and at -75 deg (1.003 px, not converged against the 1 px goal; moved by up to 6e-5 px)
MARGIN_POINTS = {
    ("sweep_misalignment.yaml", "indirect / cascade @ misalignment=-90"),
    ("sweep_misalignment.yaml", "indirect / cascade @ misalignment=-75"),
}
CASES = _shipped_cases() + sorted(SWEEP_POINTS | MARGIN_POINTS)


def _build(case: tuple[str, str]):
    name, variant = case
    if case in SWEEP_POINTS | MARGIN_POINTS:  # "<variant> @ <parameter>=<value>": that task
        variant, point = variant.split(" @ ")
        parameter, value = point.split("=")
        sweep = load_sweep(name)
        task = {"variant": variant, "params": {parameter: float(value)}}
        return build_run({"variants": sweep.variants, "parameters": sweep.parameters}, task)
    if variant:
        return build_variant(load_comparison(name), variant)
    data, label = load_yaml(name)
    return experiment_from_dict(data, label)


def _run(job: tuple[tuple[str, str], int | None]) -> dict:
    case, seed = job
    exp = _build(case)
    if seed is not None:
        exp = perturbed(exp, seed)
    summary = exp.run().summary
    safeguards = exp.kinematic.get_params().get("safeguard") or []
    if isinstance(safeguards, dict):
        safeguards = [safeguards]
    return {
        "verdict": verdict(summary),
        "errors": {  # the sphere's centroid and area errors, or the image points' error
            key: summary[key]
            for key in ("rms_exy_window", "rms_ea_window", "rms_es_window")
            if key in summary
        },
        "min_ratio": summary.get("min_jacobian_ratio"),
        "damped": any(s.get("type") == "damped" for s in safeguards),
    }


@pytest.fixture(scope="module")
def reruns() -> dict[tuple[str, str], list[dict]]:
    jobs = [(case, seed) for case in CASES for seed in (None, *SEEDS)]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_run, jobs))
    out: dict[tuple[str, str], list[dict]] = {}
    for (case, _), result in zip(jobs, results, strict=True):
        out.setdefault(case, []).append(result)
    return out


def test_every_shipped_experiment_and_variant_is_covered():
    names = {name for name, _ in CASES}
    assert {"paper_3r.yaml", "ur5_camera_only.yaml", "panda_camera_only.yaml"} <= names
    assert sum(name == "compare_paper.yaml" for name, _ in CASES) >= 10


def test_the_hardest_case_4_points_meet_the_goal(reruns):
    """Issue goal: RMS ‖e_xy‖ ≤ 1 px and |e_a| ≤ 0.5 px² over the last 10 s (and peak |τ| ≤
    100 N·m: 31.6 N·m measured), in every rerun."""
    for case in SWEEP_POINTS:
        for run in reruns[case]:
            assert run["verdict"] == "converged"
            assert run["errors"]["rms_exy_window"] <= 1.0
            assert run["errors"]["rms_ea_window"] <= 0.5


@pytest.mark.parametrize("case", CASES, ids=[f"{n}:{v}" if v else n for n, v in CASES])
def test_verdict_and_errors_survive_roundoff_perturbations(reruns, case):
    base, *others = reruns[case]
    for seed, other in zip(SEEDS, others, strict=True):
        assert other["verdict"] == base["verdict"], (seed, other["verdict"], base["verdict"])
        if not base["verdict"].startswith("stopped"):
            assert other["errors"].keys() == base["errors"].keys()
            for key, value in base["errors"].items():
                assert other["errors"][key] == pytest.approx(value, rel=0.25), (seed, key)
    if not base["verdict"].startswith("stopped") and not base["damped"]:
        ratios = [r["min_ratio"] for r in (base, *others) if r["min_ratio"] is not None]
        assert all(ratio >= 0.05 for ratio in ratios), ratios
