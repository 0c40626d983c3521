"""Reference trajectories with exact first and second derivatives, batched over time arrays.

Each reference is called as ``ref(t, q, qd, qdd)`` with ``t`` of shape (B,) [s] and writes
the desired angle [rad], rate [rad/s] and acceleration [rad/s^2] into the three output
arrays of the same shape.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kernel import kernel

Array = NDArray[np.float64]


class Reference(Protocol):
    """A desired trajectory q_d(t) with its derivatives."""

    def __call__(self, t: Array, q: Array, qd: Array, qdd: Array) -> None:
        """Writes q_d, q_d', q_d'' at times ``t`` into ``q``, ``qd``, ``qdd`` (shape (B,))."""
        ...


#: Eq. (45)'s amplitude A [rad] and frequency w [rad/s] (Sec IV and V.C).
EQ45_AMPLITUDE, EQ45_OMEGA = math.pi / 4, math.pi


class CosineTracking:
    """Eq. (45): q_d = -A (1 - cos w t), A = pi/4, w = pi rad/s (Sec IV and V.C).

    Args:
        amplitude: A [rad].
        omega: w [rad/s].
    """

    def __init__(self, amplitude: float = EQ45_AMPLITUDE, omega: float = EQ45_OMEGA) -> None:
        self.a, self.w = amplitude, omega
        self._rate_gain, self._acc_gain = -amplitude * omega, -amplitude * omega * omega

    def __call__(self, t: Array, q: Array, qd: Array, qdd: Array) -> None:
        """Writes the reference at ``t`` (one axis, as every reference)."""
        _cosine(t, self.w, self.a, self._rate_gain, self._acc_gain, q, qd, qdd)


@kernel
def _cosine(
    t: Array, w: float, a: float, rate_gain: float, acc_gain: float, q: Array, qd: Array, qdd: Array
) -> None:
    """Eq. (45) and its derivatives at times ``t`` (n,) into ``q``, ``qd``, ``qdd`` (n,)."""
    for i in range(t.shape[0]):
        x = t[i] * w
        c = math.cos(x)
        q[i] = c * a - a  # -A + A cos(w t)
        qd[i] = math.sin(x) * rate_gain
        qdd[i] = c * acc_gain


class Step:
    """Constant target (the Sec V.B 60 deg step: ``Step(math.pi / 3)``) [rad]."""

    def __init__(self, target: ArrayLike = math.pi / 3) -> None:
        self.target = np.asarray(target, dtype=float)

    def __call__(self, t: Array, q: Array, qd: Array, qdd: Array) -> None:
        """Writes the target and zero derivatives."""
        q[:] = self.target
        qd[:] = 0.0
        qdd[:] = 0.0


class MinimumJerk:
    """Minimum-jerk point-to-point motion from ``start`` to ``target`` over ``duration``.

    q_d = start + (target - start) (10 s^3 - 15 s^4 + 6 s^5), s = (t - t0) / duration,
    clamped to [0, 1]: at rest before t0 and after t0 + duration.  ``start``, ``target``
    and ``t0`` may be arrays of shape (B,) and be changed between calls (a supervisor
    re-plans by assigning them).

    Args:
        start: Initial angle [rad].
        target: Final angle [rad].
        duration: Motion time [s], > 0.
        t0: Start time [s].
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, duration: float, t0: ArrayLike = 0.0):
        if not duration > 0:
            raise ValueError(f"MinimumJerk duration must be > 0 s, got {duration!r}")
        self.start = np.array(start, dtype=float)
        self.target = np.array(target, dtype=float)
        self.t0 = np.array(t0, dtype=float)
        self.duration = float(duration)

    def __call__(self, t: Array, q: Array, qd: Array, qdd: Array) -> None:
        """Writes the profile at ``t``."""
        s = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        d = self.target - self.start
        s2 = s * s
        q[:] = self.start + d * s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        qd[:] = d * s2 * (30.0 - 60.0 * s + 30.0 * s2) / self.duration
        qdd[:] = d * s * (60.0 - 180.0 * s + 120.0 * s2) / self.duration**2
