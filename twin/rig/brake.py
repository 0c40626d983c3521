"""The elbow brake of B simulations: the ``brake`` joint equality, with latency.

Engaging writes the elbow angle at the moment of engagement into the equality's data
(``eq_data[brake, 0]`` of that variant's model, relative to qpos0) and activates it
(``eq_active``, part of the simulation state); release deactivates it.  A command takes
effect at the first control sample at or after command time + latency.  Where ``blocked``
is set (the ``brake_no_engage`` fault, ``twin.rig.faults``) engage commands are lost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.plant.mjcf import Handles

Bools = NDArray[np.bool_]


class Brake:
    """Brake state machines of a batch.

    Args:
        models: One model per variant (their ``eq_data`` receive the lock angles).
        qpos: The batch's live (B, nq) positions.
        eq_active: The batch's live (B, neq) equality switches.
        handles: Resolved names.
        engage_latency: Delay from engage command to lock [s], per variant.
        release_latency: Delay from release command to free [s], per variant.
        models_changed: Called after lock angles were written (the batch re-reads models).
        engaged: Optional (B,) bool buffer holding the brake states.
    """

    def __init__(
        self,
        models: Sequence[mujoco.MjModel],
        qpos: np.ndarray,
        eq_active: np.ndarray,
        handles: Handles,
        engage_latency: ArrayLike,
        release_latency: ArrayLike,
        models_changed: Callable[[], None] = lambda: None,
        engaged: Bools | None = None,
    ) -> None:
        size = len(models)
        self.models, self.qpos, self.eq_active, self.h = models, qpos, eq_active, handles
        self.latency = np.stack(
            [np.broadcast_to(release_latency, (size,)), np.broadcast_to(engage_latency, (size,))],
            axis=1,
        ).astype(float)
        self.models_changed = models_changed
        self.commanded = np.zeros(size, dtype=bool)
        self.engaged = np.zeros(size, dtype=bool) if engaged is None else engaged
        self.pending_at = np.full(size, np.inf)
        self.next_due = np.inf  # earliest pending time: the common no-op case is one compare
        self._rows = np.arange(size)
        self.blocked: Bools | None = None  # where True engaging has no effect (a fault)

    def set(self, engaged: ArrayLike) -> None:
        """Sets the brakes immediately (no latency), e.g. for the initial state."""
        want = np.broadcast_to(np.asarray(engaged, dtype=bool), self.engaged.shape)
        self.commanded[:] = want
        self.pending_at[:] = np.inf
        self.next_due = np.inf
        self._switch(np.ones_like(want), want)

    def command(self, t: float, engage: ArrayLike) -> None:
        """Requests engage (True) or release (False) at time ``t`` [s], per variant (B,)."""
        engage = np.broadcast_to(np.asarray(engage, dtype=bool), self.commanded.shape)
        changed = engage != self.commanded
        if self.blocked is not None:  # an engage command of a blocked brake is lost
            changed &= ~(engage & self.blocked)
        if changed.any():
            self.commanded[changed] = engage[changed]
            lat = self.latency[self._rows[changed], engage[changed].astype(int)]
            self.pending_at[changed] = t + lat
            self.next_due = float(self.pending_at.min())

    def update(self, t: float) -> Bools | None:
        """Applies due commands at sample time ``t``; returns the mask that switched, if any."""
        if t + 1e-12 < self.next_due:
            return None
        due = self.pending_at <= t + 1e-12
        if not due.any():
            return None
        self.pending_at[due] = np.inf
        self.next_due = float(self.pending_at.min())
        switch = due & (self.commanded != self.engaged)
        if self.blocked is not None:  # a pending engage falling due while blocked is lost
            lost = switch & self.commanded & self.blocked
            self.commanded[lost] = False
            switch &= ~lost
        if not switch.any():
            return None
        self._switch(switch, self.commanded)
        return switch

    def _switch(self, which: Bools, state: Bools) -> None:
        h = self.h
        engage = which & state
        for i in np.flatnonzero(engage):  # only at engagement events, not per sample
            m = self.models[i]
            m.eq_data[h.brake, 0] = self.qpos[i, h.q_qpos] - m.qpos0[h.q_qpos]
        if engage.any():
            self.models_changed()
        self.eq_active[which, h.brake] = state[which]
        self.engaged[which] = state[which]
