"""The paper's two-step position control (Sec II) as one supervisor.

1. Steer: brake released, the elbow follows the scenario's reference (a minimum-jerk
   profile from its start angle to q* over ``steer_time``) through the coupling, by
   sliding mode (default) or computed torque.
2. Lock: once the profile has ended and the elbow is within ``q_tol`` of q* and slower
   than ``qd_tol`` (measured), the brake is commanded on; the steering law holds q* until
   the brake reports engaged (its latency).
3. Move: with the elbow locked, :class:`JointPD` drives the shoulder from where it is to
   z* along a minimum-jerk profile of ``move_time``.

The targets come from the observation (``obs.q_target``, ``obs.z_target``).  The supervisor
is a controller (no mujoco): it returns torque and implements ``brake_command``.  Its
``mode`` telemetry per batch element: 0 steer, 1 locking, 2 move.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.controllers.active import MOVE_TIME, JointPD, MultiJointPD
from twin.controllers.base import ControllerBase, Observation
from twin.controllers.multi_input import MultiComputedTorque, MultiSlidingMode
from twin.controllers.passive import LAMBDA, ComputedTorque, SlidingMode
from twin.plant.arm import Arm, paper_arm
from twin.plant.params import ArmParams

Array = NDArray[np.float64]

#: A target must stay this far [rad] inside the singular angle (H21 = 0, b = 0).
SINGULAR_MARGIN = math.radians(10.0)
#: Duration of the elbow's steering profile [s] (the position scenario's reference).
STEER_TIME = 2.0
STEER_LAWS = {"smc": SlidingMode, "ctc": ComputedTorque}
#: Any arm's steering laws (Sec III, ``twin.controllers.multi_input``).
MULTI_STEER_LAWS = {"smc": MultiSlidingMode, "ctc": MultiComputedTorque}
#: Locking is allowed once the passive joints are within this error [rad] and rate [rad/s].
LOCK_Q_TOL = math.radians(0.5)
LOCK_QD_TOL = 0.1
#: The second step's move may load each brake with half its holding torque (nominal).
BRAKE_MARGIN = 0.5


def steer_law(laws: dict[str, Any], steer: str, gains: dict[str, Any], model: str) -> Any:
    """The steering law ``steer`` of ``laws``, its keyword ``gains`` checked.

    Args:
        laws: Name -> class (:data:`STEER_LAWS` or :data:`MULTI_STEER_LAWS`).
        steer: ``"smc"`` or ``"ctc"``.
        gains: The keywords the supervisor passes on.
        model: The class's model argument (``params`` or ``arm``), not a gain.

    Raises:
        ValueError: An unknown law.
        TypeError: A gain the law does not take (names its signature).
    """
    if steer not in laws:
        raise ValueError(f"steer must be 'smc' or 'ctc', got {steer!r}")
    law = laws[steer]
    sig = inspect.signature(law)
    unknown = sorted(set(gains) - (set(sig.parameters) - {model}))
    if unknown:
        raise TypeError(f"unexpected keyword {unknown[0]!r} for {law.__name__}{sig}")
    return law


def check_passive_target(params: ArmParams, q_target: float) -> None:
    """Raises ValueError if q* cannot be reached through the coupling (near H21 = 0)."""
    limit = params.singular_angle - SINGULAR_MARGIN
    if not math.isfinite(q_target) or abs(q_target) >= limit:
        raise ValueError(
            f"elbow target {math.degrees(q_target):.1f} deg cannot be reached through the "
            f"coupling: |q*| must be below {math.degrees(limit):.1f} deg (H21 = 0 at "
            f"{math.degrees(params.singular_angle):.1f} deg)"
        )


class TwoStepPosition(ControllerBase):
    """Steer the elbow to q*, lock it, move the shoulder to z*.

    Args:
        params: The controller's model (default: the nominal Table 1).
        steer: ``"smc"`` or ``"ctc"``: the law that steers the elbow.
        steer_time: When the elbow's profile ends [s] (locking is allowed from then on).
        move_time: Duration of the shoulder's profile [s].
        q_tol: Elbow error that allows locking [rad].
        qd_tol: Elbow rate that allows locking [rad/s].
        **steer_gains: Keyword gains of the steering law (scalars or (B,) arrays).

    Raises:
        TypeError: A gain the steering law does not take (names its signature).
    """

    telemetry_names = ("mode", "s", "z_ref")
    batched_params = True

    def __init__(
        self,
        params: ArmParams | None = None,
        *,
        steer: str = "smc",
        steer_time: float = STEER_TIME,
        move_time: float = MOVE_TIME,
        q_tol: float = LOCK_Q_TOL,
        qd_tol: float = LOCK_QD_TOL,
        **steer_gains: Any,
    ) -> None:
        super().__init__()
        law = steer_law(STEER_LAWS, steer, steer_gains, "params")
        self.q_tol, self.qd_tol, self.steer_time = q_tol, qd_tol, steer_time
        self.steer = law(params, **steer_gains)
        self.pd = JointPD(params, move_time=move_time)
        self.mode = np.zeros(0)
        self._started = False

    def reset(self) -> None:
        """Back to mode 0 from the next observation."""
        self._started = False
        self.steer.reset()

    def _start(self, obs: Observation) -> None:
        size = obs.t.shape[0]
        self.mode = np.zeros(size)
        self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
        self.pd.hold(obs)
        self._started = True

    def brake_command(self, obs: Observation) -> NDArray[np.bool_]:
        """Engage wanted (True) from the locking mode on, shape (B,)."""
        if not self._started:
            self._start(obs)
        return self.mode >= 1

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        if not self._started:
            self._start(obs)
        mode = self.mode
        u_steer = self.steer(obs)
        ready = (
            (mode == 0)
            & (obs.t >= self.steer_time)
            & (np.abs(obs.q - obs.q_target) < self.q_tol)
            & (np.abs(obs.qd) < self.qd_tol)
        )
        mode[ready] = 1
        locked = (mode == 1) & obs.brake
        if locked.any():
            mode[locked] = 2
            self.pd.plan(obs, locked)
        u_move = self.pd(obs)
        tm = self.telemetry
        tm["mode"][:] = mode
        tm["s"][:] = self.steer.telemetry["s"]
        tm["z_ref"][:] = self.pd.telemetry["z_ref"]
        return np.where(mode == 2, u_move, u_steer)


class MultiTwoStep(ControllerBase):
    """Sec II's two-step positioning on any arm: steer every passive joint, lock, move.

    1. Steer: every brake released, the joints q = [q_act; q_pas] follow the scenario's
       references (minimum-jerk profiles to their targets) through the coupling, by the
       multi-input sliding mode (default) or computed torque (``twin.controllers.multi_input``).
    2. Lock: once the profiles have ended (``steer_time``) and every passive joint is within
       ``q_tol`` of its target and slower than ``qd_tol`` (measured), every brake is
       commanded on; the steering law holds until all report engaged.
    3. Move: with the passive joints locked, :class:`twin.controllers.active.MultiJointPD`
       drives every motor joint to its target (``obs.targets``) with integral action,
       all three poles at -lambda (Kp = 3 lambda^2, Kd = 3 lambda, Ki = lambda^3: the
       drives' Coulomb friction leaves a PD 0.69 deg off on planar-3r's elbow, more than
       the 0.5 deg rule), from the joints' rates at the lock, over at least
       ``move_time`` and as long as keeps each brake's nominal reaction within half its
       holding torque (``BRAKE_MARGIN``).

    ``mode`` telemetry per variant: 0 steer, 1 locking, 2 move.  On an arm with one brake
    the brake command is (B,), else (B, nb).

    Args:
        arm: The controller's model (default: the paper's arm).
        steer: ``"smc"`` or ``"ctc"``.
        steer_time: When the references end [s] (locking is allowed from then on).
        move_time: Duration of the motor joints' move [s].
        q_tol: Passive-joint error that allows locking [rad].
        qd_tol: Passive-joint rate that allows locking [rad/s].
        **steer_gains: Keyword gains of the steering law.

    Raises:
        TypeError: A gain the steering law does not take (names its signature).
    """

    telemetry_names = ("mode",)

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        steer: str = "smc",
        steer_time: float = STEER_TIME,
        move_time: float = MOVE_TIME,
        q_tol: float = LOCK_Q_TOL,
        qd_tol: float = LOCK_QD_TOL,
        **steer_gains: Any,
    ) -> None:
        super().__init__()
        law = steer_law(MULTI_STEER_LAWS, steer, steer_gains, "arm")
        self.arm = arm or paper_arm()
        self.passive = np.array(self.arm.passive_index)
        self.q_tol, self.qd_tol, self.steer_time = q_tol, qd_tol, steer_time
        self.steer = law(self.arm, **steer_gains)
        lam = LAMBDA
        gains = {"kp": 3 * lam**2, "kd": 3 * lam, "ki": lam**3}
        self.pd = MultiJointPD(
            self.arm, move_time=move_time, brake_margin=BRAKE_MARGIN, carry_rate=True, **gains
        )
        self.mode = np.zeros(0)
        self._started = False

    def reset(self) -> None:
        """Back to mode 0 from the next observation."""
        self._started = False
        self.steer.reset()
        self.pd.reset()

    def _start(self, obs: Observation) -> None:
        size = obs.t.shape[0]
        self.mode = np.zeros(size)
        self.telemetry = {"mode": self.mode}
        self.pd.hold(obs)
        self._started = True

    def brake_command(self, obs: Observation) -> NDArray[np.bool_]:
        """Engage wanted (True) from the locking mode on: (B,), or (B, nb)."""
        if not self._started:
            self._start(obs)
        want = self.mode >= 1
        nb = len(self.arm.brake_index)
        return want if nb == 1 else np.repeat(want[:, None], nb, axis=1)

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        if not self._started:
            self._start(obs)
        mode, p = self.mode, self.passive
        # each law only while some variant uses it: the model's solve and SVD per sample
        u_steer = self.steer(obs) if (mode < 2).any() else 0.0
        near = np.abs(obs.theta[:, p] - obs.targets[:, p]) < self.q_tol
        slow = np.abs(obs.thetad[:, p]) < self.qd_tol
        ready = (mode == 0) & (obs.t >= self.steer_time) & near.all(axis=1) & slow.all(axis=1)
        mode[ready] = 1
        locked = (mode == 1) & obs.brakes.all(axis=1)
        if locked.any():
            mode[locked] = 2
            self.pd.plan(obs, locked)
        moving = mode == 2
        if not moving.any():
            return u_steer
        u_move = self.pd(obs)
        return np.where(moving if u_move.ndim == 1 else moving[:, None], u_move, u_steer)
