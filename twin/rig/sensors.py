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
from twin.rig.computer import RateFilter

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
        # the computer's rate estimate of every joint without a tachometer
        self.filter = RateFilter(configs, self.filter_rows, self.encoder_res)
        self._conv = np.array([self.tach_res, self.tach_lo, self.tach_hi]).reshape(3, -1, size)
        self.tmp = np.zeros((len(tach), size))  # the tachometers' signals before the A/D
        self.tach_saturated = np.zeros(size, dtype=np.int64)  # samples, all tachometers
        r = len(motors)
        self._sat = np.zeros((r, size), dtype=bool) if saturated is None else saturated
        self._off = ~self.enabled
        self._off_any = bool(self._off.any())
        self._where = None if self.all_on else self.enabled
        self.faults: FaultSchedule | None = None  # sensor faults (twin.rig.faults), if any

    def reset(self, angles: Array, rates: Array) -> None:
        """Initializes the filters as if they had run at steady state.

        Args:
            angles: (n, B) joint angles [rad].
            rates: (n, B) joint rates [rad/s].
        """
        self.filter.reset(angles, rates)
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
        _converter(self.tmp, meas, self._conv, self.enabled, self._sat,
                   self.tach_saturated, self.tach_rows, self.tach_slot)  # fmt: skip
        self.filter(meas)  # the computer's side (twin.rig.computer)
        if self._off_any:  # ideal variants read the true state
            np.copyto(meas, true, where=self._off)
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
def _converter(
    signal: Array,
    meas: Array,
    conv: Array,
    enabled: NDArray[np.bool_],
    sat: NDArray[np.bool_],
    saturated: NDArray[np.int64],
    tach_rows: NDArray[np.intp],
    tach_slot: NDArray[np.intp],
) -> None:
    """The tachometers' A/Ds into their rate rows: the code times the resolution.

    Round to the nearest code, clip to the converter's range, flag and count saturation
    (variants with the sensors off are never saturated).

    Args:
        signal: The tachometers' signals (nt, B) [rad/s].
        meas: Measurement rows (2n, B): the tachometers' rate rows are written.
        conv: (3, nt, B): tachometer resolution [rad/s], A/D low and high ends [rad/s]
            (nonzero).
        enabled: (B,) the variant has realistic sensors.
        sat: (r, B) bool, written at the tachometers' motor rows: saturated at this sample.
        saturated: (B,) saturated-sample counts (all tachometers), incremented.
        tach_rows: Each tachometer's joint.
        tach_slot: Each tachometer's motor row (of ``sat``).
    """
    n = meas.shape[0] // 2
    for i in range(signal.shape[1]):
        for t in range(tach_rows.shape[0]):
            res = conv[0, t, i]
            x = np.rint(signal[t, i] / res) * res + 0.0  # code 0 reads +0, never -0
            zd = np.minimum(np.maximum(x, conv[1, t, i]), conv[2, t, i])  # numpy's NaN rule
            meas[n + tach_rows[t], i] = zd
            hit = x != zd and enabled[i]
            sat[tach_slot[t], i] = hit
            if hit:
                saturated[i] += 1
