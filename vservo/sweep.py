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
    The prior ``a_perp0``, ``a_z0`` become the kinematic regressor's ``true_parameters`` of a
    camera rotated by the value about its own ``axis:`` (x, y or z; default z, the optical
    axis) — a misaligned prior for any arm and parameterization.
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
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from vservo.cluster import dask_client
from vservo.compare import _message, _top, merge_variant, resolve_base
from vservo.config import ConfigError
from vservo.output import LOCK_FILE, lock_folder, make_folder
from vservo.results import _jsonable

__all__ = [
    "EFFECTS",
    "Sweep",
    "SweepReport",
    "build_run",
    "load_sweep",
    "read_index",
    "run_sweep",
    "run_task",
    "set_path",
    "summarize_sweep",
]

SOURCES_GRID = ("values", "grid")
EFFECT_UNITS = {
    "paper_camera_angle": "deg",
    "prior_rotation": "deg",
    "prior_focal_error": "relative",
    "prior_beta_error": "relative",
    "mass_scale": "×",
}
"""The unit of each built-in effect's value (a ``unit:`` key names any other one)."""
MAX_SWEEP_RUNS = 1_000_000
"""Largest sweep accepted (runs), so a mistyped grid step is refused, not enumerated."""
SOURCES_RANDOM = ("uniform", "normal", "loguniform", "integers")
TARGETS = ("effect", "set", "scale", "add")
EFFECTS = (
    "paper_camera_angle",
    "prior_rotation",
    "prior_focal_error",
    "prior_beta_error",
    "mass_scale",
)
INDEX_FIELDS = (
    "rms_exy_window",
    "rms_ea_window",
    "max_exy",
    "settling_time",
    "min_jacobian_ratio",
    "t_end",
    "wall_time",
    "cpu_time",
)


# ----------------------------------------------------------------------------- config
@dataclass
class Parameter:
    """One swept parameter: where its values come from and what they change."""

    name: str
    source: str  # one of SOURCES_GRID + SOURCES_RANDOM
    spec: Any
    target: str  # one of TARGETS
    arg: str  # effect name or config path
    options: dict[str, Any]
    only: list[str] | None = None  # the variants it applies to (None: all)
    unit: str | None = None  # for plots and tables

    @property
    def is_grid(self) -> bool:
        return self.source in SOURCES_GRID

    def grid_count(self) -> int:
        """Number of grid values, without building them."""
        if self.source == "values":
            return len(self.spec)
        g = self.spec
        if "num" in g:
            return int(g["num"])
        return math.floor((float(g["stop"]) - float(g["start"])) / float(g["step"]) + 1e-9) + 1

    def grid_values(self) -> list[Any]:
        if self.source == "values":
            return list(self.spec)
        g = self.spec
        start, stop = float(g["start"]), float(g["stop"])
        if "num" in g:
            return np.linspace(start, stop, int(g["num"])).tolist()
        step = float(g["step"])
        n = math.floor((stop - start) / step + 1e-9) + 1
        return [start + i * step for i in range(n)]

    def draw(self, rng: np.random.Generator) -> float:
        a, b = self.spec
        if self.source == "uniform":
            return float(rng.uniform(a, b))
        if self.source == "normal":
            return float(rng.normal(a, b))
        if self.source == "loguniform":
            return float(math.exp(rng.uniform(math.log(a), math.log(b))))
        return int(rng.integers(int(a), int(b), endpoint=True))


def _parameter(name: str, raw: Any, label: str) -> Parameter:
    where = f"{label}: parameters.{name}"
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping with a source and a target")
    known = (*SOURCES_GRID, *SOURCES_RANDOM, *TARGETS, "variants", "unit", "prior_angle", "axis")
    for key in raw:
        if key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{where}.{key}: unknown key.{hint} Valid keys: {', '.join(known)}")
    sources = [k for k in (*SOURCES_GRID, *SOURCES_RANDOM) if k in raw]
    targets = [k for k in TARGETS if k in raw]
    if len(sources) != 1:
        raise ConfigError(
            f"{where}: give exactly one source of: {', '.join(SOURCES_GRID + SOURCES_RANDOM)}"
        )
    if len(targets) != 1:
        raise ConfigError(f"{where}: give exactly one target of: {', '.join(TARGETS)}")
    source, target = sources[0], targets[0]
    spec, arg = raw[source], raw[target]
    only = raw.get("variants")
    if only is not None and not (isinstance(only, list) and all(isinstance(v, str) for v in only)):
        raise ConfigError(f"{where}.variants: expected a list of variant names")
    options = {k: v for k, v in raw.items() if k not in (source, target, "variants", "unit")}
    unit = raw.get("unit", EFFECT_UNITS.get(arg) if target == "effect" else None)
    if unit is not None and not isinstance(unit, str):
        raise ConfigError(f"{where}.unit: expected text such as deg or px, got {unit!r}")
    allowed = {"paper_camera_angle": ("prior_angle",), "prior_rotation": ("axis",)}
    if target == "effect":
        if arg not in EFFECTS:
            raise ConfigError(f"{where}.effect: unknown {arg!r}; valid: {', '.join(EFFECTS)}")
        bad = [k for k in options if k not in allowed.get(arg, ())]
    else:
        if not isinstance(arg, str) or not arg:
            raise ConfigError(f"{where}.{target}: expected a config path like robot.q0[0]")
        _split_path(arg, f"{where}.{target}")
        bad = list(options)
    if bad:
        raise ConfigError(f"{where}: unknown key {bad[0]!r}")
    if source == "values":
        if not isinstance(spec, list) or not spec:
            raise ConfigError(f"{where}.values: expected a non-empty list")
    elif source == "grid":
        ok = isinstance(spec, dict) and {"start", "stop"} <= set(spec)
        ok = ok and (("step" in spec) != ("num" in spec))
        ok = ok and set(spec) <= {"start", "stop", "step", "num"}
        if not ok:
            raise ConfigError(
                f"{where}.grid: expected {{start, stop, step}} or {{start, stop, num}}"
            )
        for key, value in spec.items():
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and math.isfinite(value)):
                raise ConfigError(f"{where}.grid.{key}: expected a finite number, got {value!r}")
        if "step" in spec and not spec["step"] > 0:
            raise ConfigError(f"{where}.grid.step: must be > 0")
        if "num" in spec and not (isinstance(spec["num"], int) and spec["num"] >= 1):
            raise ConfigError(f"{where}.grid.num: must be a whole number >= 1")
        if spec["stop"] < spec["start"]:
            raise ConfigError(f"{where}.grid: stop must be >= start")
    else:
        if not (isinstance(spec, list) and len(spec) == 2):
            raise ConfigError(f"{where}.{source}: expected [a, b]")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in spec):
            raise ConfigError(f"{where}.{source}: expected two numbers, got {spec!r}")
        if source == "loguniform" and not (0 < spec[0] <= spec[1]):
            raise ConfigError(f"{where}.loguniform: needs 0 < lo <= hi")
        if source == "normal" and spec[1] < 0:
            raise ConfigError(f"{where}.normal: the standard deviation must be >= 0")
    return Parameter(name, source, spec, target, arg, options, only, unit)


@dataclass
class Sweep:
    """A loaded sweep file."""

    name: str
    source: str
    base_label: str
    variants: dict[str, dict[str, Any]]
    parameters: list[Parameter]
    seed: int
    samples: int
    seed_path: str | None
    keep_results: bool
    raw: dict[str, Any]
    common_draws: bool = False

    @property
    def grid_parameters(self) -> list[Parameter]:
        return [p for p in self.parameters if p.is_grid]

    def n_points(self) -> int:
        n = self.samples
        for p in self.grid_parameters:
            n *= p.grid_count()
        return n

    def n_runs(self) -> int:
        return self.n_points() * len(self.variants)

    def config_hash(self) -> str:
        text = json.dumps(_jsonable(self.raw), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def tasks(self) -> Iterator[dict[str, Any]]:
        """Every run's task, lazily, in index order (see the module docstring)."""
        grids = [p.grid_values() for p in self.grid_parameters]
        names = list(self.variants)
        point = 0
        for combo in itertools.product(*grids) if grids else [()]:
            for sample in range(self.samples):
                key = sample if self.common_draws else point
                ss = np.random.SeedSequence(self.seed, spawn_key=(key,))
                rng = np.random.default_rng(ss)
                run_seed = int(ss.generate_state(1, np.uint32)[0])
                gvals = dict(zip([p.name for p in self.grid_parameters], combo, strict=True))
                values = {}
                for p in self.parameters:  # draws in the file's order of parameters
                    values[p.name] = gvals[p.name] if p.is_grid else p.draw(rng)
                for v, vname in enumerate(names):
                    index = point * len(names) + v
                    yield {
                        "index": index,
                        "run_id": f"{index:06d}",
                        "variant": vname,
                        "point": point,
                        "sample": sample,
                        "seed": run_seed,
                        "params": values,
                    }
                point += 1


def load_sweep(path: str | Path | dict[str, Any], label: str | None = None) -> Sweep:
    """Read and validate a sweep file (or a mapping and its ``label``)."""
    if isinstance(path, dict):
        data, label = path, label or "<dict>"
    else:
        from vservo.config import load_yaml

        data, label = load_yaml(path)
    top = _top(
        data,
        label,
        ("seed", "samples", "parameters", "seed_path", "keep_results", "common_draws"),
    )
    base_data, base_label = resolve_base(data["base"], label)
    base = merge_variant(base_data, data.get("overrides") or {}, "overrides")
    variants_raw = data.get("variants")
    if not isinstance(variants_raw, dict) or not variants_raw:
        raise top.error("variants", "expected a non-empty mapping of variant name -> overrides")
    variants = {}
    for name, ov in variants_raw.items():
        merged = merge_variant(base, ov or {}, f"variants.{name}")
        merged["name"] = str(name)
        variants[str(name)] = merged
    params_raw = data.get("parameters") or {}
    if not isinstance(params_raw, dict):
        raise top.error("parameters", "expected a mapping of parameter name -> spec")
    parameters = [_parameter(str(k), v, label) for k, v in params_raw.items()]
    for p in parameters:
        for v in p.only or ():
            if v not in variants:
                raise ConfigError(
                    f"{label}: parameters.{p.name}.variants: no variant {v!r}; "
                    f"variants: {', '.join(variants)}"
                )
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise top.error("seed", f"expected an integer >= 0, got {seed!r}")
    samples = data.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise top.error("samples", f"expected an integer >= 1, got {samples!r}")
    seed_path = data.get("seed_path")
    if seed_path is not None:
        _split_path(seed_path, f"{label}: seed_path")
    common = data.get("common_draws", False)
    if not isinstance(common, bool):
        raise top.error("common_draws", f"expected true or false, got {common!r}")
    n_runs = samples * len(variants) * math.prod(p.grid_count() for p in parameters if p.is_grid)
    if n_runs > MAX_SWEEP_RUNS:
        raise ConfigError(
            f"{label}: the sweep has {n_runs:,} runs; the bound is {MAX_SWEEP_RUNS:,} (a coarser "
            "grid or fewer samples)"
        )
    return Sweep(
        name=str(data.get("name") or Path(label).stem.strip("<>")),
        source=label,
        base_label=base_label,
        variants=variants,
        parameters=parameters,
        seed=seed,
        samples=samples,
        seed_path=seed_path,
        keep_results=bool(data.get("keep_results", False)),
        raw={"sweep": data, "variants": variants},
        common_draws=common,
    )


# ----------------------------------------------------------------------------- effects
def _split_path(path: str, where: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in str(path).split("."):
        name, *idx = piece.split("[")
        if name:
            parts.append(name)
        for i in idx:
            if not i.endswith("]") or not i[:-1].lstrip("-").isdigit():
                raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
            parts.append(int(i[:-1]))
        if not name and not idx:
            raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
    return parts


def _get_parent(cfg: dict, path: str) -> tuple[Any, str | int]:
    parts = _split_path(path, "path")
    node: Any = cfg
    for i, key in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            if isinstance(key, str) and isinstance(node, dict):
                node[key] = [] if isinstance(nxt, int) else {}
                node = node[key]
            else:
                raise ConfigError(f"{path}: no entry {key!r} in the config") from None
    return node, parts[-1]


def set_path(cfg: dict, path: str, value: Any, how: str = "set") -> None:
    """Set, scale or add ``value`` at a dotted ``path`` (``a.b[0]``) of a config, in place."""
    node, key = _get_parent(cfg, path)
    if how == "set":
        try:
            node[key] = value
        except (IndexError, TypeError):
            raise ConfigError(f"{path}: cannot set this entry") from None
        return
    try:
        old = node[key]
    except (KeyError, IndexError, TypeError):
        raise ConfigError(f"{path}: no value to {how} in the config") from None
    arr = np.asarray(old, float)
    new = arr * value if how == "scale" else arr + value
    node[key] = new.tolist() if arr.ndim else float(new)


def _kin_params(cfg: dict) -> dict:
    params = cfg.setdefault("kinematic_loop", {}).setdefault("params", {})
    if params is None:
        params = cfg["kinematic_loop"]["params"] = {}
    return params


def _rotation_deg(axis: str, deg: float) -> np.ndarray:
    from vservo.camera import rotation_from_sequence

    return rotation_from_sequence([(axis, float(deg))], degrees=True)


def _effect_paper_camera_angle(cfg: dict, value: float, options: dict, label: str) -> None:
    from vservo.config import Section, parse_camera

    cam = parse_camera(Section(cfg["camera"], "camera", label))
    Rz = np.diag([1.0, -1.0, -1.0]) @ cam.rotation
    phi_base = math.degrees(math.atan2(Rz[1, 0], Rz[0, 0]))
    if "prior_angle" in options:
        phi_hat = float(options["prior_angle"])
    else:
        a = _kin_params(cfg).get("a_perp0")
        if not (isinstance(a, list) and len(a) == 4):
            raise ConfigError(
                "paper_camera_angle: needs kinematic_loop.params.a_perp0 with the paper's 4 "
                "parameters, or the option prior_angle [deg]"
            )
        phi_hat = math.degrees(math.atan2(a[2], a[0]))
    phi = phi_hat - float(value)
    cfg["camera"]["rotation"] = [["x", 180.0], ["z", phi]]
    q0 = list(cfg["robot"].get("q0") or [0.0, 0.0, 0.0])
    q0[0] = float(q0[0]) - math.radians(phi - phi_base)
    cfg["robot"]["q0"] = q0


def _effect_prior_rotation(cfg: dict, value: float, options: dict, label: str) -> None:
    from vservo.experiment import experiment_from_dict

    axis = options.get("axis", "z")
    if axis not in ("x", "y", "z"):
        raise ConfigError(f"prior_rotation: axis must be x, y or z, got {axis!r}")
    exp = experiment_from_dict(copy.deepcopy(cfg), label)
    runner = exp.runner()
    reg = getattr(runner.kinematic, "regressor_", None)
    if reg is None:
        raise ConfigError(
            f"prior_rotation: the kinematic loop {type(runner.kinematic).__name__} has no "
            "kinematic regressor (a_perp0/a_z0 prior)"
        )
    cam = dataclasses.replace(exp.camera, rotation=_rotation_deg(axis, value) @ exp.camera.rotation)
    a_perp, a_z = reg.true_parameters(cam, runner.beta, exp.nominal)
    params = _kin_params(cfg)
    params["a_perp0"] = np.asarray(a_perp, float).tolist()
    params["a_z0"] = np.asarray(a_z, float).tolist()
    cfg["kinematic_loop"].pop("prior", None)  # replaced by the rotated true camera


def _effect_prior_scale(keys: tuple[str, ...]) -> Callable[..., None]:
    def effect(cfg: dict, value: float, options: dict, label: str) -> None:
        params = _kin_params(cfg)
        if "prior" in cfg.get("kinematic_loop", {}):
            raise ConfigError(
                "prior error effects scale raw kinematic_loop.params vectors; this config states "
                "its prior by meaning: vary kinematic_loop.prior.focal_scale (or beta_scale) "
                "with set: instead"
            )
        for key in keys:
            if key not in params:
                raise ConfigError(f"prior error: kinematic_loop.params has no {key}")
            params[key] = (np.asarray(params[key], float) * (1.0 + float(value))).tolist()

    return effect


_CONFIG_EFFECTS: dict[str, Callable[..., None]] = {
    "paper_camera_angle": _effect_paper_camera_angle,
    "prior_rotation": _effect_prior_rotation,
    "prior_focal_error": _effect_prior_scale(("a_perp0",)),
    "prior_beta_error": _effect_prior_scale(("a_perp0", "a_z0")),
}


def scale_masses(robot: Any, factor: float) -> Any:
    """A copy of ``robot`` whose link masses and rotational inertias are times ``factor``."""
    import pinocchio as pin

    if not (np.isfinite(factor) and factor > 0):
        raise ConfigError(f"mass_scale: must be > 0, got {factor}")
    scaled = copy.copy(robot)
    scaled.model = robot.model.copy()
    for i in range(1, scaled.model.njoints):
        inertia = scaled.model.inertias[i]
        scaled.model.inertias[i] = pin.Inertia(
            inertia.mass * factor, inertia.lever.copy(), inertia.inertia * factor
        )
    scaled._scratch = scaled.model.createData()
    return scaled


def build_run(bundle: dict[str, Any], task: dict[str, Any]):
    """The experiment of one task: the variant's config with every parameter applied."""
    from vservo.experiment import experiment_from_dict

    label = bundle["base_label"]
    cfg = copy.deepcopy(bundle["variants"][task["variant"]])
    post = []
    for p in bundle["parameters"]:
        value = task["params"][p.name]
        if p.only is not None and task["variant"] not in p.only:
            continue
        if p.target == "effect" and p.arg == "mass_scale":
            post.append(float(value))
        elif p.target == "effect":
            _CONFIG_EFFECTS[p.arg](cfg, value, p.options, label)
        else:
            set_path(cfg, p.arg, value, p.target)
    if bundle.get("seed_path"):
        set_path(cfg, bundle["seed_path"], task["seed"])
    exp = experiment_from_dict(cfg, label)
    for factor in post:
        exp.plant = scale_masses(exp.plant, factor)
    return exp


def run_task(bundle: dict[str, Any], task: dict[str, Any]) -> dict[str, Any]:
    """Run one task and return its record; never raises (a failure is a record)."""
    import socket

    from vservo.metrics import run_metrics

    start, cpu_start = time.perf_counter(), time.thread_time()
    record = {k: task[k] for k in ("index", "run_id", "variant", "point", "sample", "seed")}
    record["params"] = task["params"]
    record["host"] = f"{socket.gethostname()}:{os.getpid()}"
    try:
        exp = build_run(bundle, task)
        result = exp.run()
        if result.stop_reason == "interrupted":  # Ctrl-C / SIGTERM in this process: stop the
            raise KeyboardInterrupt  # sweep; the run is not recorded, so a resume redoes it
        record["metrics"] = run_metrics(result)
        record["status"] = "ok" if result.stop_reason is None else "stopped"
        record["message"] = result.stop_reason
        if bundle.get("results_dir"):
            result.save(Path(bundle["results_dir"]) / task["run_id"])
    except Exception as exc:  # a failed run is a record, never a crashed sweep
        record["status"] = "failed"
        record["message"] = _message(exc)
        record["metrics"] = {"success": False}
    record["metrics"]["wall_time"] = time.perf_counter() - start
    # CPU time of the thread that ran it: wall time above it is time the run waited for a core
    record["metrics"]["cpu_time"] = time.thread_time() - cpu_start
    return _jsonable(record)


# ----------------------------------------------------------------------------- storage
def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def index_row(record: dict[str, Any]) -> dict[str, Any]:
    """The index line of a run record: identity, status and the key metrics."""
    m = record.get("metrics", {})
    row = {k: record.get(k) for k in ("run_id", "index", "variant", "seed", "status")}
    row["success"] = bool(m.get("success", False))
    row["message"] = record.get("message")
    row["params"] = record.get("params", {})
    for key in INDEX_FIELDS:
        row[key] = m.get(key)
    return row


def read_index(path: Path) -> dict[str, dict[str, Any]]:
    """Rows of ``index.jsonl`` by run id.

    A line that is not a run's row — torn by a crash, not UTF-8, not JSON, or JSON of another
    shape (``42``, ``{}``) — is ignored: that run counts as not done and is redone.
    """
    rows: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                continue
            if isinstance(row, dict) and isinstance(row.get("run_id"), str) and "status" in row:
                rows[row["run_id"]] = row
    return rows


# ----------------------------------------------------------------------------- progress
class SweepProgress:
    """A progress bar over runs on a terminal, or a line every 5 % (and at the end)."""

    def __init__(self, total: int, done: int, stream: TextIO | None) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.start = time.perf_counter()
        self.new = 0
        self.failed = 0
        self.tty = bool(stream and stream.isatty())
        self.next_mark = 0.0

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.new += 1
        self.failed += record.get("status") == "failed"
        if self.stream is None:
            return
        frac = self.done / self.total if self.total else 1.0
        elapsed = time.perf_counter() - self.start
        rate = self.new / elapsed * 60 if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = left / (rate / 60) if rate > 0 else float("nan")
        text = (
            f"{self.done}/{self.total} runs ({100 * frac:3.0f} %), {self.failed} failed, "
            f"{rate:.1f} runs/min, ETA {eta:.0f} s"
        )
        if self.tty:
            filled = int(30 * frac)
            self.stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}")
            if self.done >= self.total:
                self.stream.write("\n")
        elif frac >= self.next_mark - 1e-9 or self.done >= self.total:
            self.stream.write(f"sweep: {text}\n")
            self.next_mark = math.floor(frac * 20 + 1e-9) / 20 + 0.05
        self.stream.flush()


# ----------------------------------------------------------------------------- execution
@dataclass
class SweepReport:
    """What one call of :func:`run_sweep` did."""

    out: Path
    total: int
    skipped: int  # already finished before this call (resume)
    ran: int  # finished in this call
    failed: int  # failed in this call
    wall_time: float
    workers: int
    summary: dict[str, Any]


def _prepare_out(sweep: Sweep, out: Path, force: bool) -> None:
    meta_path = out / "sweep.json"
    h = sweep.config_hash()
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8")).get("config_hash")
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            raise ConfigError(
                f"{meta_path}: not a sweep description (corrupt); use --force to start over"
            ) from None
        if force:
            _remove_sweep_files(out)  # what a sweep wrote, never a user's other files
        elif old != h:
            raise ConfigError(
                f"{out}: holds a sweep of a different config (hash {old}, this one {h}); "
                "use --force to start over or another --out"
            )
    elif out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise ConfigError(
            f"--out {out}: folder exists, is not empty and holds no sweep (sweep.json); "
            "choose another folder"
        )
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if not meta_path.is_file():
        meta = {
            "name": sweep.name,
            "source": sweep.source,
            "config_hash": h,
            "n_runs": sweep.n_runs(),
            "config": sweep.raw["sweep"],
        }
        _atomic_write(meta_path, json.dumps(_jsonable(meta), indent=1) + "\n")


SWEEP_FILES = (
    "sweep.json",
    "index.jsonl",
    "index.csv",
    "summary.md",
    "summary.json",
    "success_region.png",
    "rms_exy_box.png",
    "rms_exy_hist.png",
)
SWEEP_FOLDERS = ("runs", "results")


def _remove_sweep_files(out: Path) -> None:
    """Delete what a sweep writes into ``out`` (``--force``); other files stay."""
    for name in SWEEP_FOLDERS:
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in SWEEP_FILES:
        (out / name).unlink(missing_ok=True)


def _read_record(path: Path) -> dict[str, Any] | None:
    """A run file's record, or None when it is not one (torn, binary, edited...)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not (isinstance(record, dict) and isinstance(record.get("run_id"), str)):
        return None
    return record if record["run_id"] == path.stem else None


def _recover(out: Path, index: dict[str, dict[str, Any]], fh) -> int:
    """Index run files written before a crash but not yet indexed (unreadable ones are
    deleted: their runs are redone)."""
    n = 0
    for path in sorted((out / "runs").glob("*.json")):
        if path.stem not in index:
            record = _read_record(path)
            if record is None:
                path.unlink()
                continue
            row = index_row(record)
            index[row["run_id"]] = row
            fh.write(json.dumps(row) + "\n")
            n += 1
    fh.flush()
    return n


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    retry_failed: bool = False,
    progress: TextIO | None = None,
    plot: bool = True,
    max_runs: int | None = None,
    security: Any = None,
) -> SweepReport:
    """Run (or resume) a sweep into ``out``.

    Parameters
    ----------
    workers : int, optional
        Local Dask worker processes (one thread each); default one per core. ``0`` runs in
        this process without Dask (debugging).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); ``workers`` is ignored.
        Workers need vservo installed; they return records to this process, which writes
        them (``keep_results`` needs a folder shared with the workers).
    retry_failed : bool
        Also redo runs whose status is ``failed`` (default: finished runs are never redone).
    max_runs : int, optional
        Stop after this many new runs (for tests and benchmarks).
    security : distributed.Security, optional
        Credentials for ``scheduler`` (default: Dask's configuration).
    """
    out = make_folder(out)
    with lock_folder(out):
        return _run_locked(
            sweep,
            out,
            (workers, scheduler, security),
            force,
            retry_failed,
            progress,
            plot,
            max_runs,
        )


def _run_locked(
    sweep: Sweep,
    out: Path,
    cluster: tuple[int | None, str | None, Any],
    force: bool,
    retry_failed: bool,
    progress: TextIO | None,
    plot: bool,
    max_runs: int | None,
) -> SweepReport:
    _prepare_out(sweep, out, force)
    start = time.perf_counter()
    index_path = out / "index.jsonl"
    index = read_index(index_path)
    torn = index_path.is_file() and index_path.stat().st_size > 0
    if torn:
        with open(index_path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            torn = fh.read(1) != b"\n"
    with open(index_path, "a") as fh:
        if torn:  # a line cut by a crash: end it so the next line starts clean
            fh.write("\n")
        _recover(out, index, fh)
    if retry_failed:
        index = {k: r for k, r in index.items() if r.get("status") != "failed"}
    total = sweep.n_runs()
    skipped = len(index)
    bundle = {
        "base_label": sweep.base_label,
        "variants": sweep.variants,
        "parameters": sweep.parameters,
        "seed_path": sweep.seed_path,
        "results_dir": str((out / "results").resolve()) if sweep.keep_results else None,
    }
    done_ids = set(index)
    del index  # the coordinator keeps only ids while running; rows are re-read at the end
    pending = (t for t in sweep.tasks() if t["run_id"] not in done_ids)
    if max_runs is not None:
        pending = itertools.islice(pending, max_runs)
    invalid = _invalid_variants(sweep, bundle)
    bar = SweepProgress(total, skipped, progress)
    n_workers = 0

    def dispatch(fh) -> Iterator[dict[str, Any]]:
        """The tasks to run; those of a variant the coordinator found invalid are recorded
        as failed here, never sent to a worker."""
        for task in pending:
            if task["variant"] in invalid:
                store(_failure(task, invalid[task["variant"]]), fh)
            else:
                yield task

    def store(record: dict[str, Any], fh) -> None:
        _atomic_write(out / "runs" / f"{record['run_id']}.json", json.dumps(record) + "\n")
        fh.write(json.dumps(index_row(record)) + "\n")
        fh.flush()
        bar.update(record)

    with open(index_path, "a") as fh:
        if cluster[0] == 0 and cluster[1] is None:
            for task in dispatch(fh):
                store(run_task(bundle, task), fh)
        else:
            n_workers = _run_dask(bundle, dispatch(fh), cluster, lambda r: store(r, fh))
    summary = summarize_sweep(sweep, out, plot=plot)
    return SweepReport(
        out=out,
        total=total,
        skipped=skipped,
        ran=bar.new,
        failed=bar.failed,
        wall_time=time.perf_counter() - start,
        workers=n_workers,
        summary=summary,
    )


def _failure(task: dict[str, Any], message: str) -> dict[str, Any]:
    """The record of a task that failed without a result."""
    keys = ("index", "run_id", "variant", "point", "sample", "seed", "params")
    return _jsonable(
        {
            **{k: task[k] for k in keys},
            "status": "failed",
            "message": message,
            "metrics": {"success": False},
        }
    )


def _invalid_variants(sweep: Sweep, bundle: dict[str, Any]) -> dict[str, str]:
    """Variants whose config (before any swept parameter acts) is invalid, validated here on
    the coordinator before anything reaches a worker, with their error messages. (A config
    naming ``type: package.module:Class`` imports that module here too.)"""
    from vservo.experiment import experiment_from_dict

    invalid = {}
    for name, cfg in sweep.variants.items():
        try:
            experiment_from_dict(copy.deepcopy(cfg), bundle["base_label"])
        except Exception as exc:  # recorded as the variant's failure, like run_task does
            invalid[name] = _message(exc)
    return invalid


def _run_dask(
    bundle: dict[str, Any],
    pending: Iterator[dict[str, Any]],
    cluster: tuple[int | None, str | None, Any],
    store: Callable[[dict[str, Any]], None],
) -> int:
    from distributed import as_completed

    with dask_client(*cluster) as client:
        n_workers = len(client.scheduler_info()["workers"]) or 1
        bundle_future = client.scatter(bundle, broadcast=True)
        token = os.urandom(4).hex()
        limit = 2 * n_workers + 2  # bounded in-flight futures: flat memory in the coordinator
        tasks: dict[Any, dict[str, Any]] = {}
        queue = as_completed()

        def submit() -> bool:
            task = next(pending, None)
            if task is None:
                return False
            fut = client.submit(run_task, bundle_future, task, key=f"run-{token}-{task['run_id']}")
            tasks[fut] = task
            queue.add(fut)
            return True

        for _ in range(limit):
            if not submit():
                break
        for fut in queue:
            task = tasks.pop(fut)
            try:
                record = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory, ...)
                record = _failure(task, f"worker lost: {_message(exc)}")
            fut.release()
            store(record)
            submit()
        return n_workers


# ----------------------------------------------------------------------------- summary
def _quantiles(values: list[float]) -> dict[str, float | None]:
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if not arr.size:
        return {"n": 0, "median": None, "p10": None, "p90": None, "max": None}
    p10, med, p90 = np.percentile(arr, [10, 50, 90])
    return {
        "n": int(arr.size),
        "median": float(med),
        "p10": float(p10),
        "p90": float(p90),
        "max": float(arr.max()),
    }


def _regions(xs: list[float], ok: list[bool]) -> list[list[float]]:
    """Maximal runs of consecutive successful grid values, as [first, last]."""
    regions: list[list[float]] = []
    for x, good in sorted(zip(xs, ok, strict=True)):
        if good and regions and regions[-1][2]:
            regions[-1][1] = x
        elif good:
            regions.append([x, x, True])
        elif regions:
            regions[-1][2] = False
    return [[a, b] for a, b, _ in regions]


def summarize_sweep(sweep: Sweep, out: Path, plot: bool = True) -> dict[str, Any]:
    """Success rates, metric quantiles and success regions per variant, from the index."""
    rows = sorted(read_index(out / "index.jsonl").values(), key=lambda r: r["index"])
    _write_index_csv(rows, out / "index.csv")
    grid = sweep.grid_parameters
    xparam = grid[0].name if grid else None
    summary: dict[str, Any] = {
        "name": sweep.name,
        "runs": sweep.n_runs(),
        "finished": len(rows),
        "x_parameter": xparam,
        "variants": {},
    }
    for vname in sweep.variants:
        vrows = [r for r in rows if r["variant"] == vname]
        if not vrows:
            continue
        entry: dict[str, Any] = {
            "runs": len(vrows),
            "success_rate": sum(r["success"] for r in vrows) / len(vrows),
            "failed": sum(r["status"] == "failed" for r in vrows),
            "stopped": sum(r["status"] == "stopped" for r in vrows),
        }
        for key in ("rms_exy_window", "rms_ea_window", "settling_time", "wall_time"):
            entry[key] = _quantiles([r.get(key) for r in vrows])
        if xparam is not None:
            by_x: dict[float, list[dict]] = {}
            for r in vrows:
                by_x.setdefault(r["params"][xparam], []).append(r)
            xs = sorted(by_x)
            rate = [sum(r["success"] for r in by_x[x]) / len(by_x[x]) for x in xs]
            entry["success_by_x"] = dict(zip(map(str, xs), rate, strict=True))
            entry["success_region"] = _regions(xs, [r == 1.0 for r in rate])
            completed = [all(r["status"] == "ok" for r in by_x[x]) for x in xs]
            entry["completed_region"] = _regions(xs, completed)
        reasons: dict[str, int] = {}
        for r in vrows:
            if r["status"] != "ok":
                key = _reason_class(r.get("message") or "")
                reasons[key] = reasons.get(key, 0) + 1
        entry["stop_reasons"] = reasons
        summary["variants"][vname] = entry
    if grid:
        summary["grid"] = [p.name for p in grid]
        summary["points"] = _by_point(rows, summary["grid"])
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1) + "\n")
    (out / "summary.md").write_text(_summary_markdown(summary))
    if plot and rows:
        plot_sweep(sweep, rows, out)
    return summary


def _by_point(rows: list[dict[str, Any]], names: list[str]) -> list[dict[str, Any]]:
    """Per grid point (in task order) and variant: runs, converged, ran to the end."""
    points: dict[str, dict[str, Any]] = {}
    for r in rows:
        at = {name: r["params"][name] for name in names}
        point = points.setdefault(json.dumps(at), {"at": at, "variants": {}})
        cell = point["variants"].setdefault(
            r["variant"], {"runs": 0, "converged": 0, "completed": 0}
        )
        cell["runs"] += 1
        cell["converged"] += bool(r["success"])
        cell["completed"] += r["status"] == "ok"
    return list(points.values())


def _reason_class(message: str) -> str:
    """A stop reason without its time stamp and numbers, for counting."""
    text = message.split(" at t = ")[0]
    return text.split(" (")[0][:80]


def _write_index_csv(rows: list[dict[str, Any]], path: Path) -> None:
    pnames: list[str] = []
    for r in rows:
        pnames += [p for p in r.get("params", {}) if p not in pnames]
    head = ["run_id", "variant", "seed", "status", "success", *pnames, *INDEX_FIELDS, "message"]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for r in rows:
            w.writerow(
                [r.get("run_id"), r.get("variant"), r.get("seed"), r.get("status"), r["success"]]
                + [r.get("params", {}).get(p) for p in pnames]
                + [r.get(k) for k in INDEX_FIELDS]
                + [r.get("message") or ""]
            )
    os.replace(tmp, path)


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "–" if v is None else format(v, spec)


def _grid_value(v: Any) -> str:
    return format(v, "g") if isinstance(v, int | float) and not isinstance(v, bool) else str(v)


def _summary_markdown(summary: dict[str, Any]) -> str:
    lines = [
        f"# Sweep {summary['name']}",
        "",
        f"{summary['finished']}/{summary['runs']} runs finished.",
        "",
        "| variant | runs | success | failed | stopped | RMS ‖e_xy‖ win median [p10, p90] px"
        " | settle median [s] | success region | ran-to-the-end region |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    x = summary.get("x_parameter")
    for name, e in summary["variants"].items():
        q = e["rms_exy_window"]
        region, done = (
            (
                ", ".join(f"[{a:g}, {b:g}]" for a, b in e.get(key, [])) or "none"
                for key in ("success_region", "completed_region")
            )
            if x
            else ("–", "–")
        )
        lines.append(
            f"| {name} | {e['runs']} | {100 * e['success_rate']:.0f} % | {e['failed']} | "
            f"{e['stopped']} | {_fmt(q['median'])} [{_fmt(q['p10'])}, {_fmt(q['p90'])}] | "
            f"{_fmt(e['settling_time']['median'])} | {region} | {done} |"
        )
    if x:
        lines += [
            "",
            f"Success region: maximal intervals of `{x}` (grid values) where every run converged "
            "(reached the final time with window RMS ‖e_xy‖ ≤ 1 px and |e_a| ≤ 0.5 px²); "
            "ran-to-the-end: where no run stopped early (bounded, possibly not converged).",
        ]
    if summary.get("points"):
        names, variants = summary["grid"], list(summary["variants"])
        lines += [
            "",
            "By grid point — converged / ran to the end / runs:",
            "",
            "| " + " | ".join(names + variants) + " |",
            "|" + "---|" * (len(names) + len(variants)),
        ]
        for point in summary["points"]:
            cells = [point["variants"].get(v) for v in variants]
            lines.append(
                "| "
                + " | ".join(
                    [_grid_value(point["at"][n]) for n in names]
                    + [
                        f"{c['converged']} / {c['completed']} / {c['runs']}" if c else "–"
                        for c in cells
                    ]
                )
                + " |"
            )
    lines += ["", "Stop reasons (non-ok runs):", ""]
    for name, e in summary["variants"].items():
        if e["stop_reasons"]:
            reasons = "; ".join(f"{k} ×{n}" for k, n in e["stop_reasons"].items())
            lines.append(f"- {name}: {reasons}")
    return "\n".join(lines) + "\n"


def _score(row: dict[str, Any]) -> float:
    """1 converged, 0.5 ran to the end without converging, 0 stopped early or failed."""
    if row["success"]:
        return 1.0
    return 0.5 if row["status"] == "ok" else 0.0


def plot_sweep(sweep: Sweep, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``success_region.png`` (first grid parameter × variant), box plot and histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    names = [v for v in sweep.variants if any(r["variant"] == v for r in rows)]
    grid = sweep.grid_parameters
    if grid:
        x = grid[0].name
        fig, ax = plt.subplots(figsize=(10, 0.6 * len(names) + 1.8))
        for j, v in enumerate(names):
            by_x: dict[float, list[dict]] = {}
            for r in rows:
                if r["variant"] == v:
                    by_x.setdefault(r["params"][x], []).append(r)
            xs = sorted(by_x)
            score = [np.mean([_score(rr) for rr in by_x[k]]) for k in xs]
            failed = [any(rr["status"] == "failed" for rr in by_x[k]) for k in xs]
            colors = ["0.6" if f else plt.cm.RdYlGn(c) for c, f in zip(score, failed, strict=True)]
            ax.scatter(xs, [j] * len(xs), c=colors, s=120, marker="s", edgecolors="k", lw=0.3)
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.invert_yaxis()  # the file's first variant on top
        ax.set_xlabel(f"{x} [{grid[0].unit}]" if grid[0].unit else x)
        ax.set_title(
            "green: converged, yellow: ran to the end without converging, "
            "red: stopped early (diverged / singular), grey: error",
            fontsize=9,
        )
        ax.grid(alpha=0.3, axis="x")
        fig.tight_layout()
        paths.append(out / "success_region.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    data = []
    for v in names:
        vals = [r.get("rms_exy_window") for r in rows if r["variant"] == v]
        data.append([max(val, 1e-6) for val in vals if val is not None and math.isfinite(val)])
    if any(data):
        fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(names)), 4))
        ax.boxplot([d or [np.nan] for d in data])
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20, fontsize=8, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel("RMS ‖e_xy‖ over the window [px]")
        ax.grid(alpha=0.3, which="both")
        fig.tight_layout()
        paths.append(out / "rms_exy_box.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(7, 4))
        allv = [v for d in data for v in d]
        bins = np.logspace(np.log10(min(allv)), np.log10(max(allv)) + 1e-9, 30)
        for v, d in zip(names, data, strict=True):
            if d:
                ax.hist(d, bins=bins, histtype="step", label=v)
        ax.set_xscale("log")
        ax.set_xlabel("RMS ‖e_xy‖ over the window [px]")
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(out / "rms_exy_hist.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def print_summary(summary: dict[str, Any], stream: TextIO = sys.stdout) -> None:
    """The per-variant success rates and regions on the terminal."""
    for name, e in summary["variants"].items():
        reg = ""
        for key, label in (("success_region", "converged"), ("completed_region", "ran to end")):
            if key in e:
                reg += f"  {label}: " + (", ".join(f"[{a:g}, {b:g}]" for a, b in e[key]) or "none")
        stream.write(
            f"  {name}: {e['runs']} runs, success {100 * e['success_rate']:.0f} %, "
            f"{e['failed']} failed, {e['stopped']} stopped{reg}\n"
        )
