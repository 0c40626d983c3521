"""The Sec IV simulation uncertainty, eqs. (41)-(42), realized in MuJoCo.

The paper's plant is q'' = (1 + a_f sin w t) f + (1 + a_b sin w t) b u with a_f = 0.5,
a_b = 0.2, w = 6 pi rad/s.  The uncertainty is matched to the input, so applying at the
active joint the extra torque

    tau_d = a_b sin(w t) u + a_f sin(w t) f / b

on top of the motor's u gives exactly q'' = f + b (u + tau_d) = the paper's q'', while z
still obeys eq. (38) (the elbow torque is zero).  f and b are those of the true plant
(payload included).  tau_d is recomputed at every physics substep from the state and time
at the substep's start and held over it.  It acts only while the brake is released
(f and b describe the free elbow).
"""

from __future__ import annotations

import math

import numpy as np

from twin.dynamics import reduced, torque_per_b
from twin.params import ArmParams


def uncertainty_torque(
    p: ArmParams,
    t: float,
    q: float,
    zd: float,
    qd: float,
    u: float,
    amp_f: float,
    amp_b: float,
    freq_hz: float,
) -> float:
    """tau_d [N m] that turns the true plant into eqs. (41)-(42) at time ``t`` [s].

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
    s = math.sin(2.0 * math.pi * freq_hz * t)
    return amp_b * s * u + amp_f * s * float(torque_per_b(p, q, zd, qd))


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
