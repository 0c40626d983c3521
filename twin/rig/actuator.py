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

from twin.plant.config import PlantConfig

Array = NDArray[np.float64]


class CommandPath:
    """Quantizes and saturates torque commands for a batch of B arms (per-variant options).

    Args:
        configs: One plant config per variant (bits, ideal switch).
        torque_max: Rated torque at the shoulder [N m] (gear * motor rating), per
            variant, shape (B,) or scalar.
        saturated: Optional (B,) bool buffer for the per-sample saturation flags.
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        torque_max: ArrayLike,
        saturated: NDArray[np.bool_] | None = None,
    ) -> None:
        size = len(configs)
        self.quantize = np.array([c.use_dac for c in configs])
        self.all_q, self.none_q = bool(self.quantize.all()), not self.quantize.any()
        self.torque_max = np.broadcast_to(np.asarray(torque_max, dtype=float), (size,)).copy()
        half = np.array([2.0 ** (c.converter_bits - 1) for c in configs])
        self.code_lo, self.code_hi = -half, half - 1
        # Torque per D/A code at the joint: full scale torque_max over half the codes.
        self.torque_per_code = self.torque_max / half
        self.saturated = np.zeros(size, dtype=np.int64)
        self._sat = np.zeros(size, dtype=bool) if saturated is None else saturated
        self._tmp = np.zeros(size)
        self._exact = np.zeros(size)
        self._not_q = ~self.quantize
        self._none = np.zeros(size, dtype=bool).tobytes()

    @property
    def resolution(self) -> Array:
        """Smallest torque step at the joint [N m] per variant (0 when not quantized)."""
        return np.where(self.quantize, self.torque_per_code, 0.0)

    def apply(self, command: Array, out: Array) -> Array:
        """Turns commanded joint torques [N m], shape (B,), into applied torques in ``out``.

        Returns:
            Boolean array (B,): the command saturated at this sample.
        """
        tmp = self._tmp
        if not self.none_q:
            np.divide(command, self.torque_per_code, out=tmp)
            np.rint(tmp, out=tmp)
            np.minimum(np.maximum(tmp, self.code_lo, out=out), self.code_hi, out=out)
            np.not_equal(tmp, out, out=self._sat)
            out *= self.torque_per_code
        if not self.all_q:
            exact = self._exact
            np.minimum(np.maximum(command, -self.torque_max, out=exact), self.torque_max, out=exact)
            if self.none_q:
                out[:] = exact
                np.not_equal(command, exact, out=self._sat)
            else:
                np.copyto(out, exact, where=self._not_q)
                np.copyto(self._sat, command != exact, where=self._not_q)
        if self._sat.tobytes() != self._none:  # a bytes compare: cheaper than the sum
            self.saturated += self._sat
        return self._sat
