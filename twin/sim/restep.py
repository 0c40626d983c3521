"""Repeating a control period after a brake breakaway: the brake's ``Stepper``s.

When a locked brake's torque exceeded its rating in a period, ``twin.rig.brake.Brake``
switches that variant to slipping and has the period stepped again from its start, so
the brake never holds more than its rating.  The state a step advances (time, qpos,
qvel, warm start, ...: ``twin.rig.brake.STEPPED_STATE``) is saved at each period start
while a brake is locked; the period's inputs (ctrl, qfrc_applied, eq_active) stay as
they are.  A step is a function of that state and the variant's model, so a redone
variant is bit-identical alone, in a batch and in the dm_control environment.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twin.rig.brake import STEPPED_STATE
from twin.sim.monitor import RunMonitor


class BatchRestep:
    """Saves the state each period starts from; steps a period again for some variants.

    The brake's :class:`twin.rig.brake.Stepper` on ``mujoco.batch``: ``save`` copies the
    state rows (one copy, only while a brake is locked); ``redo`` restores what a step
    advances (time, qpos, qvel, warm start, ...; the period's inputs stay) for the given
    variants and steps them again.  A step is a function of the row and the model, so a
    redone variant is bit-identical alone and in a batch.

    Args:
        batch: The batch.
        substeps: Physics steps per period.
        monitor: Fails a variant whose repeated step raises.
        rate: Sample rate [Hz].
    """

    def __init__(
        self, batch: mjbatch.Batch, substeps: int, monitor: RunMonitor, rate: float
    ) -> None:
        self.batch, self.substeps, self.monitor, self.rate = batch, substeps, monitor, rate
        state = batch.state
        self.saved = state.copy()
        cols: list[int] = []
        for bit, name in _STATE_NAMES.items():
            if not bit & STEPPED_STATE:
                continue
            view = batch.bind(name)
            width = view[0].size if view.ndim > 1 else 1
            if width:
                start = (view.ctypes.data - state.ctypes.data) // state.itemsize
                cols.extend(range(start, start + width))
        self.cols = np.array(cols, dtype=np.intp)

    def save(self) -> None:
        """Copies the state rows (the state the next period starts from)."""
        np.copyto(self.saved, self.batch.state)

    def redo(self, ids: np.ndarray, t: float) -> None:
        """Restores variants ``ids`` to the saved state and steps period ``t`` [s] again."""
        ids = ids[self.monitor.alive[ids]]
        if not ids.size:
            return
        rows = np.ix_(ids, self.cols)
        self.batch.state[rows] = self.saved[rows]
        try:
            self.batch.step(ids=ids, nstep=self.substeps)
        except mjbatch.SimulationError as err:
            bad = np.zeros(len(self.monitor.alive), dtype=bool)
            bad[err.ids] = True
            k = round(t * self.rate) + 1
            message = f"MuJoCo error: {self.batch.error(int(err.ids[0]))}"
            self.monitor.fail(bad, k / self.rate, message, k)


#: MjData field of each state component (those a step advances are restored).
_STATE_NAMES = {
    int(mujoco.mjtState.mjSTATE_TIME): "time",
    int(mujoco.mjtState.mjSTATE_QPOS): "qpos",
    int(mujoco.mjtState.mjSTATE_QVEL): "qvel",
    int(mujoco.mjtState.mjSTATE_ACT): "act",
    int(mujoco.mjtState.mjSTATE_HISTORY): "history",
    int(mujoco.mjtState.mjSTATE_WARMSTART): "qacc_warmstart",
    int(mujoco.mjtState.mjSTATE_PLUGIN): "plugin_state",
    int(mujoco.mjtState.mjSTATE_PLASTIC): "plastic",
}


class DataRestep:
    """The brake's ``Stepper`` on one MjData (the dm_control environment).

    ``mj_getState`` / ``mj_setState`` of what a step advances, then the period's physics
    steps again.
    """

    def __init__(self, physics: Any, substeps: int) -> None:
        self.physics, self.substeps = physics, substeps
        self.m, self.d = physics.model.ptr, physics.data.ptr
        self.saved = np.zeros(mujoco.mj_stateSize(self.m, STEPPED_STATE))

    def save(self) -> None:
        """Saves the state the next period starts from."""
        mujoco.mj_getState(self.m, self.d, self.saved, STEPPED_STATE)

    def redo(self, ids: np.ndarray, t: float) -> None:
        """Restores the saved state and steps the period again (``ids`` is [0])."""
        mujoco.mj_setState(self.m, self.d, self.saved, STEPPED_STATE)
        self.physics.step(self.substeps)
