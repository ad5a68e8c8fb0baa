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
The runs are spread over two processes (≈ 80 s on a 2-core machine).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest
import yaml

from vservo.experiments.compare import build_variant, load_comparison
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.robustness import perturbed, verdict
from vservo.experiments.shipped import shipped_folder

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


CASES = _shipped_cases()


def _build(case: tuple[str, str]):
    name, variant = case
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
