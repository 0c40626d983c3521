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
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from twin.kernel import kernel
from twin.plant.arm import Joint, paper_arm
from twin.plant.config import PlantConfig

if TYPE_CHECKING:
    from twin.plant.arm import Arm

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
    """Encoders, tachometer A/Ds and rate filters of the n joints of a batch of B arms.

    Every joint has an encoder; a motor joint with a tachometer (its ``tach_resolution``)
    reads its rate through the tachometer's A/D; every other joint's rate is the filtered
    derivative of its encoder (on the paper's arm: the shoulder's tachometer, the elbow's
    filter).  Every parameter is per variant and joint (arrays of shape (k, B)), so one
    batch can mix sensor options.  Tachometer noise is drawn from each variant's own
    generator in blocks of ``block`` samples, one simulated second at the sample rate (2900
    at the rig's 2.9 kHz), the tachometers' numbers of a sample in joint order; on one
    tachometer the numbers are the same as one draw of the whole run.

    Args:
        configs: One plant config per variant (B of them).
        rngs: One generator per variant (its run's single ``numpy.random.Generator``).
        saturated: Optional (r, B) bool buffer for the per-sample saturation flags (one
            row per motor; a motor without a tachometer never sets its row).
        arm: The arm (default: the paper's).
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        rngs: Sequence[np.random.Generator],
        saturated: NDArray[np.bool_] | None = None,
        arm: Arm | None = None,
    ) -> None:
        arm = arm or paper_arm()
        size, joints = len(configs), arm.joints
        self.n = arm.n
        self.tach_rows = np.array(
            [i for i in arm.motor_index if _tach_of(configs[0], joints[i])], np.intp
        )
        self.filter_rows = np.array([i for i in range(arm.n) if i not in self.tach_rows], np.intp)
        motors = list(arm.motor_index)
        self.tach_slot = np.array([motors.index(i) for i in self.tach_rows], np.intp)
        tach = [joints[i] for i in self.tach_rows]
        self.enabled = np.array([c.use_sensors for c in configs])
        self.all_on, self.all_off = bool(self.enabled.all()), not self.enabled.any()
        self.encoder_res = np.array(
            [[2.0 * math.pi / c.of("encoder_counts", j) for c in configs] for j in joints]
        ).reshape(arm.n, size)
        self.tach_res = _per(configs, tach, lambda c, j: c.of("tach_resolution", j))
        half = _per(configs, tach, lambda c, j: 2.0 ** (c.of("tach_bits", j) - 1))
        self.tach_lo, self.tach_hi = -half * self.tach_res, (half - 1) * self.tach_res
        self.tach_noise = _per(
            configs, tach, lambda c, j: c.of("tach_noise_std", j) if c.use_sensors else 0.0
        )
        self.noisy = np.flatnonzero((self.tach_noise > 0).any(axis=0))
        # Tachometer gain and offset (calibration parameters; identity by default).
        self.tach_scale = np.array([c.tach_scale if c.use_sensors else 1.0 for c in configs])
        self.tach_bias = np.array([c.tach_bias if c.use_sensors else 0.0 for c in configs])
        self.affine = bool((self.tach_scale != 1.0).any() or (self.tach_bias != 0.0).any())
        self.rngs = list(rngs)
        self.rate = configs[0].sample_rate_hz
        self.block = max(1, round(self.rate))  # noise samples drawn per variant at a time
        self.noise = np.zeros((self.block, len(tach), size))
        coef = np.array([butterworth2(c.velocity_filter_hz, c.sample_rate_hz) for c in configs])
        self.b0, self.b1, self.b2, self.a1, self.a2 = (coef[:, j].copy() for j in range(5))
        self.b0_rate = self.b0 * self.rate
        nf = len(self.filter_rows)
        self.prev = np.zeros((nf, size))
        # each filter's biquad states as rows of one (2, nf, B) array:
        # [s1; s2] = [2 x + s2; x] - qd [a1; a2]
        self._state = np.zeros((2, nf, size))
        self.s1, self.s2 = self._state
        self._a12 = np.stack([self.a1, self.a2])
        self._conv = np.array([self.tach_res, self.tach_lo, self.tach_hi]).reshape(3, -1, size)
        self.tmp = np.zeros((len(tach), size))  # the tachometers' signals before the A/D
        self.tach_saturated = np.zeros(size, dtype=np.int64)  # samples, all tachometers
        r = len(motors)
        self._sat = np.zeros((r, size), dtype=bool) if saturated is None else saturated
        self._off = ~self.enabled
        self._where = None if self.all_on else self.enabled
        self.faults: FaultSchedule | None = None  # sensor faults (twin.rig.faults), if any

    def reset(self, angles: Array, rates: Array) -> None:
        """Initializes the filters as if they had run at steady state.

        Args:
            angles: (n, B) joint angles [rad].
            rates: (n, B) joint rates [rad/s].
        """
        f = self.filter_rows
        self.prev[:] = np.floor(angles[f] / self.encoder_res[f]) * self.encoder_res[f]
        np.multiply(rates[f], 1.0 - self.b0, out=self.s1)
        np.multiply(rates[f], self.b2 - self.a2, out=self.s2)
        self.tach_saturated[:] = 0

    def read(self, k: int, true: Array, meas: Array) -> NDArray[np.bool_]:
        """Samples the sensors at control sample ``k``.

        Args:
            k: Sample index (selects the noise row).
            true: True state rows (n angles [rad], then n rates [rad/s]), shape (2n, B);
                a filtered joint's rate is used only where the sensors are off.
            meas: Output rows (n encoder readings [rad], n measured rates [rad/s]), shape
                (2n, B), written in place.

        Returns:
            Boolean array (r, B): the motors' tachometers saturated at this sample.
        """
        faults = self.faults
        if self.all_off:
            meas[:] = true
            if faults is not None:
                faults.apply("encoder", meas, k)
                self._true_rate_faults(faults, meas, k, None)
            return self._sat
        noise = self._noise_row(k)
        _encoders_and_signal(true, meas, self.encoder_res, self.tach_scale, self.tach_bias,
                             self.affine, noise, self.tmp, self.tach_rows)  # fmt: skip
        if faults is not None:  # encoder faults before the rates are differentiated;
            faults.apply("encoder", meas, k, self._where)  # tach faults on the signal before
            faults.apply("tach", self.tmp, k, self._where)  # the A/D
        _converter_and_filter(self.tmp, true, meas, self._conv, self.b0_rate, self.prev,
                              self._state, self._a12, self.enabled, self._sat,
                              self.tach_saturated, self.tach_rows, self.tach_slot,
                              self.filter_rows)  # fmt: skip
        if faults is not None and not self.all_on:  # ideal variants: the true state, faulted
            faults.apply("encoder", meas, k, self._off)
            self._true_rate_faults(faults, meas, k, self._off)
        return self._sat

    def _true_rate_faults(
        self, faults: FaultSchedule, meas: Array, k: int, where: NDArray[np.bool_] | None
    ) -> None:
        """The tachometer faults on the rates of ideal variants (their rows of ``meas``)."""
        rows = self.n + self.tach_rows
        if rows.size == 1:
            faults.apply("tach", meas[rows[0]], k, where)
        elif rows.size:
            block = meas[rows]  # a copy: the faults act on it, then it goes back
            faults.apply("tach", block, k, where)
            meas[rows] = block

    def _noise_row(self, k: int) -> Array | None:
        """The tachometers' noise of sample k (nt, B), drawn a block at a time; None: none."""
        if not self.noisy.size:
            return None
        row = k % self.block
        if row == 0:
            for i in self.noisy:  # once per simulated second, not per sample
                draw = self.rngs[i].standard_normal(self.block * self.noise.shape[1])
                self.noise[:, :, i] = draw.reshape(self.block, -1)
                self.noise[:, :, i] *= self.tach_noise[:, i]
        return self.noise[row]


def _tach_of(config: PlantConfig, joint: Joint) -> bool:
    """Whether a motor joint reads its rate through a tachometer."""
    return config.tach_resolution is not None or joint.tach_resolution is not None


def _per(configs: Sequence[PlantConfig], joints: Sequence[Joint], value: Any) -> Array:
    """(len(joints), B) of ``value(config, joint)``."""
    return np.array([[float(value(c, j)) for c in configs] for j in joints]).reshape(
        len(joints), len(configs)
    )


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
    tach_rows: NDArray[np.intp],
) -> None:
    """Every encoder (whole counts) into ``meas[:n]``; the tachometers' signals into ``signal``.

    A signal is tach_scale x' + tach_bias (when any variant has a gain or offset), plus the
    noise row (when any variant is noisy), each (nt, B) [rad/s].
    """
    n = res.shape[0]
    for i in range(true.shape[1]):
        for j in range(n):
            meas[j, i] = np.floor(true[j, i] / res[j, i]) * res[j, i]
        for t in range(tach_rows.shape[0]):
            x = true[n + tach_rows[t], i]
            if affine:
                x = x * scale[i] + bias[i]
            if noise is not None:
                x = noise[t, i] + x
            signal[t, i] = x


@kernel
def _converter_and_filter(
    signal: Array,
    true: Array,
    meas: Array,
    conv: Array,
    b0_rate: Array,
    prev: Array,
    state: Array,
    a12: Array,
    enabled: NDArray[np.bool_],
    sat: NDArray[np.bool_],
    saturated: NDArray[np.int64],
    tach_rows: NDArray[np.intp],
    tach_slot: NDArray[np.intp],
    filter_rows: NDArray[np.intp],
) -> None:
    """The tachometers' A/Ds into their rate rows; the other joints' filtered rates.

    A/D: round to the nearest count, clip, flag and count saturation.  Rate filter:
    backward difference of the joint's encoder, then the biquad (DF2T, states ``state``
    (2, nf, B)); a Butterworth low-pass has b1 = 2 b0 and b2 = b0, and the rate is folded
    into b0.  Variants with the sensors off read the true state (never saturated).

    Args:
        signal: The tachometers' signals (nt, B) [rad/s].
        true: True state rows (2n, B).
        meas: Measurement rows (2n, B): rows :n hold the encoders; the rate rows are
            written.
        conv: (3, nt, B): tachometer resolution [rad/s], A/D low and high ends [rad/s]
            (nonzero).
        b0_rate: (B,) b0 times the sample rate.
        prev: The filtered joints' encoders at the previous sample (nf, B) [rad], updated.
        state: The biquads' states (2, nf, B), updated.
        a12: The biquad's (a1, a2) rows (2, B).
        enabled: (B,) the variant has realistic sensors.
        sat: (r, B) bool, written at the tachometers' motor rows: saturated at this sample.
        saturated: (B,) saturated-sample counts (all tachometers), incremented.
        tach_rows: Each tachometer's joint.
        tach_slot: Each tachometer's motor row (of ``sat``).
        filter_rows: The joints whose rate is filtered.
    """
    n = true.shape[0] // 2
    for i in range(signal.shape[1]):
        hit_any = False
        for t in range(tach_rows.shape[0]):
            res = conv[0, t, i]
            x = np.rint(signal[t, i] / res) * res
            zd = np.minimum(np.maximum(x, conv[1, t, i]), conv[2, t, i])  # numpy's NaN rule
            meas[n + tach_rows[t], i] = zd
            hit = x != zd and enabled[i]
            sat[tach_slot[t], i] = hit
            if hit:
                saturated[i] += 1
            hit_any = hit_any or hit
        for f in range(filter_rows.shape[0]):
            j = filter_rows[f]
            d = (meas[j, i] - prev[f, i]) * b0_rate[i]  # b0 * rate * (q_k - q_k-1)
            prev[f, i] = meas[j, i]
            qd = d + state[0, f, i]
            meas[n + j, i] = qd
            state[0, f, i] = (d * 2.0 + state[1, f, i]) - qd * a12[0, i]  # [s1; s2] =
            state[1, f, i] = d - qd * a12[1, i]  # [2 d + s2; d] - qd [a1; a2]
        if not enabled[i]:
            for j in range(2 * n):
                meas[j, i] = true[j, i]
