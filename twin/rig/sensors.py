"""The rig's sensors as the 80486 sees them (Sec V.A), vectorized over a batch axis.

* Encoders on both joints: 1000 counts/rev at the joint (0.006283 rad).  The paper's stated
  resolution equals 2 pi / 1000, so no x4 quadrature decoding is applied.  An incremental
  encoder reports whole counts: the reading is floor(angle / resolution) * resolution.
* Active-joint tachometer into the 12-bit A/D (the signal tach_scale z' + tach_bias, 1 and 0
  by default, calibration parameters): resolution 0.0005411 rad/s per count, so
  the A/D spans counts -2048 ... 2047, i.e. -1.108 ... +1.108 rad/s at the joint.  Readings
  outside are clipped and counted.  Gaussian noise (default one count rms, an assumption
  for an analog tachometer's ripple) is added before the A/D.
* Elbow rate: backward difference of the elbow encoder (one count per sample
  is 2 pi / 1000 * 2900 = 18.2 rad/s) filtered by a 2nd-order Butterworth low-pass
  (bilinear transform, pre-warped; default cut-off 25 Hz).  Its low-frequency lag is
  sqrt(2) / (2 pi fc) + T / 2 (9.17 ms at 25 Hz and 2.9 kHz), see :func:`filter_lag`.

All state is preallocated; :meth:`Sensors.read` writes into caller-owned arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from twin.kernel import kernel
from twin.plant.config import PlantConfig

if TYPE_CHECKING:
    from twin.rig.faults import FaultSchedule

Array = NDArray[np.float64]


def quantize_floor(x: Array, resolution: float, out: Array) -> Array:
    """Incremental-encoder reading: floor(x / resolution) * resolution, written to ``out``."""
    np.divide(x, resolution, out=out)
    np.floor(out, out=out)
    out *= resolution
    return out


def butterworth2(
    cutoff_hz: float, sample_rate_hz: float
) -> tuple[float, float, float, float, float]:
    """Discrete 2nd-order Butterworth low-pass by the pre-warped bilinear transform.

    Returns:
        (b0, b1, b2, a1, a2) of y_k = b0 x_k + b1 x_{k-1} + b2 x_{k-2} - a1 y_{k-1} - a2 y_{k-2};
        unit gain at DC.
    """
    k = math.tan(math.pi * cutoff_hz / sample_rate_hz)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    return b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm


def filter_lag(cutoff_hz: float, sample_rate_hz: float) -> float:
    """Low-frequency delay of the elbow-rate estimate [s].

    A 2nd-order Butterworth's group delay at DC is sqrt(2) / omega_c; the backward
    difference adds half a sample.
    """
    return math.sqrt(2.0) / (2.0 * math.pi * cutoff_hz) + 0.5 / sample_rate_hz


class Sensors:
    """Encoders, tachometer A/D and elbow-rate filter for a batch of B arms.

    Every parameter is per variant (arrays of shape (B,)), so one batch can mix sensor
    options.  Tachometer noise is drawn from each variant's own generator in blocks of
    ``block`` samples, one simulated second at the sample rate (2900 at the rig's 2.9 kHz);
    the numbers are the same as one draw of the whole run.

    Args:
        configs: One plant config per variant (B of them).
        rngs: One generator per variant (its run's single ``numpy.random.Generator``).
        saturated: Optional (B,) bool buffer for the per-sample saturation flags.
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        rngs: Sequence[np.random.Generator],
        saturated: NDArray[np.bool_] | None = None,
    ) -> None:
        size = len(configs)
        self.enabled = np.array([c.use_sensors for c in configs])
        self.all_on, self.all_off = bool(self.enabled.all()), not self.enabled.any()
        self.encoder_res = np.array([2.0 * math.pi / c.encoder_counts for c in configs])
        self.tach_res = np.array([c.tach_resolution for c in configs])
        half = np.array([2.0 ** (c.converter_bits - 1) for c in configs])
        self.tach_lo, self.tach_hi = -half * self.tach_res, (half - 1) * self.tach_res
        self.tach_noise = np.array([c.tach_noise_std if c.use_sensors else 0.0 for c in configs])
        self.noisy = np.flatnonzero(self.tach_noise > 0)
        # Tachometer gain and offset (calibration parameters; identity by default).
        self.tach_scale = np.array([c.tach_scale if c.use_sensors else 1.0 for c in configs])
        self.tach_bias = np.array([c.tach_bias if c.use_sensors else 0.0 for c in configs])
        self.affine = bool((self.tach_scale != 1.0).any() or (self.tach_bias != 0.0).any())
        self.rngs = list(rngs)
        self.rate = configs[0].sample_rate_hz
        self.block = max(1, round(self.rate))  # noise samples drawn per variant at a time
        self.noise = np.zeros((self.block, size))
        coef = np.array([butterworth2(c.velocity_filter_hz, c.sample_rate_hz) for c in configs])
        self.b0, self.b1, self.b2, self.a1, self.a2 = (coef[:, j].copy() for j in range(5))
        self.b0_rate = self.b0 * self.rate
        self.prev = np.zeros(size)
        # the biquad's two states as rows of one (2, B) array, updated by one expression:
        # [s1; s2] = [2 x + s2; x] - qd [a1; a2]
        self._state = np.zeros((2, size))
        self.s1, self.s2 = self._state
        self._a12 = np.stack([self.a1, self.a2])
        self._conv = np.array([self.tach_res, self.tach_lo, self.tach_hi, self.b0_rate])
        self.tmp = np.zeros(size)  # the tachometer's signal before the A/D [rad/s]
        self.tach_saturated = np.zeros(size, dtype=np.int64)
        self._sat = np.zeros(size, dtype=bool) if saturated is None else saturated
        self._off = ~self.enabled
        self._where = None if self.all_on else self.enabled
        self.faults: FaultSchedule | None = None  # sensor faults (twin.rig.faults), if any

    def reset(self, q: Array, qd: Array) -> None:
        """Initializes the filter as if it had run at steady state with rate ``qd`` [rad/s]."""
        quantize_floor(q, self.encoder_res, self.prev)
        np.multiply(qd, 1.0 - self.b0, out=self.s1)
        np.multiply(qd, self.b2 - self.a2, out=self.s2)
        self.tach_saturated[:] = 0

    def read(self, k: int, true: Array, meas: Array) -> NDArray[np.bool_]:
        """Samples the sensors at control sample ``k``.

        Args:
            k: Sample index (selects the noise row).
            true: True state rows (z [rad], q [rad], z' [rad/s], q' [rad/s]), shape (4, B);
                q' is used only where the sensors are off (it is estimated otherwise).
            meas: Output rows (active encoder, elbow encoder [rad], tachometer, filtered
                elbow rate [rad/s]), shape (4, B), written in place.

        Returns:
            Boolean array (B,): the tachometer saturated at this sample.
        """
        faults = self.faults
        if self.all_off:
            meas[:] = true
            if faults is not None:
                faults.apply("encoder", meas, k)
                faults.apply("tach", meas[2], k)
            return self._sat
        noise = self._noise_row(k)
        _encoders_and_signal(true, meas, self.encoder_res, self.tach_scale, self.tach_bias,
                             self.affine, noise, self.tmp)  # fmt: skip
        if faults is not None:  # encoder faults before the elbow rate is differentiated;
            faults.apply("encoder", meas, k, self._where)  # tach faults on the signal before
            faults.apply("tach", self.tmp, k, self._where)  # the A/D
        _converter_and_filter(self.tmp, true, meas, self._conv, self.prev, self._state,
                              self._a12, self.enabled, self._sat, self.tach_saturated)  # fmt: skip
        if faults is not None and not self.all_on:  # ideal variants: the true state, faulted
            faults.apply("encoder", meas, k, self._off)
            faults.apply("tach", meas[2], k, self._off)
        return self._sat

    def _noise_row(self, k: int) -> Array | None:
        """The tachometer noise of sample k (B,), drawn a block at a time; None: no noise."""
        if not self.noisy.size:
            return None
        row = k % self.block
        if row == 0:
            for i in self.noisy:  # once per simulated second, not per sample
                self.noise[:, i] = self.rngs[i].standard_normal(self.block)
                self.noise[:, i] *= self.tach_noise[i]
        return self.noise[row]


@kernel
def _encoders_and_signal(
    true: Array,
    meas: Array,
    res: Array,
    scale: Array,
    bias: Array,
    affine: bool,
    noise: Array | None,
    signal: Array,
) -> None:
    """Both encoders (whole counts) into ``meas[0:2]``; the tachometer signal into ``signal``.

    The signal is tach_scale z' + tach_bias (when any variant has a gain or offset), plus
    the noise row (when any variant is noisy), all (B,) [rad/s].
    """
    for i in range(true.shape[1]):
        meas[0, i] = np.floor(true[0, i] / res[i]) * res[i]
        meas[1, i] = np.floor(true[1, i] / res[i]) * res[i]
        x = true[2, i]
        if affine:
            x = x * scale[i] + bias[i]
        if noise is not None:
            x = noise[i] + x
        signal[i] = x


@kernel
def _converter_and_filter(
    signal: Array,
    true: Array,
    meas: Array,
    conv: Array,
    prev: Array,
    state: Array,
    a12: Array,
    enabled: NDArray[np.bool_],
    sat: NDArray[np.bool_],
    saturated: NDArray[np.int64],
) -> None:
    """The 12-bit A/D of the signal into ``meas[2]``; the elbow rate into ``meas[3]``.

    A/D: round to the nearest count, clip, flag and count saturation.  Elbow rate: backward
    difference of the elbow encoder, then the biquad (DF2T, states ``state`` (2, B)); a
    Butterworth low-pass has b1 = 2 b0 and b2 = b0, and the rate is folded into b0.
    Variants with the sensors off read the true state (never saturated).

    Args:
        signal: The tachometer signal (B,) [rad/s].
        true: True state rows (4, B).
        meas: Measurement rows (4, B): rows 0-1 hold the encoders; rows 2-3 are written.
        conv: (4, B) rows: tachometer resolution [rad/s], A/D low and high ends [rad/s]
            (nonzero), b0 times the sample rate.
        prev: The elbow encoder at the previous sample (B,) [rad], updated.
        state: The biquad's states (2, B), updated.
        a12: The biquad's (a1, a2) rows (2, B).
        enabled: (B,) the variant has realistic sensors.
        sat: (B,) bool, written: the tachometer saturated at this sample.
        saturated: (B,) saturated-sample counts, incremented.
    """
    for i in range(signal.shape[0]):
        res = conv[0, i]
        x = np.rint(signal[i] / res) * res
        zd = np.minimum(np.maximum(x, conv[1, i]), conv[2, i])  # numpy's NaN rule
        meas[2, i] = zd
        hit = x != zd
        d = (meas[1, i] - prev[i]) * conv[3, i]  # b0 * rate * (q_k - q_k-1)
        prev[i] = meas[1, i]
        qd = d + state[0, i]
        meas[3, i] = qd
        state[0, i] = (d * 2.0 + state[1, i]) - qd * a12[0, i]  # [s1; s2] = [2 d + s2; d]
        state[1, i] = d - qd * a12[1, i]  # - qd [a1; a2]
        if not enabled[i]:
            meas[0, i], meas[1, i], meas[2, i], meas[3, i] = (
                true[0, i],
                true[1, i],
                true[2, i],
                true[3, i],
            )
            hit = False
        sat[i] = hit
        if hit:
            saturated[i] += 1
