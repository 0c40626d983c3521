"""The one wiring of the rig around a simulation: frame, rig component and run monitor.

The batched engine (``twin.sim.engine``, on ``mujoco.batch``) and the dm_control
environment (``twin.scenarios.env``, on one ``MjData``) both call :func:`wire_rig`; they differ
only in the live arrays they hand in (``StateViews``, the warning counts) and in how a
control period is stepped again after a brake breakaway (their ``Stepper``).  So the
components, their hooks and the order they are built in cannot diverge between the two.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from twin.plant.arm import Arm, paper_arm
from twin.plant.config import PlantConfig
from twin.rig.brake import Stepper
from twin.rig.disturbances import Generators
from twin.rig.faults import Fault
from twin.rig.frame import Frame
from twin.rig.io import RigIO, StateViews
from twin.rig.layout import layout_of
from twin.sim.monitor import RunMonitor

#: The MjData fields of ``StateViews``, in its order.
VIEW_FIELDS = ("qpos", "qvel", "ctrl", "qfrc_applied", "eq_active", "qfrc_constraint")


@dataclasses.dataclass
class Rig:
    """A wired rig: the frame it writes, the component, the monitor that watches it."""

    frame: Frame
    io: RigIO
    monitor: RunMonitor


def wire_rig(
    configs: Sequence[PlantConfig],
    models: Sequence[mujoco.MjModel],
    views: StateViews,
    warnings: np.ndarray,
    stepper: Callable[[RunMonitor], Stepper],
    *,
    rngs: Sequence[np.random.Generator],
    loop_rngs: Sequence[np.random.Generator] | None,
    effect_rngs: Sequence[Generators] | None,
    faults: Sequence[Sequence[Fault]],
    models_changed: Callable[[], None] = lambda: None,
    arm: Arm | None = None,
) -> Rig:
    """Builds the frame, the rig component and the monitor of B arms and hooks them up.

    The brake reports its switches, slips and re-locks to the monitor, and repeats a
    breakaway period through ``stepper(monitor)``.  The caller then puts the initial
    state in once (``rig.io.reset``).

    Args:
        configs: B plant configs (one sample rate and substep count).
        models: B models (each keeps its own brake lock angle).
        views: The simulation's live (B, n) arrays.
        warnings: The live (B, n_warnings, 2) MuJoCo warning counts.
        stepper: Makes the brake's ``Stepper`` (it may fail variants through the monitor).
        rngs: B generators (tachometer noise).
        loop_rngs: B generators of the overruns (None: no config has them).
        effect_rngs: B generators of the robustness effects (None: no config has one).
        faults: B sequences of scheduled faults.
        models_changed: Called after the brake wrote lock angles or friction into models.
        arm: The arm (default: the paper's).
    """
    arm = arm or paper_arm()
    frame = Frame(len(configs), layout_of(arm))
    io = RigIO(
        configs,
        models,
        views,
        rngs,
        frame,
        models_changed,
        faults=faults,
        loop_rngs=loop_rngs,
        effect_rngs=effect_rngs,
        arm=arm,
    )
    h = io.h
    stops = [
        (arm.names[j], h.qpos[j], h.ranges[j], j) for j in range(arm.n) if h.ranges[j] is not None
    ]
    monitor = RunMonitor(
        len(configs),
        io.rate,
        stops,
        views.qvel,
        views.qpos,
        warnings,
        io.state,
        frame.true[arm.n :],
        first=arm.names[h.z_index],
    )
    io.brake.stepper = stepper(monitor)
    io.brake.on_event = monitor.brake_event
    return Rig(frame, io, monitor)
