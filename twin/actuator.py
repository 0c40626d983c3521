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

import numpy as np
from numpy.typing import NDArray

from twin.config import PlantConfig

Array = NDArray[np.float64]


class CommandPath:
    """Quantizes and saturates torque commands for a batch of ``size`` arms.

    Args:
        config: Plant options (bits, volts, ideal switch).
        torque_max: Rated torque at the active joint [N m] (gear * motor rating).
        size: Batch size B.
    """

    def __init__(self, config: PlantConfig, torque_max: float, size: int) -> None:
        self.quantize = config.use_dac
        self.torque_max = torque_max
        half = 2 ** (config.converter_bits - 1)
        self.code_lo, self.code_hi = -half, half - 1
        # Torque per D/A code at the joint: full scale torque_max over half the codes.
        self.torque_per_code = torque_max / half
        self.saturated = np.zeros(size, dtype=np.int64)
        self._sat = np.zeros(size, dtype=bool)
        self._tmp = np.zeros(size)

    @property
    def resolution(self) -> float:
        """Smallest torque step at the joint [N m] (0 when not quantized)."""
        return self.torque_per_code if self.quantize else 0.0

    def apply(self, command: Array, out: Array) -> Array:
        """Turns commanded joint torques [N m], shape (B,), into applied torques in ``out``.

        Returns:
            Boolean array (B,): the command saturated at this sample.
        """
        tmp = self._tmp
        if self.quantize:
            np.divide(command, self.torque_per_code, out=tmp)
            np.rint(tmp, out=tmp)
            np.clip(tmp, self.code_lo, self.code_hi, out=out)
            np.not_equal(tmp, out, out=self._sat)
            out *= self.torque_per_code
        else:
            np.clip(command, -self.torque_max, self.torque_max, out=out)
            np.not_equal(command, out, out=self._sat)
        self.saturated += self._sat
        return self._sat
