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
    H_mm(theta) theta_m'' + C_m(theta, theta') = u, so
    u = H_mm (theta_md'' - Kd e' - Kp e - Ki int e) + C_m (C_m: Coriolis and gravity at the
    measured rates, the passive ones zero) gives e^(3) + Kd e'' + Kp e' + Ki e = 0 on the
    nominal model, per motor joint (``ki = 0``: a PD, e'' + Kd e' + Kp e = 0; the integral
    runs once the move has ended: it removes the drives' Coulomb offset, not the move's
    lag).  theta_md is a minimum-jerk move from the motor joints' angles at the first
    sample to ``obs.targets``' motor columns (re-planned by :meth:`plan`; a quintic from
    their rates with ``carry_rate``) over ``move_time``, or longer where ``brake_margin``
    is set: then each move lasts what keeps the nominal reaction on every brake,
    |H_pm| |theta_md''| at the profile's peak, within ``brake_margin`` of its holding
    torque.  On the paper's arm with ``ki = 0`` and no margin it is :class:`JointPD`
    (C_m = 0 there: horizontal, the elbow at rest).

    Args:
        arm: The controller's model (default: the paper's arm).
        kp: Position gain [1/s^2] (default 100).
        kd: Rate gain [1/s] (default 20).
        ki: Integral gain [1/s^3] (default 0: a PD).
        move_time: Shortest duration of the motor joints' minimum-jerk move [s].
        brake_margin: Fraction of each brake's holding torque the move's nominal reaction
            may use (None: the move lasts ``move_time``).
        carry_rate: Start each move at the joints' measured rates (:meth:`plan`).
    """

    elbow_locked_at_start = True

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        ki: ArrayLike = 0.0,
        move_time: float = MOVE_TIME,
        brake_margin: float | None = None,
        carry_rate: bool = False,
    ) -> None:
        super().__init__()
        self.carry_rate = bool(carry_rate)
        self.arm = arm or paper_arm()
        self.motors = np.array(self.arm.motor_index)
        self.kp, self.kd = float(gain("kp", kp)), float(gain("kd", kd))
        self.ki = float(gain("ki", ki))
        self.move_time = float(move_time)
        self.brake_margin = None if brake_margin is None else float(brake_margin)
        self.telemetry_names = tuple(f"move_{self.arm.names[i]}" for i in self.motors)
        self._t_last: Array | None = None
        self._planned = False

    def reset(self) -> None:
        """The move is planned again from the next observation."""
        self._planned = False
        self._t_last = None

    def durations(self, obs: Observation, start: Array, rate: Array, target: Array) -> Array:
        """Each variant's move time [s], (B, 1): ``move_time``, or longer for the brakes.

        With ``brake_margin`` the shortest of ``move_time`` x (1, 1.25, ..., 4) whose
        profile's peak acceleration (on 21 points) loads no brake beyond its share (the
        longest if none does).
        """
        out = np.full((start.shape[0], 1), self.move_time)
        if self.brake_margin is None:
            return out
        braked = np.array(self.arm.brake_index)
        h = np.abs(chain.mass_matrix(self.arm, obs.theta)[:, braked[:, None], self.motors])
        hold = self.brake_margin * np.array(
            [self.arm.joints[i].brake_holding_torque for i in braked]
        )
        s = np.linspace(0.0, 1.0, 21)[:, None, None]
        done = np.zeros(out.shape, dtype=bool)
        for factor in np.arange(1.0, 4.01, 0.25):
            span = np.full(out.shape, factor * self.move_time)
            a3, a4, a5 = _quintic(start, rate, target, span)
            peak = np.abs(6 * a3 * s + 12 * a4 * s**2 + 20 * a5 * s**3).max(axis=0) / span**2
            fits = (np.einsum("bpm,bm->bp", h, peak) <= hold).all(axis=1)[:, None]
            out = np.where(done, out, span)
            done |= fits
        return out

    def plan(self, obs: Observation, which: NDArray[np.bool_] | None = None) -> None:
        """(Re)starts the move at ``obs.t`` from the motor joints' angles (where ``which``).

        With ``carry_rate`` the profile starts at the joints' measured rates (a quintic
        from (angle, rate, 0) to (target, 0, 0)), else at rest (minimum jerk).
        """
        m = self.motors
        start, t0, target = obs.theta[:, m], obs.t[:, None], obs.targets[:, m]
        rate = obs.thetad[:, m] if self.carry_rate else np.zeros_like(start)
        span = self.durations(obs, start, rate, target)
        new = (start, rate, target, t0, span, np.zeros_like(start))
        if which is None:
            self._plan = tuple(x.copy() for x in new)
            return
        w = which[:, None]
        self._plan = tuple(np.where(w, a, b) for a, b in zip(new, self._plan, strict=True))

    def hold(self, obs: Observation) -> None:
        """No move yet: the joints hold where they are (the profile starts at t = infinity)."""
        self.plan(obs)
        start, _, _, t0, span, integral = self._plan
        self._plan = (start, np.zeros_like(start), start.copy(), np.full(t0.shape, np.inf),
                      span, integral)  # fmt: skip
        self._planned = True

    def profile(self, t: Array) -> tuple[Array, Array, Array]:
        """The move at times ``t`` (B,): angle, rate and acceleration, (B, m) each."""
        start, rate, target, t0, span, _ = self._plan
        s = np.clip((t[:, None] - t0) / span, 0.0, 1.0)
        moving = (s > 0.0) & (s < 1.0)
        a3, a4, a5 = _quintic(start, rate, target, span)
        a1 = rate * span
        ref = start + s * (a1 + s * s * (a3 + s * (a4 + s * a5)))
        vel = np.where(moving, a1 + s * s * (3 * a3 + s * (4 * a4 + 5 * s * a5)), 0.0) / span
        acc = s * (6 * a3 + s * (12 * a4 + 20 * s * a5)) / span**2
        ref = np.where(s >= 1.0, target, ref)
        return ref, vel, np.where(moving, acc, 0.0)

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        m = self.motors
        if not self._planned:
            self.plan(obs)
            self._planned = True
        ref, rate, acc = self.profile(obs.t)
        self.telemetry = {name: ref[:, j] for j, name in enumerate(self.telemetry_names)}
        err = obs.theta[:, m] - ref
        acc = acc - self.kd * (obs.thetad[:, m] - rate) - self.kp * err
        now = obs.t[:, None].copy()
        if self.ki and self._t_last is not None:  # the integral once the move has ended
            integral, ended = self._plan[5], now >= self._plan[3] + self._plan[4]
            integral += np.where(ended, err, 0.0) * (now - self._t_last)
            acc -= self.ki * integral
        self._t_last = now
        theta = obs.theta
        rates = np.zeros_like(theta)
        rates[:, m] = obs.thetad[:, m]  # the passive joints are locked
        h = chain.mass_matrix(self.arm, theta)[:, m[:, None], m[None, :]]
        u = np.einsum("bij,bj->bi", h, acc) + chain.bias(self.arm, theta, rates)[:, m]
        return u[:, 0].copy() if len(m) == 1 else u


def _quintic(start: Array, rate: Array, target: Array, span: Array) -> tuple[Array, Array, Array]:
    """a3, a4, a5 of x(s) = x0 + v0 T s + a3 s^3 + a4 s^4 + a5 s^5 (s = t / T in [0, 1]).

    From (x0, v0, 0) to (x1, 0, 0): with D = x1 - x0 - v0 T, a3 = 10 D + 4 v0 T,
    a4 = -15 D - 7 v0 T, a5 = 6 D + 3 v0 T (v0 = 0: the minimum-jerk profile).
    """
    vt = rate * span
    d = target - start - vt
    return 10 * d + 4 * vt, -15 * d - 7 * vt, 6 * d + 3 * vt
