"""Where a config value lives, for error messages: :class:`ConfigError` and :class:`Section`.

Every config error names the file, the key path and what is valid, e.g.
``paper.yaml: kinematic_loop.params.K_k: must be positive definite``; a :class:`Section` is a
mapping of a config file with its key path, whose accessors raise such errors. A number key
with a physical range (``camera.focal``, ``simulation.dt``, …) is read with its :class:`Range`,
so a value outside it (``1e-300``, ``1e9``) is refused with the range, before it reaches the
model as an overflow or a run that never ends.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ConfigError", "Range", "Section", "shorten"]


class ConfigError(ValueError):
    """An experiment file is invalid; the message says where and what is valid."""


def shorten(text: str, limit: int = 200) -> str:
    """``text`` cut to ``limit`` characters (an error message never echoes a huge value)."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


@dataclass(frozen=True)
class Range:
    """The sane interval ``[low, high]`` of a number key, in ``unit`` (a documented bound: a
    value outside it is refused at parse time with the range in the message)."""

    low: float
    high: float
    unit: str

    def __str__(self) -> str:
        return f"[{self.low:g}, {self.high:g}] {self.unit}"

    def __contains__(self, value: float) -> bool:
        return self.low <= value <= self.high


def _digits(value: int) -> str:
    """An integer too large for a float, described without echoing it."""
    return f"an integer of {len(str(abs(value)))} digits"


@dataclass
class Section:
    """A mapping inside a config file, with its key path for error messages."""

    data: dict[str, Any]
    path: str
    file: str

    @classmethod
    def of(cls, parent: Section | None, value: Any, key: str, file: str) -> Section:
        path = key if parent is None or not parent.path else f"{parent.path}.{key}"
        if not isinstance(value, dict):
            raise ConfigError(f"{file}: {path}: expected a mapping, got {type(value).__name__}")
        return cls(value, path, file)

    def where(self, key: str) -> str:
        return f"{self.file}: {self.path + '.' if self.path else ''}{key}"

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(f"{self.where(shorten(str(key), 80))}: {shorten(message, 300)}")

    def check_keys(self, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
        valid = required + optional
        for key in self.data:
            if key not in valid:
                close = difflib.get_close_matches(str(key), valid, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise self.error(str(key), f"unknown key.{hint} Valid keys: {', '.join(valid)}")
        for key in required:
            if key not in self.data:
                raise self.error(key, "missing (required)")

    def section(self, key: str, default: dict | None = None) -> Section:
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing (required)")
        return Section.of(self, value, key, self.file)

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)

    def number(
        self,
        key: str,
        default: float | None = None,
        positive: bool = False,
        within: Range | None = None,
    ) -> float:
        """``key`` as a finite float (> 0 if ``positive``; in ``within`` if given)."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing (required)")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an int beyond ±1.8e308 (a config given as a mapping)
            raise self.error(key, f"must be finite, got {_digits(value)}") from None
        if not np.isfinite(value):
            raise self.error(key, f"must be finite, got {value}")
        if positive and value <= 0.0:
            raise self.error(key, f"must be > 0, got {value}")
        if within is not None and value not in within:
            raise self.error(key, f"must be in {within}, got {value:g}")
        return value

    def vector(
        self,
        key: str,
        size: int | None = None,
        default: Any = None,
        within: Range | None = None,
    ) -> np.ndarray:
        """``key`` as a 1-D float array (of ``size`` entries if given; each in ``within``)."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing (required)")
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise self.error(key, f"expected a list of numbers, got {value!r}") from None
        if arr.ndim != 1 or (size is not None and arr.size != size):
            want = f"{size} numbers" if size is not None else "a list of numbers"
            raise self.error(key, f"expected {want}, got {value!r}")
        if not np.all(np.isfinite(arr)):
            raise self.error(key, f"must be finite, got {value!r}")
        if within is not None and not all(x in within for x in arr.tolist()):
            raise self.error(key, f"each must be in {within}, got {arr.tolist()}")
        return arr

    def choice(self, key: str, choices: tuple[str, ...], default: str | None = None) -> str:
        value = self.data.get(key, default)
        if value not in choices:
            raise self.error(key, f"{value!r} is not one of: {', '.join(choices)}")
        return value
