"""The rig's computer: what the 80486 did with the hardware's whole numbers (Sec V.A).

The hardware hands the computer integers: each encoder's counter (``twin.rig.sensors``
quantises the angle to whole counts) and each tachometer's 12-bit A/D code; the computer
turns them into radians and rad/s, estimates every joint's rate that has no tachometer by
the backward difference of its encoder and a 2nd-order Butterworth low-pass, and turns its
torque command into a D/A code (``twin.rig.actuator`` converts the code).

Both the in-process rig (``twin.rig.sensors.Sensors`` reads through :class:`RateFilter`)
and a controller outside the twin (``twin.sil.client``: counts and codes off the wire,
:func:`readings`, then the same filter and :func:`dac_codes`) run this code, so a remote
controller sees the bits an in-process one sees.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twin.kernel import kernel
from twin.plant.config import PlantConfig

Array = NDArray[np.float64]


def butterworth2(
    cutoff_hz: float, sample_rate_hz: float
) -> tuple[float, float, float, float, float]:
    """Discrete 2nd-order Butterworth low-pass by the pre-warped bilinear transform.

    Returns:
        (b0, b1, b2, a1, a2) of y_k = b0 x_k + b1 x_{k-1} + b2 x_{k-2} - a1 y_{k-1} - a2 y_{k-2};
        unit gain at DC.
    """
    import math

    k = math.tan(math.pi * cutoff_hz / sample_rate_hz)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    return b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm


class RateFilter:
    """The computer's rate estimate of the joints without a tachometer, for B arms.

    Args:
        configs: B plant configs (each its cut-off ``velocity_filter_hz`` and rate).
        rows: The filtered joints (indices into the n joints).
        encoder_res: (n, B) encoder resolutions [rad per count].
    """

    def __init__(
        self, configs: Sequence[PlantConfig], rows: np.ndarray, encoder_res: Array
    ) -> None:
        self.rows, self.res = rows, encoder_res[rows]
        coef = np.array([butterworth2(c.velocity_filter_hz, c.sample_rate_hz) for c in configs])
        self.b0, self.b1, self.b2, self.a1, self.a2 = (coef[:, j].copy() for j in range(5))
        self.b0_rate = self.b0 * configs[0].sample_rate_hz
        self.prev = np.zeros((len(rows), len(configs)))  # the readings of the last sample
        # each filter's biquad states as rows of one (2, nf, B) array:
        # [s1; s2] = [2 x + s2; x] - qd [a1; a2]
        self.state = np.zeros((2, len(rows), len(configs)))
        self._a12 = np.stack([self.a1, self.a2])

    def reset(self, angles: Array, rates: Array) -> None:
        """As if the filters had run at steady state at (n, B) angles [rad], rates [rad/s]."""
        f = self.rows
        self.prev[:] = np.floor(angles[f] / self.res) * self.res
        np.multiply(rates[f], 1.0 - self.b0, out=self.state[0])
        np.multiply(rates[f], self.b2 - self.a2, out=self.state[1])

    def __call__(self, meas: Array) -> None:
        """The filtered joints' rates into ``meas`` (2n, B) from its encoder rows [rad]."""
        _filter(meas, self.b0_rate, self.prev, self.state, self._a12, self.rows)


@kernel
def _filter(
    meas: Array,
    b0_rate: Array,
    prev: Array,
    state: Array,
    a12: Array,
    filter_rows: NDArray[np.intp],
) -> None:
    """Backward difference of each filtered joint's encoder, then the biquad (DF2T).

    A Butterworth low-pass has b1 = 2 b0 and b2 = b0, and the rate is folded into b0.

    Args:
        meas: Measurement rows (2n, B): rows :n hold the encoders [rad]; the filtered
            joints' rate rows are written [rad/s].
        b0_rate: (B,) b0 times the sample rate.
        prev: The filtered joints' encoders at the previous sample (nf, B) [rad], updated.
        state: The biquads' states (2, nf, B), updated.
        a12: The biquad's (a1, a2) rows (2, B).
        filter_rows: The joints whose rate is filtered.
    """
    n = meas.shape[0] // 2
    for i in range(meas.shape[1]):
        for f in range(filter_rows.shape[0]):
            j = filter_rows[f]
            d = (meas[j, i] - prev[f, i]) * b0_rate[i]  # b0 * rate * (q_k - q_k-1)
            prev[f, i] = meas[j, i]
            qd = d + state[0, f, i]
            meas[n + j, i] = qd
            state[0, f, i] = (d * 2.0 + state[1, f, i]) - qd * a12[0, i]  # [s1; s2] =
            state[1, f, i] = d - qd * a12[1, i]  # [2 d + s2; d] - qd [a1; a2]


def readings(
    counts: Array,
    codes: Array,
    encoder_res: Array,
    tach_res: Array,
    tach_rows: np.ndarray,
    meas: Array,
) -> None:
    """Counts and A/D codes into ``meas`` rows: radians, and the tachometers' rad/s.

    Args:
        counts: (n, B) absolute encoder counts (whole numbers).
        codes: (nt, B) tachometer A/D codes (whole numbers, clipped by the A/D).
        encoder_res: (n, B) [rad per count].
        tach_res: (nt, B) [rad/s per code].
        tach_rows: Each tachometer's joint.
        meas: (2n, B), written: the encoder rows and the tachometers' rate rows (the
            filter writes the others).
    """
    n = counts.shape[0]
    np.multiply(counts, encoder_res, out=meas[:n])
    if len(tach_rows):
        meas[n + tach_rows] = codes * tach_res


def dac_codes(torque: Array, torque_per_code: Array) -> Array:
    """The D/A codes of torque commands [N m] (nearest; the converter clips): rint(u / lsb)."""
    return np.rint(torque / torque_per_code)
