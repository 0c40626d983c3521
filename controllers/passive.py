"""Passive-joint tracking laws of the paper: sliding mode (eq. 48-49) and computed torque.

Both steer the free elbow q through the shoulder torque u using the reduced dynamics
q'' = f + b u of eq. (39), evaluated with the *nominal* parameters at the *measured* state
(encoder q, filtered q', tachometer z'), towards the scenario's reference (``obs.q_ref``,
``obs.qd_ref``, ``obs.qdd_ref``).  Every array has the batch shape (B,) of the
observation; gains may be scalars or arrays of that shape (``batched_params``).

Singularity.  b -> 0 where H21 = 0 (|q| near 120.8 deg) and u = (...) / b would blow up.
Safe action: the nominal b is floored in magnitude at ``b_floor`` (default 5 % of |b(0)|,
reached within about 6 deg of the singular angle) with its sign kept, so the torque stays
finite (and then saturates in the D/A); the samples where this happened are counted in
``singular_samples``.  The position scenario refuses targets near the singularity.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.controllers.base import ControllerBase, Observation, gain
from twin.plant.dynamics import reduced
from twin.plant.nominal import NOMINAL
from twin.plant.params import ArmParams

Array = NDArray[np.float64]

# Sec IV: "lambda was chosen to be 10", "Phi was selected as 2.0", "eta is chosen to be 40",
# uncertainty bounds Y1 = 0.5 |f|, Y2 = 0.2 |b|.  CTC: the paper gives no gains; Kp =
# lambda^2 and Kd = 2 lambda put both poles at -lambda (the sliding surface's bandwidth).
LAMBDA, PHI, ETA, UPSILON_F, UPSILON_B = 10.0, 2.0, 40.0, 0.5, 0.2
KP, KD = LAMBDA**2, 2.0 * LAMBDA


class _PassiveLaw(ControllerBase):
    """Shared part: errors against the reference, nominal f and b, telemetry buffers."""

    telemetry_names: tuple[str, ...] = ("s", "f_hat", "b_hat")
    batched_params = True

    def __init__(self, params: ArmParams | None, lam: ArrayLike, b_floor: float | None):
        super().__init__()
        self.params = NOMINAL if params is None else params
        self.lam = gain("lambda", lam, positive=True)
        b0 = abs(float(reduced(self.params, 0.0, 0.0, 0.0)[1]))
        self.b_floor = 0.05 * b0 if b_floor is None else float(b_floor)
        self.singular_samples = np.zeros(1, dtype=np.int64)
        self._size = 0

    def _ensure(self, size: int) -> None:
        if size != self._size:
            self._size = size
            self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
            self.e = np.zeros(size)
            self.ed = np.zeros(size)
            self.out = np.zeros(size)
            self._nominal, self._tmp = np.zeros(size), np.zeros(size)
            self.singular_samples = np.zeros(size, dtype=np.int64)
            self._abs_b, self._small = np.zeros(size), np.zeros(size, dtype=bool)
            self._none_small = self._small.tobytes()

    def reset(self) -> None:
        """Clears the singularity counter."""
        self.singular_samples[:] = 0

    def _common(self, obs: Observation) -> tuple[Array, Array, Array]:
        """Errors e, e', the nominal (f, b) with b floored, and q_d'' -> (e, e', qdd_ref)."""
        self._ensure(obs.t.shape[0])
        tm = self.telemetry
        np.subtract(obs.q, obs.q_ref, out=self.e)
        np.subtract(obs.qd, obs.qd_ref, out=self.ed)
        f, b = reduced(self.params, obs.q, obs.zd, obs.qd)
        small = np.less(np.abs(b, out=self._abs_b), self.b_floor, out=self._small)
        if small.tobytes() != self._none_small:  # a bytes compare, not a ufunc reduction
            b = np.where(small, np.copysign(self.b_floor, np.where(b == 0, -1.0, b)), b)
            self.singular_samples += small
        tm["f_hat"], tm["b_hat"] = f, b  # fresh arrays from reduced(): rebound, not copied
        np.multiply(self.e, self.lam, out=tm["s"])
        tm["s"] += self.ed
        return self.e, self.ed, obs.qdd_ref


class SlidingMode(_PassiveLaw):
    """Sliding-mode control with a boundary layer, eqs. (46)-(49).

    u = b^-1 [ -f + q_d'' - lambda e' - k sat(s / Phi) ],  s = e' + lambda e,
    k = (Y1 + Y2 |b^-1 (-f + q_d'' - lambda e')| + eta) / (1 - Y2 |b^-1|),
    Y1 = upsilon_f |f|, Y2 = upsilon_b |b| (so Y2 |b^-1| = upsilon_b).

    Args:
        params: The controller's model (default: the nominal Table 1, ``NOMINAL``).
        lam: lambda [1/s] (Sec IV: 10).
        phi: Boundary-layer thickness Phi [rad/s] (Sec IV: 2.0).
        eta: Reaching rate eta [rad/s^2] (Sec IV: 40).
        upsilon_f: Relative bound on f's uncertainty (Sec IV: 0.5).
        upsilon_b: Relative bound on b's uncertainty (Sec IV: 0.2), < 1.
        b_floor: Floor on |b| near the singularity (default 5 % of |b(q = 0)|).
    """

    telemetry_names = (*_PassiveLaw.telemetry_names, "k", "phi")

    def __init__(
        self,
        params: ArmParams | None = None,
        *,
        lam: ArrayLike = LAMBDA,
        phi: ArrayLike = PHI,
        eta: ArrayLike = ETA,
        upsilon_f: ArrayLike = UPSILON_F,
        upsilon_b: ArrayLike = UPSILON_B,
        b_floor: float | None = None,
    ) -> None:
        super().__init__(params, lam, b_floor)
        self.phi = gain("phi", phi, positive=True)
        self.eta = gain("eta", eta, positive=True)
        self.upsilon_f = gain("upsilon_f", upsilon_f)
        self.upsilon_b = gain("upsilon_b", upsilon_b, below=1.0)
        # k = kf |f| + kn |x| + k0 with the denominator 1 - upsilon_b folded in once
        self._kf = self.upsilon_f / (1.0 - self.upsilon_b)
        self._kn = self.upsilon_b / (1.0 - self.upsilon_b)
        self._k0 = self.eta / (1.0 - self.upsilon_b)
        self._inv_phi = 1.0 / self.phi

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        size = self._size
        _, ed, qdd_ref = self._common(obs)
        if size != self._size:  # new buffers: the (constant) boundary layer, once
            self.telemetry["phi"][:] = self.phi
        tm = self.telemetry
        f, b, s = tm["f_hat"], tm["b_hat"], tm["s"]
        nominal, tmp = self._nominal, self._tmp  # preallocated: no array made per sample
        np.subtract(qdd_ref, f, out=nominal)
        nominal -= np.multiply(self.lam, ed, out=tmp)  # -f + q_d'' - lambda e'   [rad/s^2]
        # Eq. (49) with Y1 = upsilon_f |f| and Y2 = upsilon_b |b|: Y2 |b^-1 x| = upsilon_b |x|
        # and Y2 |b^-1| = upsilon_b, so k = (upsilon_f |f| + upsilon_b |x| + eta) / (1 - ub).
        k = tm["k"]
        np.multiply(np.abs(f, out=tmp), self._kf, out=k)
        k += np.multiply(self._kn, np.abs(nominal, out=tmp), out=tmp)
        k += self._k0
        sat = np.multiply(s, self._inv_phi, out=tmp)
        np.minimum(np.maximum(sat, -1.0, out=sat), 1.0, out=sat)
        nominal -= np.multiply(k, sat, out=sat)
        np.divide(nominal, b, out=self.out)
        return self.out


class ComputedTorque(_PassiveLaw):
    """Computed-torque baseline: u = b^-1 ( -f + q_d'' - Kd e' - Kp e ).

    The paper gives no gains; the defaults Kp = lambda^2 = 100 and Kd = 2 lambda = 20 place
    both closed-loop poles at -lambda, the same bandwidth as the sliding surface.

    Args:
        params: The controller's model (default: the nominal Table 1).
        kp: Position gain [1/s^2].
        kd: Rate gain [1/s].
        b_floor: Floor on |b| near the singularity.
    """

    def __init__(
        self,
        params: ArmParams | None = None,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        b_floor: float | None = None,
    ) -> None:
        super().__init__(params, LAMBDA, b_floor)
        self.kp, self.kd = gain("kp", kp), gain("kd", kd)

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        e, ed, qdd_ref = self._common(obs)
        tm = self.telemetry
        np.divide(qdd_ref - tm["f_hat"] - self.kd * ed - self.kp * e, tm["b_hat"], out=self.out)
        return self.out


class CouplingPD(ControllerBase):
    """Model-free baseline: PD on the elbow error through the constant coupling gain b(0).

    u = ( q_d'' - Kd e' - Kp e ) / b(q = 0): computed torque without the model's terms
    (f = 0 and b frozen at the arm's straight pose), the law a designer writes who knows
    only the coupling's sign and size.  What it loses against ``ComputedTorque`` is what the
    model terms buy; same gains (both poles at -lambda when the model is exact at q = 0).

    Args:
        params: The model for b(0) (default: the nominal Table 1).
        kp: Position gain [1/s^2].
        kd: Rate gain [1/s].
    """

    batched_params = True

    def __init__(
        self, params: ArmParams | None = None, *, kp: ArrayLike = KP, kd: ArrayLike = KD
    ) -> None:
        super().__init__()
        p = NOMINAL if params is None else params
        self.b0 = float(reduced(p, 0.0, 0.0, 0.0)[1])
        self.kp, self.kd = gain("kp", kp), gain("kd", kd)

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        e, ed = obs.q - obs.q_ref, obs.qd - obs.qd_ref
        return (obs.qdd_ref - self.kd * ed - self.kp * e) / self.b0
