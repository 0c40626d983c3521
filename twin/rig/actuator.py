"""The command path: controller torque -> 12-bit D/A (+-5 V) -> amplifier -> motor -> 64:1.

The amplifier is taken as a torque (current) amplifier whose +-5 V input maps linearly
onto +- the motor's rated torque (508 oz-in = 3.58727 N m at the motor shaft, Sec V.A), so
the joint's full scale is 64 * 3.58727 = 229.585 N m and one D/A count is 0.1121 N m at
the joint.  Rated, not peak, torque is the full scale because the paper gives only the
rating; the harmonic drive's efficiency is taken as 1 (its losses are the friction model).
The 12-bit converter has 4096 codes over 10 V (2.44 mV per code); the paper's "10-mV
resolution" does not follow from 12 bits over +-5 V and is not used (docs/assumptions.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kernel import kernel
from twin.plant.arm import Arm
from twin.plant.config import PlantConfig

Array = NDArray[np.float64]


def dac_bits(configs: Sequence[PlantConfig], arm: Arm) -> list[list[int]]:
    """(r, B) the bits of each motor's D/A in each config (its joint's, or the config's)."""
    return [[c.of("dac_bits", arm.joints[i]) for c in configs] for i in arm.motor_index]


def torque_per_code(config: PlantConfig, arm: Arm, torque_max: ArrayLike) -> Array:
    """Each motor's torque per D/A code at the joint [N m], (r,): its D/A's, as the rig's.

    Args:
        config: The plant config.
        arm: The arm (its motors' D/A bits, :func:`dac_bits`).
        torque_max: (r,) the motors' rated joint torques [N m].
    """
    top = np.asarray(torque_max, dtype=float)[:, None]
    return CommandPath([config], top, bits=dac_bits([config], arm)).torque_per_code[:, 0]


class CommandPath:
    """Quantizes and saturates the r motors' torque commands for a batch of B arms.

    Args:
        configs: One plant config per variant (bits, ideal switch).
        torque_max: Rated joint torque of each motor [N m] (gear * motor rating), shape
            (r, B), (B,) or scalar.
        saturated: Optional (r, B) bool buffer for the per-sample saturation flags.
        bits: (r, B) bits of each motor's D/A (default: each config's paper D/A).
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        torque_max: ArrayLike,
        saturated: NDArray[np.bool_] | None = None,
        bits: ArrayLike | None = None,
    ) -> None:
        size = len(configs)
        top = np.asarray(torque_max, dtype=float)
        r = top.shape[0] if top.ndim == 2 else 1
        self.quantize = np.array([c.use_dac for c in configs])
        self.all_q, self.none_q = bool(self.quantize.all()), not self.quantize.any()
        self.torque_max = np.broadcast_to(top, (r, size)).copy()
        if bits is None:
            bits = [[c.of("dac_bits") for c in configs]] * r
        half = 2.0 ** (np.broadcast_to(np.asarray(bits, dtype=float), (r, size)) - 1)
        self.code_lo, self.code_hi = -half, half - 1
        # Torque per D/A code at the joint: full scale torque_max over half the codes.
        self.torque_per_code = self.torque_max / half
        self.saturated = np.zeros(size, dtype=np.int64)  # samples, summed over the motors
        self._sat = np.zeros((r, size), dtype=bool) if saturated is None else saturated
        self._limits = np.array([self.torque_per_code, self.code_lo, self.code_hi, self.torque_max])

    @property
    def resolution(self) -> Array:
        """Smallest torque step at the joint [N m] per motor and variant, (r, B) (0: exact)."""
        return np.where(self.quantize, self.torque_per_code, 0.0)

    def apply(self, command: Array, out: Array) -> Array:
        """Turns commanded joint torques [N m], shape (r, B), into applied torques in ``out``.

        Returns:
            Boolean array (r, B): the command saturated at this sample.
        """
        _convert(command, self.quantize, self._limits, out, self._sat, self.saturated)
        return self._sat


@kernel
def _convert(
    command: Array,
    quantize: NDArray[np.bool_],
    limits: Array,
    out: Array,
    sat: NDArray[np.bool_],
    saturated: NDArray[np.int64],
) -> None:
    """The D/A per motor and variant, saturation flagged in ``sat`` and counted.

    A variant with the D/A gets its code (rounded to the nearest, clipped) times the torque
    per code (+ 0.0: a converter's code 0 is zero volts, so a small negative command gives
    +0.0, not numpy's -0.0, as a code received over the wire does); one without gets the
    exact command clipped to the rated torque.

    Args:
        command: Commanded joint torques (r, B) [N m].
        quantize: (B,) the variant has the D/A (else an exact, clipped command).
        limits: (4, r, B): torque per code [N m], lowest and highest code (nonzero),
            rated torque [N m].
        out: Applied torques (r, B) [N m], written.
        sat: (r, B) bool, written.
        saturated: (B,) saturated-sample counts (any motor), incremented.
    """
    for i in range(command.shape[1]):
        any_hit = False
        for m in range(command.shape[0]):
            c = command[m, i]
            if quantize[i]:
                code = np.rint(c / limits[0, m, i])
                clipped = np.minimum(np.maximum(code, limits[1, m, i]), limits[2, m, i])
                hit = code != clipped
                out[m, i] = clipped * limits[0, m, i] + 0.0  # code 0 is +0 V, never -0
            else:
                clipped = np.minimum(np.maximum(c, -limits[3, m, i]), limits[3, m, i])
                hit = c != clipped
                out[m, i] = clipped
            sat[m, i] = hit
            any_hit = any_hit or hit
        if any_hit:
            saturated[i] += 1
