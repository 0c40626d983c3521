"""Robustness-test effects of the rig, off by default: motor response, noises, torque pulses.

These are the perturbations of a robustness scorecard (``twin score``; the double_pendulum
benchmark's "torque response", "torque noise", "velocity noise" and "perturbations"), each a
:class:`twin.plant.config.PlantConfig` option that is off (1 or 0) by default:

* :class:`MotorResponse` - the motor's torque follows the D/A output with the first-order
  response tau_k = tau_{k-1} + k (tau_DA - tau_{k-1}) and carries Gaussian noise; the sum is
  clipped to the rated torque (the amplifier's limit);
* :class:`RateNoise` - Gaussian noise on the elbow-rate estimate, after its filter;
* :class:`TorquePulses` - random Gaussian torque pulses on both joints (an external push):
  a Poisson process of pulse centres per joint, each pulse of peak +-A with a random sign
  and a Gaussian shape in time of standard deviation ``perturbation_width``.

Each effect draws from a generator of its own per variant, in blocks of one simulated
second (per-variant Python work once per second, numpy over the batch per sample), so a
variant's numbers are the same in a batch as alone.  With an effect off for every variant of
a batch its component does not exist (``None`` in ``twin.rig.io.RigIO``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twin.plant.config import PlantConfig

Array = NDArray[np.float64]
#: Generator streams, default_rng([seed, STREAM]): 0 is the tachometer's (the plain seed),
#: 1 the loop overruns' (``twin.rig.timing``).
TORQUE_STREAM, RATE_STREAM, PULSE_STREAM = 2, 3, 4
PULSE_REACH = 4.0  # a pulse is summed within +-4 widths of its centre (exp(-8) = 3e-4 of peak)


Generators = tuple[np.random.Generator, np.random.Generator, np.random.Generator]


def effect_generators(seed: int | None) -> Generators:
    """A variant's three generators: torque noise, elbow-rate noise, pulses (None: unseeded)."""
    return tuple(  # type: ignore[return-value]
        np.random.default_rng(None if seed is None else [seed, stream])
        for stream in (TORQUE_STREAM, RATE_STREAM, PULSE_STREAM)
    )


class _Blocks:
    """Gaussian numbers of standard deviation ``std`` per variant, one simulated second at a time.

    ``width`` numbers per variant and sample (one per motor or joint), drawn in that order
    within a sample; with one, the numbers are one draw of the whole run.  The scale is
    applied once per block when the numbers are drawn (not per sample).
    """

    def __init__(
        self,
        std: Array,
        rngs: Sequence[np.random.Generator],
        rate: float,
        width: int = 1,
    ) -> None:
        self.std, self.rngs = std, rngs
        self.active = np.flatnonzero(std > 0)
        self.block = max(1, round(rate))
        self.table = np.zeros((self.block, width, std.size))

    def row(self, k: int) -> Array:
        """The (width, B) numbers of sample k (zero for inactive variants)."""
        j = k % self.block
        if j == 0:
            width = self.table.shape[1]
            for i in self.active:  # once per simulated second
                draw = self.rngs[i].standard_normal(self.block * width)
                self.table[:, :, i] = draw.reshape(self.block, width)
                self.table[:, :, i] *= self.std[i]
        return self.table[j]


class MotorResponse:
    """Response and noise of the applied torque, for B variants.

    Args:
        configs: B plant configs (``torque_response``, ``torque_noise_std``).
        torque_max: (B,) rated joint torques [N m].
        rngs: B variants' :func:`effect_generators`.
    """

    def __init__(
        self, configs: Sequence[PlantConfig], torque_max: Array, rngs: Sequence[Generators]
    ) -> None:
        self.k = np.array([c.torque_response for c in configs])
        self.std = np.array([c.torque_noise_std for c in configs])
        self.torque_max = torque_max  # (r, B)
        self.prev = np.zeros(np.shape(torque_max))
        self.lagged = bool((self.k != 1.0).any())
        noisy = bool((self.std > 0).any())
        rate, motors = configs[0].sample_rate_hz, self.prev.shape[0]
        self.noise = _Blocks(self.std, [g[0] for g in rngs], rate, motors) if noisy else None

    @staticmethod
    def needed(configs: Sequence[PlantConfig]) -> bool:
        """Whether any variant has a response or a noise."""
        return any(c.torque_response != 1.0 or c.torque_noise_std > 0 for c in configs)

    def apply(self, k: int, u: Array) -> None:
        """Turns the (r, B) D/A torques [N m] of sample k into the motors', in place.

        The noise is one draw per motor, variant and sample, the motors' in joint order.
        """
        if self.lagged:
            u -= self.prev
            u *= self.k
            u += self.prev
            np.clip(u, -self.torque_max, self.torque_max, out=u)
            self.prev[:] = u
        if self.noise is not None:
            u += self.noise.row(k)
            np.clip(u, -self.torque_max, self.torque_max, out=u)


class RateNoise:
    """Gaussian noise on the passive joints' rate estimates [rad/s], for B variants.

    Args:
        configs: B plant configs (``elbow_rate_noise_std``: every passive joint's).
        rngs: B variants' :func:`effect_generators`.
        rows: The measurement rows of the passive joints' rates (one draw each per sample,
            in joint order; the paper's arm: the elbow's).
    """

    def __init__(
        self, configs: Sequence[PlantConfig], rngs: Sequence[Generators], rows: Sequence[int]
    ) -> None:
        std = np.array([c.elbow_rate_noise_std for c in configs])
        rows = np.asarray(rows, dtype=np.intp)
        # adjacent rows (the paper's one elbow row): a slice, a view; else an index array
        adjacent = rows.size and np.array_equal(rows, np.arange(rows[0], rows[0] + rows.size))
        self.rows: slice | np.ndarray = slice(rows[0], rows[-1] + 1) if adjacent else rows
        rate = configs[0].sample_rate_hz
        self.noise = _Blocks(std, [g[1] for g in rngs], rate, rows.size)

    @staticmethod
    def needed(configs: Sequence[PlantConfig]) -> bool:
        """Whether any variant has elbow-rate noise."""
        return any(c.elbow_rate_noise_std > 0 for c in configs)

    def apply(self, k: int, meas: Array) -> None:
        """Adds sample k's noise to the passive joints' rate rows of ``meas`` (2n, B)."""
        meas[self.rows] += self.noise.row(k)


class TorquePulses:
    """Random Gaussian torque pulses on every joint (the paper's: shoulder, elbow), for B arms.

    The pulse centres of each variant and joint form a Poisson process of rate
    ``perturbation_rate`` drawn as far ahead as needed; the torques of one simulated
    second are tabulated at a time.
    """

    def __init__(
        self, configs: Sequence[PlantConfig], rngs: Sequence[Generators], joints: int = 2
    ) -> None:
        size = len(configs)
        self.joints = joints
        self.peak = np.array([c.perturbation_torque for c in configs])
        self.lam = np.array([c.perturbation_rate for c in configs])
        self.width = np.array([c.perturbation_width for c in configs])
        self.active = np.flatnonzero(self.peak > 0)
        self.rngs = [g[2] for g in rngs]
        self.rate = configs[0].sample_rate_hz
        self.block = max(1, round(self.rate))
        self.table = np.zeros((self.block, joints, size))  # rows: the joints, base outwards
        # per variant and joint: pulse centres [s] and signed peaks [N m] drawn so far
        self.pulses: dict[tuple[int, int], tuple[list[float], list[float]]] = {}
        self.horizon = np.zeros((size, joints))  # the last centre drawn [s]

    @staticmethod
    def needed(configs: Sequence[PlantConfig]) -> bool:
        """Whether any variant has pulses."""
        return any(c.perturbation_torque > 0 for c in configs)

    def _draw_until(self, i: int, j: int, t_end: float) -> tuple[list[float], list[float]]:
        centres, peaks = self.pulses.setdefault((i, j), ([], []))
        rng = self.rngs[i]
        while self.horizon[i, j] <= t_end:
            self.horizon[i, j] += rng.exponential(1.0 / self.lam[i])
            centres.append(float(self.horizon[i, j]))
            peaks.append(float(self.peak[i] if rng.random() < 0.5 else -self.peak[i]))
        return centres, peaks

    def _tabulate(self, k0: int) -> None:
        t = (k0 + np.arange(self.block)) / self.rate
        self.table[:] = 0.0
        for i in self.active:  # once per simulated second
            reach = PULSE_REACH * self.width[i]
            for j in range(self.joints):
                centres, peaks = self._draw_until(i, j, float(t[-1]) + reach)
                for c, a in zip(centres, peaks, strict=True):
                    if t[0] - reach <= c <= t[-1] + reach:
                        self.table[:, j, i] += a * np.exp(-0.5 * ((t - c) / self.width[i]) ** 2)
                keep = next((n for n, c in enumerate(centres) if c >= t[-1] - reach), None)
                del centres[: keep if keep is not None else len(centres)]
                del peaks[: keep if keep is not None else len(peaks)]

    def torques(self, k: int) -> Array:
        """The (n, B) pulse torques [N m] of sample k, one row per joint."""
        j = k % self.block
        if j == 0:
            self._tabulate(k)
        return self.table[j]
