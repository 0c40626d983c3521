"""The elbow brake: the ``brake`` joint equality, engaged and released with latency.

Engaging writes the passive angle at the moment of engagement into the equality's data
(``eq_data[brake, 0]``, relative to qpos0) and activates it; release deactivates it.  A
command takes effect at the first control sample at or after command time + latency.
"""

from __future__ import annotations

import mujoco

from twin.model import Handles


class Brake:
    """Brake state machine for one MjData.

    Args:
        model: The compiled model.
        data: Its data.
        handles: Resolved names.
        engage_latency: Delay from engage command to lock [s].
        release_latency: Delay from release command to free [s].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: Handles,
        engage_latency: float,
        release_latency: float,
    ) -> None:
        self.model, self.data, self.h = model, data, handles
        self.latencies = (release_latency, engage_latency)
        self.commanded = False
        self.pending_at = float("inf")
        self.engaged = False

    def set(self, engaged: bool) -> None:
        """Sets the brake immediately (no latency), e.g. for the initial state."""
        self.commanded = engaged
        self.pending_at = float("inf")
        self._switch(engaged)

    def command(self, t: float, engage: bool) -> None:
        """Requests engage (True) or release (False) at time ``t`` [s]."""
        if engage == self.commanded:
            return
        self.commanded = engage
        self.pending_at = t + self.latencies[int(engage)]

    def update(self, t: float) -> bool | None:
        """Applies a due command at sample time ``t``; returns the new state if it switched."""
        if t + 1e-12 < self.pending_at:
            return None
        self.pending_at = float("inf")
        if self.commanded == self.engaged:
            return None
        self._switch(self.commanded)
        return self.engaged

    def _switch(self, engaged: bool) -> None:
        m, d, h = self.model, self.data, self.h
        if engaged:
            m.eq_data[h.brake, 0] = d.qpos[h.q_qpos] - m.qpos0[h.q_qpos]
        d.eq_active[h.brake] = engaged
        self.engaged = engaged

    def torque(self) -> float:
        """Holding torque the brake exerts on the passive joint [N m] (0 when free).

        Read from ``qfrc_constraint`` at the passive dof: the brake is the only constraint
        acting on that dof (the elbow has no limit and no friction).
        """
        return float(self.data.qfrc_constraint[self.h.q_dof]) if self.engaged else 0.0
