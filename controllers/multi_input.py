"""Sec III's laws on any arm: multi-input sliding mode, computed torque and PD (numpy only).

The arm is a description (``twin.plant.arm.Arm``; default the paper's).  The r motor
torques u = tau_1 of [z; q_act] steer the r joints q = [q_act; q_pas] through the reduced
dynamics q'' = f + b u of eq. (10), evaluated with the nominal description at the
measured state (``obs.theta``, ``obs.thetad``; ``twin.plant.chain.reduced``) towards the
scenario's references ``obs.ref``, ``obs.ref_rate``, ``obs.ref_acc`` (one column per joint
of q, ``Arm.q_index``).  Torques come back one column per motor, base outwards ((B,) with
one motor), as the observation contract says.

Sliding mode, eqs. (21)-(36): s = q~' + Lambda q~, Lambda = diag(lambda_i),

    u = b^-1 [ -f + q_d'' - Lambda q~' - k sat(s / Phi) ]                            (36)
    k = (Y1 + Y2 ||b^-1 x|| + eta) / (1 - Y2 ||b^-1 sgn(s)||),  x = -f + q_d'' - Lambda q~'
                                                                                     (34)

with the Euclidean vector norm and the matrix 2-norm of eqs. (13)-(20), sat per component
with Phi_i (35), and the bounds of Sec IV made relative as the paper's scalar case makes
them: Y1 = upsilon_f ||f|| and Y2 = upsilon_b ||b|| (eq. (31)'s inequality, the paper's).
Then Y2 ||b^-1 sgn(s)|| >= upsilon_b ||sgn s||, and it reaches upsilon_b cond(b) ||sgn s||:
where it leaves eq. (34)'s denominator below ``denominator_floor`` (0.1: k would be more
than ten times its numerator, or negative) the paper's bound has no usable k, and the law
uses the bound of the uncertainty's own structure there, b = (I + Delta) b_hat with
||Delta|| <= upsilon_b (the Sec IV disturbance generalised, tau_d = sin(wt)(a_b u + a_f
b^-1 f), is exactly of this kind): ||Delta_b b^-1|| <= upsilon_b, so Y2 ||b^-1 x|| becomes
upsilon_b ||x|| and Y2 ||b^-1 sgn(s)|| becomes upsilon_b ||sgn(s)||.  Those samples are
counted (``relative_samples``); ``relative_bound=True`` uses the structured bound at
every sample.  With one motor the two coincide: eq. (49) exactly.  A denominator still
below the floor (upsilon_b ||sgn s|| > 0.9) is floored and counted
(``gain_floored_samples``).

Singularity: b's singular values are floored at ``b_floor`` (default 5 % of the smallest
singular value of b at theta = 0, the paper's |b| floor when r = 1) and the samples where
the smallest was floored are counted (``singular_samples``); :func:`check_steerable`
refuses a target or a reference where sigma_min(H21) is below :data:`SIGMA_FRACTION` of
its value at theta = 0.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.controllers.base import ControllerBase, Observation, gain
from twin.controllers.passive import (
    B_FLOOR_FRACTION,
    ETA,
    KD,
    KP,
    LAMBDA,
    PHI,
    UPSILON_B,
    UPSILON_F,
)
from twin.plant import chain
from twin.plant.arm import Arm, paper_arm

Array = NDArray[np.float64]

#: Eq. (34)'s denominator is floored here (k at most 10 times its numerator).
DENOMINATOR_FLOOR = 0.1
#: A target or reference is refused where sigma_min(H21) < this fraction of its value at
#: theta = 0 (the paper's arm: |q| >= 111.1 deg, the singular angle being 120.8 deg).
SIGMA_FRACTION = 0.1


def per_joint(name: str, value: ArrayLike, size: int, **rule: float | bool | None) -> Array:
    """A gain as (size,) floats: a scalar broadcast, or one value per component.

    Raises:
        ValueError: Not finite or out of range (``gain``'s rules), or the wrong length.
    """
    arr = gain(name, value, **rule)  # type: ignore[arg-type]
    if arr.ndim == 0:
        return np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name}: a scalar or {size} values (one per joint), got {value!r}")
    return arr.astype(float)


def check_steerable(arm: Arm, theta: ArrayLike, what: str) -> None:
    """Refuses poses where the coupling cannot steer the passive joints (H21 near singular).

    Args:
        arm: The nominal description.
        theta: Poses [rad], shape (..., n).
        what: What the poses are, for the message (``"position target"``).

    Raises:
        ValueError: sigma_min(H21) below ``SIGMA_FRACTION`` of its value at theta = 0.
    """
    theta = np.asarray(theta, dtype=float).reshape(-1, arm.n)
    sigma = chain.h21_sigma_min(arm, theta)
    floor = SIGMA_FRACTION * float(chain.h21_sigma_min(arm, np.zeros(arm.n)))
    bad = np.flatnonzero(~(sigma >= floor))
    if bad.size:
        where = zip(arm.names, theta[bad[0]], strict=True)
        pose = ", ".join(f"{name} {math.degrees(x):.1f}" for name, x in where)
        raise ValueError(
            f"{what} cannot be reached through the coupling: sigma_min(H21) = "
            f"{sigma[bad[0]]:.4g} kg m^2 at ({pose}) deg is below {SIGMA_FRACTION:g} x its "
            f"{floor / SIGMA_FRACTION:.4g} kg m^2 at theta = 0 (arm {arm.name!r})"
        )


class ReducedModel:
    """The nominal eq. (10) at the measured state, b's singular values floored.

    Args:
        arm: The nominal description.
        b_floor: Floor on b's singular values [rad/(s^2 N m)] (default: ``B_FLOOR_FRACTION``
            of the smallest at theta = 0).

    Attributes:
        q_index: The joints of q (``Arm.q_index``).
        motor_columns: For each motor, base outwards, its column of u = [z; q_act].
    """

    def __init__(self, arm: Arm, b_floor: float | None = None) -> None:
        self.arm = arm
        self.q_index = np.array(arm.q_index)
        order = [*arm.steer_index, *arm.act_index]
        self.motor_columns = np.array([order.index(m) for m in arm.motor_index])
        zero = np.zeros((1, arm.n))
        sigma0 = np.linalg.svd(chain.reduced(arm, zero, zero)[1][0], compute_uv=False)[-1]
        self.b_floor = B_FLOOR_FRACTION * float(sigma0) if b_floor is None else float(b_floor)

    def __call__(self, obs: Observation) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
        """(f (B, r), b^-1 (B, r, r), ||b|| (B,), floored (B,)) at the observation's state."""
        f, b = chain.reduced(self.arm, obs.theta, obs.thetad)
        left, sigma, right = np.linalg.svd(b)
        floored = sigma[:, -1] < self.b_floor
        sigma = np.maximum(sigma, self.b_floor)
        inverse = np.swapaxes(right, -1, -2) @ (np.swapaxes(left, -1, -2) / sigma[:, :, None])
        return f, inverse, sigma[:, 0], floored

    def errors(self, obs: Observation) -> tuple[Array, Array]:
        """q~ = q - q_d and q~' (B, r) [rad, rad/s]."""
        q = obs.theta[:, self.q_index]
        qd = obs.thetad[:, self.q_index]
        return q - obs.ref, qd - obs.ref_rate

    def torques(self, u: Array) -> Array:
        """The torques u (B, r), in [z; q_act]'s order, per motor base outwards (the contract)."""
        out = u[:, self.motor_columns]
        return out[:, 0].copy() if out.shape[1] == 1 else np.ascontiguousarray(out)


def _apply(matrix: Array, vector: Array) -> Array:
    """The product of ``matrix`` (B, r, r) and ``vector`` (B, r): (B, r)."""
    return np.einsum("bij,bj->bi", matrix, vector)


class _MultiLaw(ControllerBase):
    """Shared part: the nominal model, the singularity counter, telemetry buffers."""

    def __init__(self, arm: Arm | None, b_floor: float | None) -> None:
        super().__init__()
        self.arm = arm or paper_arm()
        self.model = ReducedModel(self.arm, b_floor)
        self.r = self.arm.r
        self.singular_samples = np.zeros(1, dtype=np.int64)
        joints = [self.arm.names[i] for i in self.arm.q_index]
        self._s_names = ("s",) if self.r == 1 else tuple(f"s_{j}" for j in joints)
        self._phi_names = ("phi",) if self.r == 1 else tuple(f"phi_{j}" for j in joints)
        self._size = 0

    def _ensure(self, size: int) -> None:
        if size != self._size:
            self._size = size
            self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
            self.singular_samples = np.zeros(size, dtype=np.int64)

    def reset(self) -> None:
        """Clears the counters."""
        self.singular_samples[:] = 0

    def _model(self, obs: Observation) -> tuple[Array, Array, Array, Array, Array]:
        """(e, e', f, b^-1, ||b||), the floored samples counted."""
        self._ensure(obs.t.shape[0])
        f, inverse, norm_b, floored = self.model(obs)
        self.singular_samples += floored
        e, ed = self.model.errors(obs)
        return e, ed, f, inverse, norm_b


class MultiSlidingMode(_MultiLaw):
    """Multi-input sliding mode with a boundary layer, eqs. (21)-(36) (module docstring).

    Args:
        arm: The controller's model (default: the paper's arm).
        lam: lambda_i [1/s], a scalar or one per joint of q (Sec IV: 10).
        phi: Boundary layers Phi_i [rad/s], a scalar or one per joint of q (Sec IV: 2.0).
        eta: Reaching rate eta [rad/s^2] (Sec IV: 40).
        upsilon_f: Relative bound on f: Y1 = upsilon_f ||f|| (Sec IV: 0.5).
        upsilon_b: Relative bound on b, < 1 (Sec IV: 0.2).
        b_floor: Floor on b's singular values (default 5 % of the smallest at theta = 0).
        relative_bound: Bound ||Delta_b b^-1|| by upsilon_b at every sample, not only where
            eq. (31)'s ||Delta_b|| ||b^-1 sgn(s)|| leaves no usable k (module docstring).
        denominator_floor: Floor on eq. (34)'s denominator, in (0, 1 - upsilon_b].
    """

    batched_params: ClassVar[bool] = False

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        lam: ArrayLike = LAMBDA,
        phi: ArrayLike = PHI,
        eta: float = ETA,
        upsilon_f: float = UPSILON_F,
        upsilon_b: float = UPSILON_B,
        b_floor: float | None = None,
        relative_bound: bool = False,
        denominator_floor: float = DENOMINATOR_FLOOR,
    ) -> None:
        super().__init__(arm, b_floor)
        if not isinstance(relative_bound, bool | np.bool_):
            raise ValueError(f"relative_bound must be True or False, got {relative_bound!r}")
        self.lam = per_joint("lambda", lam, self.r, positive=True)
        self.phi = per_joint("phi", phi, self.r, positive=True)
        self.eta = float(gain("eta", eta, positive=True))
        self.upsilon_f = float(gain("upsilon_f", upsilon_f))
        self.upsilon_b = float(gain("upsilon_b", upsilon_b, below=1.0))
        top = 1.0 - self.upsilon_b
        self.denominator_floor = float(gain("denominator_floor", denominator_floor, positive=True))
        if self.denominator_floor > top:
            raise ValueError(f"denominator_floor must be <= 1 - upsilon_b = {top:g}")
        self.relative_bound = bool(relative_bound)
        self.telemetry_names = (*self._s_names, *self._phi_names, "k")
        self.gain_floored_samples = np.zeros(1, dtype=np.int64)
        self.relative_samples = np.zeros(1, dtype=np.int64)

    def _ensure(self, size: int) -> None:
        if size != self._size:
            self.gain_floored_samples = np.zeros(size, dtype=np.int64)
            self.relative_samples = np.zeros(size, dtype=np.int64)
            super()._ensure(size)
            for j, name in enumerate(self._phi_names):  # the (constant) boundary layers
                self.telemetry[name][:] = self.phi[j]

    def reset(self) -> None:
        """Clears the counters."""
        super().reset()
        self.gain_floored_samples[:] = 0
        self.relative_samples[:] = 0

    def gain_k(self, f: Array, inverse: Array, norm_b: Array, x: Array, s: Array) -> Array:
        """Eq. (34)'s k (B,): the paper's bound where usable, else the structured one."""
        sign = np.sign(s)
        top = self.upsilon_b * np.linalg.norm(x, axis=1)
        den = 1.0 - self.upsilon_b * np.linalg.norm(sign, axis=1)
        if not self.relative_bound:
            y2 = self.upsilon_b * norm_b
            paper_den = 1.0 - y2 * np.linalg.norm(_apply(inverse, sign), axis=1)
            usable = paper_den >= self.denominator_floor
            self.relative_samples += ~usable
            top = np.where(usable, y2 * np.linalg.norm(_apply(inverse, x), axis=1), top)
            den = np.where(usable, paper_den, den)
        low = den < self.denominator_floor
        self.gain_floored_samples += low
        den = np.where(low, self.denominator_floor, den)
        return (self.upsilon_f * np.linalg.norm(f, axis=1) + top + self.eta) / den

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        e, ed, f, inverse, norm_b = self._model(obs)
        x = obs.ref_acc - f - self.lam * ed  # -f + q_d'' - Lambda q~'   [rad/s^2]
        s = ed + self.lam * e
        k = self.gain_k(f, inverse, norm_b, x, s)
        sat = np.clip(s / self.phi, -1.0, 1.0)
        tm = self.telemetry
        for j, name in enumerate(self._s_names):
            tm[name][:] = s[:, j]
        tm["k"][:] = k
        return self.model.torques(_apply(inverse, x - k[:, None] * sat))


class MultiComputedTorque(_MultiLaw):
    """Computed torque on eq. (10): u = b^-1 ( -f + q_d'' - Kd q~' - Kp q~ ), gains per joint.

    Args:
        arm: The controller's model (default: the paper's arm).
        kp: Position gains [1/s^2], a scalar or one per joint of q (default lambda^2).
        kd: Rate gains [1/s] (default 2 lambda): both poles of each joint at -lambda.
        b_floor: Floor on b's singular values.
    """

    batched_params: ClassVar[bool] = False

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        b_floor: float | None = None,
    ) -> None:
        super().__init__(arm, b_floor)
        self.kp, self.kd = per_joint("kp", kp, self.r), per_joint("kd", kd, self.r)
        self.telemetry_names = self._s_names

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        e, ed, f, inverse, _ = self._model(obs)
        for j, name in enumerate(self._s_names):  # the surface of lambda = kd / 2, for plots
            self.telemetry[name][:] = ed[:, j] + 0.5 * self.kd[j] * e[:, j]
        acc = obs.ref_acc - f - self.kd * ed - self.kp * e
        return self.model.torques(_apply(inverse, acc))


class MultiCouplingPD(ControllerBase):
    """Model-free PD through the constant coupling: u = b(0)^-1 (q_d'' - Kd q~' - Kp q~).

    b(0) is eq. (10)'s b at theta = 0, theta' = 0 (the paper's arm: ``CouplingPD``).

    Args:
        arm: The model for b(0) (default: the paper's arm).
        kp: Position gains [1/s^2], a scalar or one per joint of q.
        kd: Rate gains [1/s].
    """

    batched_params: ClassVar[bool] = False

    def __init__(self, arm: Arm | None = None, *, kp: ArrayLike = KP, kd: ArrayLike = KD):
        super().__init__()
        self.arm = arm or paper_arm()
        self.model = ReducedModel(self.arm)
        zero = np.zeros((1, self.arm.n))
        self.b0_inverse = np.linalg.inv(chain.reduced(self.arm, zero, zero)[1])
        r = self.arm.r
        self.kp, self.kd = per_joint("kp", kp, r), per_joint("kd", kd, r)

    def __call__(self, obs: Observation) -> Array:
        """Motor torques [N m], (B,) or (B, r)."""
        e, ed = self.model.errors(obs)
        acc = obs.ref_acc - self.kd * ed - self.kp * e
        inverse = np.broadcast_to(self.b0_inverse, (acc.shape[0], *self.b0_inverse.shape[1:]))
        return self.model.torques(_apply(inverse, acc))
