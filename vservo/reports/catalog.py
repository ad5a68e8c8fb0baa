"""What is available: controllers per loop, parameterizations, robots and shipped configs.

The data behind ``vservo list``; also usable from Python::

    >>> from vservo.reports.catalog import catalog
    >>> sorted(catalog()["controllers"])
    ['dynamic', 'kinematic']

Controllers come from the registry (:func:`vservo.controllers.registry.register`) and from installed
plugins (entry-point group ``vservo.controllers``; a plugin that fails to load is listed with
its error instead of breaking the listing). Each has its registered name, class, one-line
description (the first line of its docstring) and constructor parameters with defaults.
"""

from __future__ import annotations

import inspect
import json
import os
import tempfile
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import yaml

from vservo.controllers import registry
from vservo.controllers.base import Controller
from vservo.experiments.sweep.effects import EFFECTS
from vservo.model.dynamic_regressors import DYNAMIC_REGRESSORS
from vservo.model.features import FEATURE_MODELS
from vservo.model.kinematic_regressors import KINEMATIC_REGRESSORS
from vservo.model.robot import available_robots
from vservo.shipped import shipped_folder

__all__ = [
    "SECTIONS",
    "catalog",
    "check_cache_path",
    "check_robots",
    "controller_info",
    "format_catalog",
]

SECTIONS = ("controllers", "parameterizations", "robots", "configs")
REQUIRED = "<required>"


def _summary(obj: Any) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip().splitlines()[0].strip() if doc.strip() else ""


def controller_info(name: str, cls: type[Controller], origin: str = "builtin") -> dict[str, Any]:
    """Name, loop, class path, one-line description and ``{parameter: default}`` of a class.

    A parameter without a default has the value ``"<required>"``.
    """
    params = {}
    for pname, p in inspect.signature(cls.__init__).parameters.items():
        if pname == "self" or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        params[pname] = REQUIRED if p.default is inspect.Parameter.empty else p.default
    return {
        "name": name,
        "loop": cls.loop,
        "class": f"{cls.__module__}:{cls.__qualname__}",
        "description": _summary(cls),
        "params": params,
        "origin": origin,
    }


def _plugins() -> list[dict[str, Any]]:
    out = []
    for name, ep in sorted(registry.CONTROLLERS["kinematic"].entry_points().items()):
        try:
            cls = ep.load()
            if not (inspect.isclass(cls) and issubclass(cls, Controller) and cls.loop):
                raise TypeError(f"{ep.value} is not a controller class")
        except Exception as exc:  # a broken plugin is reported, never fatal
            out.append(
                {
                    "name": name,
                    "loop": "?",
                    "class": ep.value,
                    "description": f"plugin failed to load: {type(exc).__name__}: {exc}",
                    "params": {},
                    "origin": "plugin (broken)",
                }
            )
            continue
        out.append(controller_info(name, cls, origin=f"plugin ({ep.value})"))
    return out


def _configs() -> list[dict[str, str]]:
    out = []
    folder = shipped_folder("configs")
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if not entry.name.endswith(".yaml"):
            continue
        try:
            data = yaml.safe_load(entry.read_text()) or {}
            description = " ".join(str(data.get("description", "")).split())
        except yaml.YAMLError:
            data, description = {}, "(invalid YAML)"
        if "kinematic_loop" in data:
            kind = "run"
        elif "parameters" in data or "overrides" in data:
            kind = "sweep"
        elif "variants" in data:
            kind = "compare"
        else:
            kind = "?"
        out.append({"name": entry.name, "kind": kind, "description": description})
    return out


def catalog() -> dict[str, Any]:
    """Everything ``vservo list`` prints, as plain data (JSON-serializable except defaults)."""
    controllers: dict[str, list[dict[str, Any]]] = {"kinematic": [], "dynamic": []}
    for loop in controllers:
        for name, cls in sorted(registry.available(loop).items()):
            controllers[loop].append(controller_info(name, cls))
    for info in _plugins():
        controllers.setdefault(info["loop"], []).append(info)
    return {
        "controllers": controllers,
        "parameterizations": {
            "kinematic": KINEMATIC_REGRESSORS.describe(_summary),
            "dynamic": DYNAMIC_REGRESSORS.describe(_summary),
            "features": FEATURE_MODELS.describe(_summary),
            "effects": EFFECTS.describe(_summary),
        },
        "robots": available_robots(),
        "configs": _configs(),
    }


def _fmt_default(value: Any) -> str:
    if value is REQUIRED:
        return REQUIRED
    return repr(value)


def format_catalog(
    data: dict[str, Any], stream: TextIO, sections=SECTIONS, as_json: bool = False
) -> None:
    """Write the catalog (or the chosen ``sections``) as text or JSON."""
    if as_json:
        json.dump({k: data[k] for k in sections}, stream, indent=2, default=repr)
        stream.write("\n")
        return
    w = stream.write
    if "controllers" in sections:
        for loop, items in data["controllers"].items():
            w(f"{loop} controllers ({loop}_loop.type)\n")
            for info in items:
                origin = "" if info["origin"] == "builtin" else f"  [{info['origin']}]"
                w(f"  {info['name']:<24} {info['class']}{origin}\n")
                if info["description"]:
                    w(f"      {info['description']}\n")
                if info["params"]:
                    params = ", ".join(f"{k}={_fmt_default(v)}" for k, v in info["params"].items())
                    w(f"      params: {params}\n")
            w("\n")
    if "parameterizations" in sections:
        labels = {
            "kinematic": "kinematic parameterizations (kinematic_loop.params.parameterization)",
            "dynamic": "dynamic regressors (dynamic_loop.params.regressor)",
            "features": "point-target feature models (target.features)",
            "effects": "sweep effects (parameters.<name>.effect)",
        }
        for kind, items in data["parameterizations"].items():
            w(labels[kind] + "\n")
            for name, summary in items.items():
                w(f"  {name:<24} {summary}\n")
            w("\n")
    if "robots" in sections:
        w("robots (robot.source; or a URDF path)\n")
        for group, names in data["robots"].items():
            lines = textwrap.wrap(", ".join(names), 92)
            w(f"  {group}:\n" + "".join(f"    {line}\n" for line in lines))
        w("  (vservo list robots --check loads each and marks those vservo can servo)\n\n")
    if "configs" in sections:
        w("shipped configs (vservo run|compare|sweep <name>)\n")
        for cfg in data["configs"]:
            desc = cfg["description"]
            if len(desc) > 62:
                desc = desc[:59] + "..."
            w(f"  {cfg['name']:<28} {cfg['kind']:<8} {desc}\n")


CHECK_FORMAT = 1
"""Bumped when what ``vservo list robots --check`` records changes (part of the cache key)."""


def check_cache_path() -> Path:
    """Where ``vservo list robots --check`` keeps its answers: one JSON per example-robot-data,
    Pinocchio and vservo version, in ``$XDG_CACHE_HOME/vservo`` (default ``~/.cache/vservo``)."""
    from importlib.metadata import PackageNotFoundError, version

    import pinocchio as pin

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "none"

    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vservo"
    key = f"erd-{installed('example-robot-data')}_pin-{pin.__version__}"
    key += f"_vservo-{installed('vservo')}_v{CHECK_FORMAT}"
    return root / f"robots-check_{key}.json"


def check_robots(
    progress: Callable[[int, int, str], None] | None = None, use_cache: bool = True
) -> list[dict[str, Any]]:
    """``[{"name", "usable", "detail"}, ...]`` of every robot name, by
    :func:`vservo.experiments.starter.arm_status` (which runs each starter briefly).

    Shipped robots are checked every time (they are files of this checkout);
    example-robot-data's answers are read from :func:`check_cache_path` when it exists and
    written there otherwise (atomically: a temporary file in the same folder, then renamed, so
    an interrupted check leaves no half-written cache). ``progress(i, total, name)`` is called
    before each robot that is checked.
    """
    from vservo.experiments.starter import arm_status

    robots = available_robots()
    path = check_cache_path()
    cached: dict[str, dict[str, Any]] | None = None
    if use_cache and path.is_file():
        try:
            cached = {r["name"]: r for r in json.loads(path.read_text())}
        except (OSError, ValueError, KeyError, TypeError):
            cached = None
    erd = robots["example-robot-data"]
    todo = list(robots["shipped"]) + ([] if cached is not None else erd)
    fresh: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(todo):
        if progress is not None:
            progress(i + 1, len(todo), name)
        usable, detail = arm_status(name)
        fresh[name] = {"name": name, "usable": usable, "detail": detail}
    if cached is None or any(name not in cached for name in erd):
        cached = {name: fresh[name] for name in erd if name in fresh}
        if len(cached) == len(erd):
            _write_atomically(path, json.dumps(list(cached.values()), indent=1))
    return [fresh[name] for name in robots["shipped"]] + [cached[name] for name in erd]


def _write_atomically(path: Path, text: str) -> None:
    """``text`` into ``path`` through a temporary file renamed over it; an unwritable cache
    folder is not an error (the next check only takes its time again)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
