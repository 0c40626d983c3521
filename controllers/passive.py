"""Passive-joint tracking laws of the paper: sliding mode (eq. 48-49) and computed torque.

Both steer the free elbow q through the shoulder torque u using the reduced dynamics
q'' = f + b u of eq. (39), evaluated with the *nominal* parameters at the *measured* state
(encoder q, filtered q', tachometer z').  Every array has the batch shape (B,) of the
observation; gains may be scalars or arrays of that shape.

Singularity.  b -> 0 where H21 = 0 (|q| near 120.8 deg) and u = (...) / b would blow up.
Safe action: the nominal b is floored in magnitude at ``b_floor`` (default 5 % of |b(0)|,
reached within about 6 deg of the singular angle) with its sign kept, so the torque stays
finite (and then saturates in the D/A); the samples where this happened are counted in
``singular_samples``.  The position scenario refuses targets near the singularity.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from twin.controllers.base import Observation, gain
from twin.controllers.references import Reference

from twin.plant.dynamics import reduced
from twin.plant.params import ArmParams

Array = NDArray[np.float64]

# Sec IV: "lambda was chosen to be 10", "Phi was selected as 2.0", "eta is chosen to be 40",
# uncertainty bounds Y1 = 0.5 |f|, Y2 = 0.2 |b|.  CTC: the paper gives no gains; Kp =
# lambda^2 and Kd = 2 lambda put both poles at -lambda (the sliding surface's bandwidth).
LAMBDA, PHI, ETA, UPSILON_F, UPSILON_B = 10.0, 2.0, 40.0, 0.5, 0.2
KP, KD = LAMBDA**2, 2.0 * LAMBDA


class _PassiveLaw:
    """Shared part: reference, errors, nominal f and b, telemetry buffers."""

    telemetry_names = ("q_ref", "qd_ref", "qdd_ref", "s", "f_hat", "b_hat")

    def __init__(
        self, params: ArmParams, reference: Reference, lam: ArrayLike, b_floor: float | None
    ):
        self.params = params
        self.reference = reference
        self.lam = gain("lambda", lam, positive=True)
        b0 = abs(float(reduced(params, 0.0, 0.0, 0.0)[1]))
        self.b_floor = 0.05 * b0 if b_floor is None else float(b_floor)
        self.telemetry: dict[str, Array] = {}
        self.singular_samples = np.zeros(1, dtype=np.int64)
        self._size = 0

    def _ensure(self, size: int) -> None:
        if size != self._size:
            self._size = size
            self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
            self.e = np.zeros(size)
            self.ed = np.zeros(size)
            self.out = np.zeros(size)
            self.singular_samples = np.zeros(size, dtype=np.int64)

    def reset(self) -> None:
        """Clears the singularity counter."""
        self.singular_samples[:] = 0

    def _common(self, obs: Observation) -> tuple[Array, Array, Array]:
        """Errors e, e', the nominal (f, b) with b floored, and q_d'' -> (e, e', qdd_ref)."""
        self._ensure(obs.t.shape[0])
        tm = self.telemetry
        self.reference(obs.t, tm["q_ref"], tm["qd_ref"], tm["qdd_ref"])
        np.subtract(obs.q, tm["q_ref"], out=self.e)
        np.subtract(obs.qd, tm["qd_ref"], out=self.ed)
        f, b = reduced(self.params, obs.q, obs.zd, obs.qd)
        if np.abs(b).min() < self.b_floor:
            small = np.abs(b) < self.b_floor
            b = np.where(small, np.copysign(self.b_floor, np.where(b == 0, -1.0, b)), b)
            self.singular_samples += small
        tm["f_hat"], tm["b_hat"] = f, b  # fresh arrays from reduced(): rebound, not copied
        np.multiply(self.e, self.lam, out=tm["s"])
        tm["s"] += self.ed
        return self.e, self.ed, tm["qdd_ref"]


class SlidingMode(_PassiveLaw):
    """Sliding-mode control with a boundary layer, eqs. (46)-(49).

    u = b^-1 [ -f + q_d'' - lambda e' - k sat(s / Phi) ],  s = e' + lambda e,
    k = (Y1 + Y2 |b^-1 (-f + q_d'' - lambda e')| + eta) / (1 - Y2 |b^-1|),
    Y1 = upsilon_f |f|, Y2 = upsilon_b |b| (so Y2 |b^-1| = upsilon_b).

    Args:
        params: Nominal arm parameters (the controller's model).
        reference: Desired passive trajectory.
        lam: lambda [1/s] (Sec IV: 10).
        phi: Boundary-layer thickness Phi [rad/s] (Sec IV: 2.0).
        eta: Reaching rate eta [rad/s^2] (Sec IV: 40).
        upsilon_f: Relative bound on f's uncertainty (Sec IV: 0.5).
        upsilon_b: Relative bound on b's uncertainty (Sec IV: 0.2), < 1.
        b_floor: Floor on |b| near the singularity (default 5 % of |b(q = 0)|).
    """

    telemetry_names = (*_PassiveLaw.telemetry_names, "k")

    def __init__(
        self,
        params: ArmParams,
        reference: Reference,
        *,
        lam: ArrayLike = LAMBDA,
        phi: ArrayLike = PHI,
        eta: ArrayLike = ETA,
        upsilon_f: ArrayLike = UPSILON_F,
        upsilon_b: ArrayLike = UPSILON_B,
        b_floor: float | None = None,
    ) -> None:
        super().__init__(params, reference, lam, b_floor)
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
        _, ed, qdd_ref = self._common(obs)
        tm = self.telemetry
        f, b, s = tm["f_hat"], tm["b_hat"], tm["s"]
        nominal = qdd_ref - f - self.lam * ed  # -f + q_d'' - lambda e'   [rad/s^2]
        # Eq. (49) with Y1 = upsilon_f |f| and Y2 = upsilon_b |b|: Y2 |b^-1 x| = upsilon_b |x|
        # and Y2 |b^-1| = upsilon_b, so k = (upsilon_f |f| + upsilon_b |x| + eta) / (1 - ub).
        k = tm["k"]
        np.multiply(np.abs(f), self._kf, out=k)
        k += self._kn * np.abs(nominal)
        k += self._k0
        sat = np.minimum(np.maximum(s * self._inv_phi, -1.0), 1.0)
        nominal -= k * sat
        np.divide(nominal, b, out=self.out)
        return self.out


class ComputedTorque(_PassiveLaw):
    """Computed-torque baseline: u = b^-1 ( -f + q_d'' - Kd e' - Kp e ).

    The paper gives no gains; the defaults Kp = lambda^2 = 100 and Kd = 2 lambda = 20 place
    both closed-loop poles at -lambda, the same bandwidth as the sliding surface.

    Args:
        params: Nominal arm parameters.
        reference: Desired passive trajectory.
        kp: Position gain [1/s^2].
        kd: Rate gain [1/s].
        b_floor: Floor on |b| near the singularity.
    """

    def __init__(
        self,
        params: ArmParams,
        reference: Reference,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
        b_floor: float | None = None,
    ) -> None:
        super().__init__(params, reference, LAMBDA, b_floor)
        self.kp, self.kd = gain("kp", kp), gain("kd", kd)

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        e, ed, qdd_ref = self._common(obs)
        tm = self.telemetry
        np.divide(qdd_ref - tm["f_hat"] - self.kd * ed - self.kp * e, tm["b_hat"], out=self.out)
        return self.out
