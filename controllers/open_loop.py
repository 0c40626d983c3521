"""Open-loop torque laws: the coupling demonstration of the ``coupling`` scenario."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from twin.controllers.base import ControllerBase, Observation

Array = NDArray[np.float64]


class CosinePulse(ControllerBase):
    """u(t) = amp (1 - cos 2 pi t / width) / 2 for t < width, else 0 [N m]; batched.

    Args:
        amp: Peak torque [N m].
        width: Pulse length [s], > 0.
        motors: The arm's motors r: the same pulse on each (1: shape (B,), else (B, r)).
    """

    def __init__(self, *, amp: float = 1.5, width: float = 1.0, motors: int = 1) -> None:
        super().__init__()
        if not (math.isfinite(amp) and math.isfinite(width) and width > 0):
            raise ValueError(f"CosinePulse needs a finite amp and width > 0, got {amp}, {width}")
        if isinstance(motors, bool) or not isinstance(motors, int) or motors < 1:
            raise ValueError(f"CosinePulse needs motors >= 1, got {motors!r}")
        self.amp, self.width, self.motors = float(amp), float(width), motors
        self._out = np.zeros(1)
        self._each = np.zeros((1, motors))

    def __call__(self, obs: Observation) -> Array:
        """Torque at the sample times ``obs.t`` [N m], shape (B,) or (B, r)."""
        if self._out.shape != obs.t.shape:
            self._out = np.zeros(obs.t.shape)
            self._each = np.zeros((*obs.t.shape, self.motors))
        np.multiply(obs.t, 2.0 * math.pi / self.width, out=self._out)
        np.cos(self._out, out=self._out)
        self._out *= -0.5 * self.amp
        self._out += 0.5 * self.amp
        self._out[obs.t >= self.width] = 0.0
        if self.motors == 1:
            return self._out
        self._each[:] = self._out[:, None]
        return self._each
