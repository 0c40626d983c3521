"""Digital twin of the passive-jointed two-link arm (MuJoCo).

Subpackages by concern: ``plant`` (the arm: parameters, analytic dynamics, options, MJCF),
``rig`` (sensors, D/A, brake, disturbance), ``sim`` (the loop, monitor, log, ``simulate``,
dm_control environment), ``scenarios`` (the paper's experiments, parameters, metrics,
claims), ``sweeps``, ``viz`` (Rerun and matplotlib), ``cli``; ``controllers`` (numpy only)
and ``models`` (the MJCF files).  The names below load lazily, so a controller can import
the analytic model (``twin.plant.nominal``, ``twin.plant.dynamics``) without MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ArmParams": "twin.plant.params",
    "PlantConfig": "twin.plant.config",
    "ideal_config": "twin.plant.config",
    "Event": "twin.sim.log",
    "Log": "twin.sim.log",
    "PhysicsError": "twin.sim.log",
    "SimResult": "twin.sim.log",
    "simulate": "twin.sim.simulate",
    "Goal": "twin.sim.goal",
    "Fault": "twin.rig.faults",
    "ControllerError": "twin.sim.contract",
    "NOMINAL": "twin.plant.nominal",
    "arm_params": "twin.plant.mjcf",
    "build_model": "twin.plant.mjcf",
    "resolve": "twin.plant.mjcf",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'twin' has no attribute {name!r}")
