"""The Sec IV simulation uncertainty, eqs. (41)-(42), realized in MuJoCo.

The paper's plant is q'' = (1 + a_f sin w t) f + (1 + a_b sin w t) b u with a_f = 0.5,
a_b = 0.2, w = 6 pi rad/s.  The uncertainty is matched to the input, so applying at the
shoulder the extra torque

    tau_d = a_b sin(w t) u + a_f sin(w t) f / b

on top of the motor's u gives exactly q'' = f + b (u + tau_d) = the paper's q'', while z
still obeys eq. (38) (the elbow torque is zero).  f and b are those of the true plant
(payload included).  tau_d is computed from the state at each 2.9 kHz sample and held over
the period, like the motor torque.  It acts only while the brake is released (f and b
describe the free elbow).

Near the elbow's singularity (H21 = 0, abs(q) = 120.8 deg) b -> 0 and f / b grows without
bound: realizing a 50 % change of f through the shoulder would take an unbounded torque.
The rig's drive cannot apply more than its rated torque, so the twin caps abs(tau_d) at a
physical bound (``PlantConfig.uncertainty_cap``, default the motor's rated joint torque,
229.585 N m) with :func:`cap_torque` and counts the capped samples.  Inside the paper's
envelope (eq. (45) for 4 s) abs(tau_d) stays below 2 N m and the cap never binds.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kernel import kernel
from twin.plant.dynamics import flat_inputs, reduced, torque_per_b1
from twin.plant.params import ArmParams

Array = NDArray[np.float64]


@kernel
def uncertainty_into(
    arm: Array,
    t: Array,
    omega: Array,
    amp: Array,
    state: tuple,
    engaged: NDArray[np.bool_],
    cap: Array,
    out: Array,
) -> bool:
    """tau_d = sin(w t) (amp_b u + amp_f f / b) per variant into ``out`` [N m].

    Zero where the brake is engaged (f and b describe the free elbow).

    Args:
        arm: (3, B) true arm rows (``twin.plant.dynamics.arm_rows``).
        t: Time [s], (B,).
        omega: w [rad/s], (B,).
        amp: (2, B) rows: the amplitudes on f and on b.
        state: (q [rad], z' [rad/s], q' [rad/s], u [N m] the motor torque at the joint),
            each (B,).
        engaged: (B,) the brake is engaged.
        cap: (B,) bound on |tau_d| [N m] (:func:`cap_torque` applies it).
        out: (B,) written.

    Returns:
        Every tau_d is finite and within its cap (else the caller repairs them).
    """
    q, zd, qd, u = state
    within = True
    for i in range(out.shape[0]):
        s = math.sin(omega[i] * t[i])
        term = amp[0, i] * torque_per_b1(arm[0, i], arm[1, i], arm[2, i], q[i], zd[i], qd[i])
        term += amp[1, i] * u[i]  # amp_b u + amp_f f / b: addition commutes exactly
        tau = 0.0 if engaged[i] else s * term
        out[i] = tau
        within = within and abs(tau) <= cap[i]
    return within


def uncertainty_torque(
    p: ArmParams,
    t: ArrayLike,
    q: ArrayLike,
    zd: ArrayLike,
    qd: ArrayLike,
    u: ArrayLike,
    amp_f: ArrayLike,
    amp_b: ArrayLike,
    freq_hz: ArrayLike,
) -> np.ndarray:
    """tau_d [N m] that turns the true plant into eqs. (41)-(42) at time ``t`` [s].

    Every argument broadcasts (shape (B,) for a batch; ``p`` may be stacked); the result
    has the broadcast shape.  Where H21 = 0 the term f / b is infinite and tau_d is
    returned as 0 (the elbow cannot be steered there; the plant then runs without the
    uncertainty).  The rig evaluates the same kernel, :func:`uncertainty_into`, per sample.

    Args:
        p: True arm parameters.
        t: Time [s].
        q: Passive angle [rad].
        zd: Active rate [rad/s].
        qd: Passive rate [rad/s].
        u: Motor torque at the joint [N m].
        amp_f: Amplitude on f.
        amp_b: Amplitude on b.
        freq_hz: Frequency of the sine [Hz].
    """
    w = (2.0 * np.pi) * np.asarray(freq_hz, dtype=float)
    shape, arm, (t1, w1, af, ab, q1, zd1, qd1, u1) = flat_inputs(
        p, t, w, amp_f, amp_b, q, zd, qd, u
    )
    tau, free, no_cap = np.empty(t1.size), np.zeros(t1.size, bool), np.full(t1.size, np.inf)
    uncertainty_into(arm, t1, w1, np.array([af, ab]), (q1, zd1, qd1, u1), free, no_cap, tau)
    tau[~np.isfinite(tau)] = 0.0  # only at H21 = 0 exactly
    return tau.reshape(shape)[()]


def cap_torque(tau: np.ndarray, cap: np.ndarray, capped: np.ndarray) -> None:
    """Clips ``tau`` (B,) [N m] in place to +-``cap`` (B,) [N m]; counts clipped samples.

    The common case (nothing beyond the cap) costs two array operations.

    Args:
        tau: Disturbance torques, (B,), changed in place.
        cap: Bounds [N m], (B,), > 0.
        capped: Per-variant counts of clipped samples, (B,) integers, incremented in place.
    """
    over = np.abs(tau) > cap
    if over.any():
        capped += over
        np.clip(tau, -cap, cap, out=tau)


def uncertain_reduced(
    p: ArmParams,
    t: np.ndarray,
    q: np.ndarray,
    zd: np.ndarray,
    qd: np.ndarray,
    amp_f: float = 0.5,
    amp_b: float = 0.2,
    freq_hz: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(f_u, b_u) of eqs. (41)-(42), batched: the reference the twin is tested against."""
    f, b = reduced(p, q, zd, qd)
    s = np.sin(2.0 * np.pi * freq_hz * np.asarray(t))
    return (1.0 + amp_f * s) * f, (1.0 + amp_b * s) * b
