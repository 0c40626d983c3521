"""Digital twin of the passive-jointed two-link arm (MuJoCo).

Subpackages by layer, lowest first (each imports only its own and lower ones; docs/layout.md
"Layers", tests/test_layers.py): ``models`` (the arm descriptions, the generated MJCF) and
``fileio`` (atomic writes, JSON); ``plant`` (the arm: descriptions, parameters, analytic
dynamics, options, generated model); ``rig`` (sensors, D/A, the brake's lock, slip and
re-lock, faults, timing, disturbances, the per-sample frame, rig logs, comparison in
counts) beside ``controllers`` (numpy control laws on the analytic
model); ``sim`` (the batched loop, monitor, log, ``simulate``, a run as a rig log);
``scenarios`` (the paper's experiments, run parameters, plant file, metrics, claims, the
dm_control environment); the tools ``viz`` (Rerun and matplotlib), ``calibration`` (replay
and fit against rig logs), ``sweeps`` (grid and Monte Carlo, local or Ray) and ``score``
(the robustness scorecard); ``cli`` (the ``twin`` command).  The names below load lazily,
so a controller can import the analytic model (``twin.plant.nominal``,
``twin.plant.dynamics``) without MuJoCo.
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
