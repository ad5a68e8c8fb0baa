"""One plug-in mechanism for every family: controllers, kinematic and dynamic regressors,
integrators, point-target feature models, sweep effects.

A :class:`Registry` maps names to classes of one family. A name given in a config resolves,
in order:

1. a name registered with :meth:`Registry.register` (the built-ins register themselves, as a
   decorator or a call);
2. an entry point of the family's group (e.g. ``vservo.dynamic_regressors``) of an
   installed package, loaded lazily on first use: a broken plugin gives a clear error naming it and
   never breaks ``import vservo``;
3. ``package.module:Class``, the only code a config file can name.

An unknown name gets a did-you-mean error listing the valid ones; a class outside the
family's base is refused. :meth:`Registry.build` makes an object from a config spec
(``"name"`` or ``{type: name, **options}``) with the same errors for options.

The families, each with its registry and entry-point group:

* kinematic and dynamic loops: ``vservo.controllers.registry.CONTROLLERS["kinematic"]`` and
  ``["dynamic"]``, group ``vservo.controllers`` (shared; each keeps its base class);
* kinematic regressors: ``vservo.model.kinematic_regressors.KINEMATIC_REGRESSORS``, group
  ``vservo.kinematic_regressors``;
* dynamic regressors: ``vservo.model.dynamic_regressors.DYNAMIC_REGRESSORS``, group
  ``vservo.dynamic_regressors``;
* integrators: ``vservo.simulation.integrators.INTEGRATORS``, group ``vservo.integrators``;
* point-target feature models: ``vservo.model.features.FEATURE_MODELS``, group
  ``vservo.feature_models``;
* sweep effects: ``vservo.experiments.sweep.effects.EFFECTS``, group ``vservo.sweep_effects``.

Camera and target mounts are not a family: a mount is a frame of the robot's model and a fixed
pose in it, so a new way of carrying a camera (a pan-tilt head, a second arm) is a URDF, which
every config already accepts.

This module imports nothing of vservo, so every family's module can hold its registry.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Generic, TypeVar

if TYPE_CHECKING:
    from importlib import metadata

__all__ = ["PluginError", "Registry", "did_you_mean"]

T = TypeVar("T")


class PluginError(ValueError):
    """A name, a spec or its options cannot be resolved in a family."""


def did_you_mean(name: str, choices: list[str]) -> str:
    """``" Did you mean 'x'?"`` for the closest of ``choices``, or ``""``."""
    close = difflib.get_close_matches(str(name), choices, n=1)
    return f" Did you mean {close[0]!r}?" if close else ""


class Registry(Generic[T]):
    """Names → classes of one family (module docstring).

    Parameters
    ----------
    what : str
        The family, for messages (e.g. ``"dynamic regressor"``).
    base : type
        Every member subclasses it.
    group : str
        The entry-point group installed packages add members through.
    error : type, optional
        The ``ValueError`` subclass raised (default :class:`PluginError`).
    """

    def __init__(
        self, what: str, base: type[T], group: str, error: type[ValueError] = PluginError
    ) -> None:
        self.what, self.base, self.group, self.error = what, base, group, error
        self._members: dict[str, type[T]] = {}

    def register(self, name: str, cls: type[T] | None = None) -> Any:
        """Register ``cls`` under ``name`` (returns ``cls``), or, without ``cls``, a class
        decorator doing it."""
        if cls is None:
            return lambda c: self.register(name, c)
        if not (inspect.isclass(cls) and issubclass(cls, self.base)):
            raise self.error(f"{cls!r} must subclass {self.base.__name__} to be a {self.what}")
        self._members[name] = cls
        return cls

    def available(self) -> dict[str, type[T]]:
        """The registered members, by name (entry points are listed by :meth:`names`)."""
        return dict(self._members)

    def entry_points(self) -> dict[str, metadata.EntryPoint]:
        """The installed packages' entry points of this family's group, by name (not
        loaded)."""
        from importlib import metadata  # ≈ 15 ms to import: only when a name is not registered

        return {ep.name: ep for ep in metadata.entry_points(group=self.group)}

    def names(self) -> list[str]:
        """Every name this family resolves without a ``module:Class``: registered, then
        installed plugins (not loaded)."""
        plugins = [n for n in sorted(self.entry_points()) if n not in self._members]
        return sorted(self._members) + plugins

    def resolve(self, name: str) -> type[T]:
        """The class for ``name`` (registered, an entry point, or ``module:Class``)."""
        if not isinstance(name, str):
            raise self.error(f"a {self.what} is named by a string, got {name!r}")
        if name in self._members:
            cls = self._members[name]
        elif name in (eps := self.entry_points()):
            try:
                cls = eps[name].load()
            except Exception as exc:  # a broken plugin must not take the framework down
                raise self.error(
                    f"plugin {self.what} {name!r} ({eps[name].value}) failed to load: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
        elif ":" in name:
            module_name, _, attr = name.partition(":")
            try:
                cls = getattr(importlib.import_module(module_name), attr)
            except (ImportError, AttributeError) as exc:
                raise self.error(f"cannot import {name!r}: {exc}") from exc
        else:
            choices = self.names()
            close = difflib.get_close_matches(name, choices, n=3)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise self.error(
                f"unknown {self.what} {name!r}.{hint} Valid: {', '.join(choices)}, "
                "or 'package.module:Class'."
            )
        if not (inspect.isclass(cls) and issubclass(cls, self.base)):
            raise self.error(f"{name!r} is not a {self.base.__name__} subclass")
        return cls

    def build(self, spec: Any, *args: Any, skip: tuple[str, ...] = ()) -> T:
        """``resolve(type)(*args, **options)`` from ``spec``: a name, or
        ``{"type": name, **options}``; ``skip`` names the constructor arguments ``args``
        fill (they are not options). Errors name the unknown type or option and the valid
        ones."""
        if isinstance(spec, str):
            kind, options = spec, {}
        elif isinstance(spec, dict):
            if "type" not in spec:
                raise self.error(
                    f"{self.what} spec {spec!r} has no 'type'; valid types: "
                    f"{', '.join(self.names())}"
                )
            options = dict(spec)
            kind = options.pop("type")
        else:
            raise self.error(
                f"{self.what} spec must be a type name or a dict with 'type', got {spec!r}"
            )
        cls = self.resolve(kind)
        valid = [n for n in inspect.signature(cls).parameters if n not in skip]
        for name in options:
            if name not in valid:
                raise self.error(
                    f"unknown option {name!r} for {self.what} {kind!r}."
                    f"{did_you_mean(name, valid)} Valid options: {', '.join(valid) or 'none'}"
                )
        return cls(*args, **options)

    def describe(self, summary: Callable[[type[T]], Any]) -> dict[str, Any]:
        """``{name: summary(cls)}`` of the registered members (for listings)."""
        return {name: summary(cls) for name, cls in self._members.items()}
