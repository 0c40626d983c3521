"""Shoulder control while the brake locks the elbow: the arm is one rigid body.

With q locked, eq. (37) reduces to H11(q) z'' = u (C1 = 0 since q' = 0), so a PD law on
the shoulder with the inertia H11(q_measured) as feedforward scale gives the error
dynamics e'' + Kd e' + Kp e = 0 on the nominal model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.controllers.base import ControllerBase, Observation, gain
from twin.controllers.passive import KD, KP
from twin.controllers.references import MinimumJerk
from twin.plant import chain
from twin.plant.arm import Arm, paper_arm
from twin.plant.dynamics import mass_matrix
from twin.plant.nominal import NOMINAL
from twin.plant.params import ArmParams

Array = NDArray[np.float64]

#: Shoulder move time [s] of the position scenario's second step.
MOVE_TIME = 1.5


class JointPD(ControllerBase):
    """u = H11(q) ( z_d'' - Kd (z' - z_d') - Kp (z - z_d) ) for the shoulder.

    z_d is a minimum-jerk move of ``move_time`` from the shoulder's angle at the first
    sample to ``obs.z_target``; the elbow is locked from the start.  A supervisor can re-plan
    the move with :meth:`plan` (the two-step position law does, once the elbow locks).

    Args:
        params: The controller's model (default: the nominal Table 1).
        kp: Position gain [1/s^2] (default 100: poles at -10 rad/s, as the elbow laws).
        kd: Rate gain [1/s] (default 20).
        move_time: Duration of the shoulder's minimum-jerk move [s].
    """

    telemetry_names = ("z_ref", "zd_ref", "zdd_ref")
    elbow_locked_at_start = True
    batched_params = True

    def __init__(
        self,
        params: ArmParams | None = None,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        move_time: float = MOVE_TIME,
    ) -> None:
        super().__init__()
        self.params = NOMINAL if params is None else params
        self.kp, self.kd = gain("kp", kp), gain("kd", kd)
        self.profile = MinimumJerk(0.0, 0.0, move_time)
        self.out = np.zeros(0)
        self._planned = False

    def reset(self) -> None:
        """The move is planned again from the next observation."""
        self._planned = False

    def plan(self, obs: Observation, which: NDArray[np.bool_] | None = None) -> None:
        """(Re)starts the move at ``obs.t`` from ``obs.z`` to ``obs.z_target`` (where ``which``)."""
        p = self.profile
        if which is None:
            p.start, p.t0, p.target = obs.z.copy(), obs.t.copy(), obs.z_target.copy()
            return
        p.start = np.where(which, obs.z, p.start)
        p.t0 = np.where(which, obs.t, p.t0)
        p.target = np.where(which, obs.z_target, p.target)

    def hold(self, obs: Observation) -> None:
        """No move yet: the profile starts at t = infinity (z_d stays at ``obs.z``)."""
        self.plan(obs)
        self.profile.t0 = np.full(obs.t.shape, np.inf)
        self._planned = True

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        size = obs.t.shape[0]
        if self.out.shape[0] != size:
            self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
            self.out = np.zeros(size)
        if not self._planned:
            self.plan(obs)
            self._planned = True
        tm = self.telemetry
        self.profile(obs.t, tm["z_ref"], tm["zd_ref"], tm["zdd_ref"])
        h11 = mass_matrix(self.params, obs.q)[0]
        acc = tm["zdd_ref"] - self.kd * (obs.zd - tm["zd_ref"]) - self.kp * (obs.z - tm["z_ref"])
        np.multiply(h11, acc, out=self.out)
        return self.out


class MultiJointPD(ControllerBase):
    """Every motor joint to its target with every brake locked: the rigid arm, any arm.

    With the passive joints locked (q_pas' = 0) eq. (1)'s motor rows are
    H_mm(theta) theta_m'' + C_m(theta, theta') = u, so u = H_mm (theta_md'' - Kd e' - Kp e) +
    C_m (C_m: Coriolis and gravity at the measured rates, the passive ones zero) gives
    e'' + Kd e' + Kp e = 0 on the nominal model, per motor joint.  theta_md is a
    minimum-jerk move of ``move_time`` from the motor joints' angles at the first sample
    to ``obs.targets``' motor columns (re-planned by :meth:`plan`).  On the paper's arm it
    is :class:`JointPD` (C_m = 0 there: horizontal, the elbow at rest).

    Args:
        arm: The controller's model (default: the paper's arm).
        kp: Position gain [1/s^2] (default 100).
        kd: Rate gain [1/s] (default 20).
        move_time: Duration of the motor joints' minimum-jerk move [s].
    """

    elbow_locked_at_start = True

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        move_time: float = MOVE_TIME,
    ) -> None:
        super().__init__()
        self.arm = arm or paper_arm()
        self.motors = np.array(self.arm.motor_index)
        self.kp, self.kd = float(gain("kp", kp)), float(gain("kd", kd))
        self.profile = MinimumJerk(0.0, 0.0, move_time)
        self.telemetry_names = tuple(f"move_{self.arm.names[i]}" for i in self.motors)
        self._planned = False

    def reset(self) -> None:
        """The move is planned again from the next observation."""
        self._planned = False

    def plan(self, obs: Observation, which: NDArray[np.bool_] | None = None) -> None:
        """(Re)starts the move at ``obs.t`` from the motor joints' angles (where ``which``)."""
        p, m = self.profile, self.motors
        start, t0, target = obs.theta[:, m], obs.t[:, None], obs.targets[:, m]
        if which is None:
            p.start, p.t0, p.target = start.copy(), t0.copy(), target.copy()
            return
        w = which[:, None]
        p.start, p.t0 = np.where(w, start, p.start), np.where(w, t0, p.t0)
        p.target = np.where(w, target, p.target)

    def hold(self, obs: Observation) -> None:
        """No move yet: the profile starts at t = infinity (the joints hold where they are)."""
        self.plan(obs)
        self.profile.t0 = np.full(self.profile.t0.shape, np.inf)
        self._planned = True

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        size, m = obs.t.shape[0], self.motors
        if not self._planned:
            self.plan(obs)
            self._planned = True
        ref, rate, acc = (np.zeros((size, len(m))) for _ in range(3))
        self.profile(obs.t[:, None], ref, rate, acc)
        self.telemetry = {name: ref[:, j] for j, name in enumerate(self.telemetry_names)}
        acc -= self.kd * (obs.thetad[:, m] - rate) + self.kp * (obs.theta[:, m] - ref)
        theta = obs.theta
        rates = np.zeros_like(theta)
        rates[:, m] = obs.thetad[:, m]  # the passive joints are locked
        h = chain.mass_matrix(self.arm, theta)[:, m[:, None], m[None, :]]
        u = np.einsum("bij,bj->bi", h, acc) + chain.bias(self.arm, theta, rates)[:, m]
        return u[:, 0].copy() if len(m) == 1 else u
