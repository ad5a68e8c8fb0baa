"""What example-robot-data's loaders do not say: a name loaded as another robot, an SDF model
this Pinocchio cannot read.

:func:`loader_problem` is asked before a robot name is loaded (``robot.source`` in a config,
``vservo init``, ``vservo list robots --check``):

* **an alias.** ``example_robot_data.ROBOTS`` maps names to loader classes, and a class named
  for another robot of the table serves a name it is not for: in example-robot-data 5.0.0
  ``ur3`` maps to ``UR5Loader`` (``ur5_robot.urdf``: the UR5, 20.99 kg; ``ur3_limited`` is
  the UR3, 10.63 kg), and the name would silently give a UR5. The rule: the class's name
  without ``Loader``, lower-cased, is another key of the table whose loader is the same class.
* **an SDF model without SDFormat.** A loader with ``sdf_filename`` (``cassie``) needs
  Pinocchio built with SDFormat (``pinocchio.WITH_SDFORMAT``; the wheels on PyPI are not).
  Without it Pinocchio has no ``buildModelAndLegacyConstraintsFromSdf``, the loader catches
  the ``AttributeError`` and reports "Building SDF models require pinocchio >= 3.0.0", which
  is wrong for Pinocchio 3 and 4.
"""

from __future__ import annotations

import re

import pinocchio as pin

__all__ = ["loader_problem"]


def loader_problem(source: str) -> str | None:
    """Why the example-robot-data name ``source`` would not give the robot it names (module
    docs), as one sentence naming what to use instead, or None (also for any other source)."""
    if source.lower().endswith(".urdf"):
        return None
    import example_robot_data as erd

    robots = erd.ROBOTS
    loader = robots.get(source)
    if loader is None:
        return None
    named = re.sub(r"[^a-z0-9]", "", loader.__name__.removesuffix("Loader").lower())
    if named != source and robots.get(named) is loader:
        siblings = sorted(k for k in robots if k.startswith(source) and robots[k] is not loader)
        instead = f"; for the {source.upper()} use {' or '.join(map(repr, siblings))}"
        instead = instead if siblings else ""
        return (
            f"example-robot-data {_version(erd)} loads {source!r} with its {loader.__name__} "
            f"({loader.urdf_filename}): that is {named!r}, not {source!r}{instead} "
            f"(or {named!r} if you meant it)"
        )
    if getattr(loader, "sdf_filename", "") and not getattr(pin, "WITH_SDFORMAT", False):
        return (
            f"{source!r} is an SDF model ({loader.sdf_filename}) and this Pinocchio "
            f"({pin.__version__}) was built without SDFormat (pinocchio.WITH_SDFORMAT is False); "
            "example-robot-data reports that as 'requires pinocchio >= 3.0.0'. Use a Pinocchio "
            "built with SDFormat (e.g. conda-forge's) or a URDF of the robot"
        )
    return None


def _version(erd) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("example-robot-data")
    except PackageNotFoundError:
        return getattr(erd, "__version__", "(unknown version)")
