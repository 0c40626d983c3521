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

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.controllers.base import ControllerBase, Observation, gain
from twin.kernel import kernel
from twin.plant.dynamics import arm_rows, reduced, reduced1
from twin.plant.nominal import NOMINAL
from twin.plant.params import ArmParams

Array = NDArray[np.float64]

# Sec IV: "lambda was chosen to be 10", "Phi was selected as 2.0", "eta is chosen to be 40",
# uncertainty bounds Y1 = 0.5 |f|, Y2 = 0.2 |b|.  CTC: the paper gives no gains; Kp =
# lambda^2 and Kd = 2 lambda put both poles at -lambda (the sliding surface's bandwidth).
LAMBDA, PHI, ETA, UPSILON_F, UPSILON_B = 10.0, 2.0, 40.0, 0.5, 0.2
KP, KD = LAMBDA**2, 2.0 * LAMBDA
#: The nominal |b| is floored at this fraction of |b(q = 0)| near the singularity (any arm:
#: b's singular values, of the smallest at theta = 0; ``twin.controllers.multi_input``).
B_FLOOR_FRACTION = 0.05


@kernel
def _errors_and_model(gains: Array, arm: Array, b_floor: float, obs: tuple, out: tuple) -> None:
    """Per variant: e, e', s = e' + lambda e and the nominal (f, b) of eq. (39), b floored.

    Args:
        gains: (G, B) gain rows; row 0 is lambda [1/s].
        arm: (3, B) rows of ``twin.plant.dynamics.arm_rows``.
        b_floor: Floor on |b| [rad/(s^2 N m)].
        obs: (q, q_ref, qd, qd_ref, zd), each (B,).
        out: (e, ed, s, f, b, singular), each (B,), written in place (singular counted).
    """
    q, q_ref, qd, qd_ref, zd = obs
    e, ed, s, f, b, singular = out
    for i in range(q.shape[0]):
        e[i] = q[i] - q_ref[i]
        ed[i] = qd[i] - qd_ref[i]
        fi, bi = reduced1(arm[0, i], arm[1, i], arm[2, i], q[i], zd[i], qd[i])
        if abs(bi) < b_floor:  # near the singularity: floored, its sign kept (- at b = 0)
            bi = math.copysign(b_floor, -1.0 if bi == 0.0 else bi)
            singular[i] += 1
        f[i], b[i] = fi, bi
        s[i] = e[i] * gains[0, i] + ed[i]


class _PassiveLaw(ControllerBase):
    """Shared part: errors against the reference, nominal f and b, telemetry buffers.

    Subclasses name their gains in ``_gain_names`` (lambda first); ``_ensure`` broadcasts
    them to (B,) rows once per batch size (and ``reset`` once per run), for the kernels.
    """

    telemetry_names: tuple[str, ...] = ("s", "f_hat", "b_hat")
    batched_params = True
    _gain_names: tuple[str, ...] = ("lam",)

    def __init__(self, params: ArmParams | None, lam: ArrayLike, b_floor: float | None):
        super().__init__()
        self.params = NOMINAL if params is None else params
        self.lam = gain("lambda", lam, positive=True)
        b0 = abs(float(reduced(self.params, 0.0, 0.0, 0.0)[1]))
        self.b_floor = B_FLOOR_FRACTION * b0 if b_floor is None else float(b_floor)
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
            self._rows(size)

    def _rows(self, size: int) -> None:
        """The gains and the model as (G, B) and (3, B) rows for the kernels."""
        gains = [np.broadcast_to(getattr(self, name), (size,)) for name in self._gain_names]
        self._gains = np.array(gains, dtype=float)
        self._arm = arm_rows(self.params, size)
        tm = self.telemetry
        self._out = (self.e, self.ed, tm["s"], tm["f_hat"], tm["b_hat"], self.singular_samples)

    def reset(self) -> None:
        """Clears the singularity counter; re-reads the gains (they may have been changed)."""
        self.singular_samples[:] = 0
        if self._size:
            self._rows(self._size)

    def _common(self, obs: Observation) -> tuple[Array, Array, Array]:
        """Errors e, e', the nominal (f, b) with b floored, and q_d'' -> (e, e', qdd_ref)."""
        self._ensure(obs.t.shape[0])
        args = (obs.q, obs.q_ref, obs.qd, obs.qd_ref, obs.zd)
        _errors_and_model(self._gains, self._arm, self.b_floor, args, self._out)
        return self.e, self.ed, obs.qdd_ref


@kernel
def _sliding_mode(
    gains: Array, ed: Array, qdd_ref: Array, f: Array, b: Array, s: Array, k: Array, u: Array
) -> None:
    """Eqs. (48)-(49) per variant: the gain k and the torque u, written in place.

    ``gains`` rows: lambda, upsilon_f / (1 - ub), upsilon_b / (1 - ub), eta / (1 - ub),
    1 / Phi; the other arrays are (B,).
    """
    for i in range(u.shape[0]):
        lam, kf, kn, k0, inv_phi = gains[0, i], gains[1, i], gains[2, i], gains[3, i], gains[4, i]
        nominal = qdd_ref[i] - f[i]
        nominal -= lam * ed[i]  # -f + q_d'' - lambda e'   [rad/s^2]
        # Eq. (49) with Y1 = upsilon_f |f| and Y2 = upsilon_b |b|: Y2 |b^-1 x| = upsilon_b |x|
        # and Y2 |b^-1| = upsilon_b, so k = (upsilon_f |f| + upsilon_b |x| + eta) / (1 - ub).
        ki = abs(f[i]) * kf
        ki += kn * abs(nominal)
        ki += k0
        k[i] = ki
        sat = np.minimum(np.maximum(s[i] * inv_phi, -1.0), 1.0)  # numpy's NaN rule
        nominal -= ki * sat
        u[i] = nominal / b[i]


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
    _gain_names = ("lam", "_kf", "_kn", "_k0", "_inv_phi")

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
        tm = self.telemetry
        if size != self._size:  # new buffers: the (constant) boundary layer, once
            tm["phi"][:] = self.phi
        _sliding_mode(
            self._gains, ed, qdd_ref, tm["f_hat"], tm["b_hat"], tm["s"], tm["k"], self.out
        )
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
