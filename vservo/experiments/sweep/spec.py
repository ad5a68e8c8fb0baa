"""Sweep files: their parameters, validation and the runs they enumerate.

:func:`load_sweep` reads and checks a sweep file (the format is in :mod:`vservo.experiments.sweep`)
into a
:class:`Sweep`, whose :meth:`Sweep.tasks` yields every run's task (variant, point, sample,
seed and parameter values) in index order.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vservo.experiments.compare import _top, merge_variants, resolve_base
from vservo.experiments.config import ConfigError
from vservo.experiments.section import Section, shorten
from vservo.experiments.spec import ExperimentSpec, check_path
from vservo.experiments.sweep.effects import EFFECTS
from vservo.simulation.results import _jsonable

SOURCES_GRID = ("values", "grid")
SOURCES_RANDOM = ("uniform", "normal", "loguniform", "integers")
TARGETS = ("effect", "set", "scale", "add")
MAX_SWEEP_RUNS = 1_000_000
"""Largest sweep accepted (runs), so a mistyped grid step is refused, not enumerated."""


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
    effect = None
    if isinstance(raw.get("effect"), str):
        try:
            effect = EFFECTS.resolve(raw["effect"])
        except ConfigError as exc:
            raise ConfigError(f"{where}.effect: {exc}") from None
    known = (*SOURCES_GRID, *SOURCES_RANDOM, *TARGETS, "variants", "unit")
    known += effect.options if effect is not None else ()  # the effect's own options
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
    unit = raw.get("unit")
    if effect is not None:
        unit = raw.get("unit", effect.unit)
        effect().check_options(Section(options, f"parameters.{name}", label))  # before any run
    elif target == "effect":
        raise ConfigError(f"{where}.effect: expected an effect name, got {arg!r}")
    else:
        if not isinstance(arg, str) or not arg:
            raise ConfigError(f"{where}.{target}: expected a config path like robot.q0[0]")
        check_path(arg, f"{where}.{target}")
    if unit is not None and not isinstance(unit, str):
        raise ConfigError(f"{where}.unit: expected text such as deg or px, got {unit!r}")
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
        _check_range(f"{where}.{source}", source, spec)
    return Parameter(name, source, spec, target, arg, options, only, unit)


MAX_WHOLE = 2**53
"""Largest magnitude of an ``integers: [lo, hi]`` bound (every whole number up to it is a
float and an int64)."""


def _check_range(where: str, source: str, spec: list[int | float]) -> None:
    """The two numbers of a random source, checked for its draw: finite; ``uniform`` and
    ``integers`` ``lo <= hi`` (``hi - lo`` finite; whole numbers within ±2⁵³ for
    ``integers``), ``loguniform`` ``0 < lo <= hi``, ``normal`` a standard deviation >= 0."""
    try:
        lo, hi = float(spec[0]), float(spec[1])
    except OverflowError:  # an int beyond ±1.8e308
        lo = hi = math.inf
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"{where}: expected two finite numbers, got {shorten(repr(spec))}")
    if source == "normal":
        if hi < 0:
            raise ConfigError(f"{where}: the standard deviation must be >= 0")
        return
    if source == "loguniform" and not 0 < lo <= hi:
        raise ConfigError(f"{where}: needs 0 < lo <= hi")
    if not lo <= hi:
        raise ConfigError(f"{where}: needs lo <= hi, got {spec!r}")
    if not math.isfinite(hi - lo):
        raise ConfigError(f"{where}: hi - lo overflows, got {spec!r}")
    if source == "integers" and not all(
        float(v).is_integer() and abs(v) <= MAX_WHOLE for v in spec
    ):
        raise ConfigError(f"{where}: expected two whole numbers within ±2^53, got {spec!r}")


@dataclass
class Sweep:
    """A loaded sweep file."""

    name: str
    source: str
    base_label: str
    variants: dict[str, ExperimentSpec]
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
        """Every run's task, lazily, in index order (see :mod:`vservo.experiments.sweep`)."""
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


def load_sweep(
    path: str | Path | dict[str, Any],
    label: str | None = None,
    *,
    changes: dict[str, Any] | None = None,
) -> Sweep:
    """Read and validate a sweep file (or a mapping and its ``label``); ``changes`` ``{path:
    value}`` are set in every variant (the CLI's ``--set``; they are part of the config hash,
    so a resume with other changes is refused)."""
    if isinstance(path, dict):
        data, label = path, label or "<dict>"
    else:
        from vservo.experiments.config import load_yaml

        data, label = load_yaml(path)
    top = _top(
        data,
        label,
        ("seed", "samples", "parameters", "seed_path", "keep_results", "common_draws"),
    )
    base_data, base_label = resolve_base(data["base"], label)
    _, variants = merge_variants(top, base_data, base_label, changes)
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
        check_path(seed_path, f"{label}: seed_path")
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
        raw={"sweep": data, "variants": {n: v.to_dict() for n, v in variants.items()}},
        common_draws=common,
    )
