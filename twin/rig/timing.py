"""Loop timing of B arms: computation and sensor delays (in samples) and loop overruns.

* A delay of d samples is a ring buffer of d + 1 samples per variant (:class:`DelayLine`):
  the value written at sample k is read at sample k + d.  The computation delay holds the
  controller's commands (the D/A outputs 0 until the first one arrives); the sensor delays
  hold the readings (before the first d samples the reading of sample 0 is repeated, as if
  the arm had rested there).
* An overrun misses a sample's D/A update: the D/A holds the previous command.  Overruns
  are drawn per sample with ``PlantConfig.overrun_probability`` from each variant's own
  generator (``numpy.random.default_rng([seed, 1])``, so the tachometer noise drawn from the
  run's generator is unchanged), in blocks of one simulated second (:class:`Overruns`).

With every delay 0 and no overruns none of this exists (``twin.rig.io.RigIO`` keeps None).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

#: s; a time (a brake command, a fault's start or end) is due at the first control sample
#: k with k / rate >= time - TIME_EPS (k / rate is not exact in binary floating point).
TIME_EPS = 1e-12


class DelayLine:
    """Per-element delays of an array of shape ``delays.shape`` (last axis: the B variants).

    Args:
        delays: Whole numbers of samples >= 0, one per element.
        prefill: Fill the line with the first value written (else zeros).
    """

    def __init__(self, delays: NDArray[np.int64], prefill: bool) -> None:
        self.delays = np.asarray(delays, dtype=np.intp)
        self.length = int(self.delays.max()) + 1
        self.buf = np.zeros((self.length, *self.delays.shape))
        self.prefill = prefill
        self._idx = np.zeros_like(self.delays)
        self._grid = np.indices(self.delays.shape, sparse=True)
        # one delay for every element (the common case): a row copy, no gather
        self._uniform = (
            int(self.delays.flat[0]) if np.all(self.delays == self.delays.flat[0]) else None
        )

    def __call__(self, k: int, x: np.ndarray, out: np.ndarray) -> None:
        """Writes ``x`` of sample ``k``; ``out`` receives each element's value of k - d.

        ``out`` may be ``x`` (the value is stored before it is overwritten).
        """
        if k == 0 and self.prefill:
            self.buf[:] = x
        self.buf[k % self.length] = x
        if self._uniform is not None:
            out[...] = self.buf[(k - self._uniform) % self.length]
            return
        np.subtract(k, self.delays, out=self._idx)
        np.remainder(self._idx, self.length, out=self._idx)
        out[...] = self.buf[(self._idx, *self._grid)]


class Overruns:
    """Random missed samples of B variants, drawn a simulated second at a time.

    Args:
        probability: (B,) chance per sample of an overrun.
        rngs: One generator per variant (not the run's tachometer-noise generator).
        rate: Sample rate [Hz].
    """

    def __init__(
        self, probability: np.ndarray, rngs: Sequence[np.random.Generator], rate: float
    ) -> None:
        self.p = np.asarray(probability, dtype=float)
        self.on = np.flatnonzero(self.p > 0)
        self.rngs = list(rngs)
        self.block = max(1, round(rate))
        self.draws = np.zeros((self.block, len(self.p)), dtype=bool)

    def missed(self, k: int) -> NDArray[np.bool_]:
        """(B,) bool: sample ``k`` overruns (a view, valid until the next call)."""
        row = k % self.block
        if row == 0:
            for i in self.on:  # once per simulated second, not per sample
                self.draws[:, i] = self.rngs[i].random(self.block) < self.p[i]
        return self.draws[row]
