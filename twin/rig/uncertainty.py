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
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from twin.plant.dynamics import reduced, torque_per_b
from twin.plant.params import ArmParams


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

    Batched: every argument broadcasts (shape (B,) for a batch; ``p`` may be stacked).
    Where H21 = 0 the term f / b is infinite and tau_d is returned as 0 (the elbow
    cannot be steered there; the plant then runs without the uncertainty).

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
    s = np.sin((2.0 * np.pi) * freq_hz * t)
    tau = s * (amp_b * u + amp_f * torque_per_b(p, q, zd, qd))
    if not math.isfinite(float(tau.sum())):  # only at H21 = 0 exactly
        tau = np.where(np.isfinite(tau), tau, 0.0)
    return tau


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
