"""Building a model object from a config spec: ``"name"`` or ``{type: name, **options}``.

Shared by the kinematic parameterizations and the dynamic regressors, so both give the same
errors: an unknown type lists the valid ones (with a did-you-mean), an unknown option names
itself and the constructor's valid options.
"""

from __future__ import annotations

import difflib
import inspect
from typing import Any

__all__ = ["build_from_spec"]


def _did_you_mean(name: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(name, choices, n=1)
    return f" Did you mean {close[0]!r}?" if close else ""


def build_from_spec(
    spec: Any, families: dict[str, type], what: str, error: type[ValueError], robot: Any
) -> Any:
    """``families[type](robot, **options)`` from ``spec``, or ``error`` saying what is wrong.

    Parameters
    ----------
    spec : str or dict
        A family name, or ``{"type": name, **options}``.
    families : dict
        Valid names → classes taking ``(robot, **options)``.
    what : str
        What is built, for messages (e.g. ``"kinematic regressor"``).
    error : type
        The ``ValueError`` subclass to raise.
    robot : Robot
        Passed as the first constructor argument.
    """
    valid_types = ", ".join(families)
    if isinstance(spec, str):
        kind, options = spec, {}
    elif isinstance(spec, dict):
        if "type" not in spec:
            raise error(f"{what} spec {spec!r} has no 'type'; valid types: {valid_types}")
        options = dict(spec)
        kind = options.pop("type")
    else:
        raise error(f"{what} spec must be a type name or a dict with 'type', got {spec!r}")
    if not isinstance(kind, str) or kind not in families:
        raise error(
            f"unknown {what} type {kind!r}.{_did_you_mean(str(kind), list(families))}"
            f" Valid types: {valid_types}"
        )
    cls = families[kind]
    valid = [name for name in inspect.signature(cls).parameters if name != "robot"]
    for name in options:
        if name not in valid:
            raise error(
                f"unknown option {name!r} for {what} {kind!r}.{_did_you_mean(str(name), valid)}"
                f" Valid options: {', '.join(valid) or 'none'}"
            )
    return cls(robot, **options)
