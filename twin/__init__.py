"""Digital twin of the passive-jointed two-link arm (MuJoCo).

Submodules that need no MuJoCo (``twin.params``, ``twin.dynamics``, ``twin.config``,
``twin.metrics``, ...) import without it: the names below load lazily, so a controller
can use the analytic model without pulling in the simulator.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ArmParams": "twin.params",
    "PlantConfig": "twin.config",
    "ideal_config": "twin.config",
    "Event": "twin.log",
    "Log": "twin.log",
    "PhysicsError": "twin.log",
    "SimResult": "twin.log",
    "simulate": "twin.loop",
    "arm_params": "twin.model",
    "build_model": "twin.model",
    "resolve": "twin.model",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'twin' has no attribute {name!r}")
