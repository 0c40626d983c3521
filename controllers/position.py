"""The paper's two-step position control (Sec II) as one supervisor.

1. Steer: brake released, the elbow follows a minimum-jerk profile from its start angle to
   q* through the coupling (sliding mode by default, or computed torque).
2. Lock: once the profile has ended and the elbow is within ``q_tol`` of q* and slower
   than ``qd_tol`` (measured), the brake is commanded on; the steering law holds q* until
   the brake reports engaged (its latency).
3. Move: with the elbow locked, :class:`JointPD` drives the shoulder from where it is to z*
   along a minimum-jerk profile of ``move_time``.

The supervisor is a controller (numpy only): it returns torque and implements
``brake_command``.  Phases per batch element: 0 steer, 1 locking, 2 move.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from twin.controllers.active import JointPD
from twin.controllers.base import Observation
from twin.controllers.passive import ComputedTorque, SlidingMode
from twin.controllers.references import MinimumJerk

from twin.plant.params import ArmParams

Array = NDArray[np.float64]

#: A target must stay this far [rad] inside the singular angle (H21 = 0, b = 0).
SINGULAR_MARGIN = math.radians(10.0)


def check_passive_target(params: ArmParams, q_target: float) -> None:
    """Raises ValueError if q* cannot be reached through the coupling (near H21 = 0)."""
    limit = params.singular_angle - SINGULAR_MARGIN
    if not math.isfinite(q_target) or abs(q_target) >= limit:
        raise ValueError(
            f"passive target {math.degrees(q_target):.1f} deg cannot be reached through the "
            f"coupling: |q*| must be below {math.degrees(limit):.1f} deg (H21 = 0 at "
            f"{math.degrees(params.singular_angle):.1f} deg)"
        )


class TwoStepPosition:
    """Steer the elbow to q*, lock it, move the shoulder to z*.

    Args:
        params: Nominal arm parameters.
        q_target: Elbow target q* [rad].
        z_target: Shoulder target z* [rad].
        steer: ``"smc"`` or ``"ctc"``: the law that steers the elbow.
        steer_time: Duration of the elbow's minimum-jerk profile [s].
        move_time: Duration of the shoulder's profile [s].
        q_tol: Elbow error that allows locking [rad].
        qd_tol: Elbow rate that allows locking [rad/s].
        gains: Keyword gains of the steering law (scalars or (B,) arrays).
    """

    telemetry_names = ("phase", "q_ref", "qd_ref", "s", "z_ref")

    def __init__(
        self,
        params: ArmParams,
        *,
        q_target: float,
        z_target: float,
        steer: str = "smc",
        steer_time: float = 2.0,
        move_time: float = 1.5,
        q_tol: float = math.radians(0.5),
        qd_tol: float = 0.1,
        gains: dict[str, Any] | None = None,
    ) -> None:
        check_passive_target(params, q_target)
        if steer not in ("smc", "ctc"):
            raise ValueError(f"steer must be 'smc' or 'ctc', got {steer!r}")
        self.q_target, self.z_target = float(q_target), float(z_target)
        self.q_tol, self.qd_tol = q_tol, qd_tol
        self.q_profile = MinimumJerk(0.0, q_target, steer_time)
        self.z_profile = MinimumJerk(0.0, z_target, move_time, t0=np.inf)
        law = SlidingMode if steer == "smc" else ComputedTorque
        self.steer = law(params, self.q_profile, **(gains or {}))
        self.pd = JointPD(params, self.z_profile)
        self.steer_time = steer_time
        self.phase = np.zeros(0)
        self.telemetry: dict[str, Array] = {}
        self._started = False

    def reset(self) -> None:
        """Back to phase 0; the profiles restart from the next observation."""
        self._started = False
        self.steer.reset()

    def _start(self, obs: Observation) -> None:
        size = obs.t.shape[0]
        self.phase = np.zeros(size)
        self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
        self.q_profile.start = obs.q.copy()
        self.q_profile.t0 = obs.t.copy()
        self.z_profile.t0 = np.full(size, np.inf)
        self.z_profile.start = obs.z.copy()
        self._started = True

    def brake_command(self, obs: Observation) -> NDArray[np.bool_]:
        """Engage wanted (True) from the locking phase on, shape (B,)."""
        if not self._started:
            self._start(obs)
        return self.phase >= 1

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        if not self._started:
            self._start(obs)
        ph = self.phase
        u_steer = self.steer(obs)
        ready = (
            (ph == 0)
            & (obs.t >= self.q_profile.t0 + self.steer_time)
            & (np.abs(obs.q - self.q_target) < self.q_tol)
            & (np.abs(obs.qd) < self.qd_tol)
        )
        ph[ready] = 1
        locked = (ph == 1) & obs.brake
        if locked.any():
            ph[locked] = 2
            self.z_profile.start = np.where(locked, obs.z, self.z_profile.start)
            self.z_profile.t0 = np.where(locked, obs.t, self.z_profile.t0)
        u_move = self.pd(obs)
        tm = self.telemetry
        tm["phase"][:] = ph
        tm["q_ref"][:] = self.steer.telemetry["q_ref"]
        tm["qd_ref"][:] = self.steer.telemetry["qd_ref"]
        tm["s"][:] = self.steer.telemetry["s"]
        tm["z_ref"][:] = self.pd.telemetry["z_ref"]
        return np.where(ph == 2, u_move, u_steer)
