"""A first scenario of the twin: steer the free elbow open loop, then lock it.

The shoulder gets a one-second cosine pulse of torque with the brake released (the elbow
swings through the dynamic coupling), the brake is commanded on at 1.0 s, and the locked
arm then coasts against the harmonic drive's friction.  Realistic sensors and motor.
"""

from __future__ import annotations

import math

import numpy as np

from twin.controllers.base import Observation
from twin.plant.config import PlantConfig
from twin.sim.log import SimResult
from twin.sim.simulate import simulate


class CosinePulse:
    """u(t) = amp (1 - cos 2 pi t / width) / 2 for t < width, else 0 [N m]; batched."""

    def __init__(self, amp: float = 1.5, width: float = 1.0) -> None:
        self.amp, self.width = amp, width
        self._out = np.zeros(1)

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Observation) -> np.ndarray:
        """Torque at the sample times ``obs.t`` [N m], shape (B,)."""
        if self._out.shape != obs.t.shape:
            self._out = np.zeros(obs.t.shape)
        np.multiply(obs.t, 2.0 * math.pi / self.width, out=self._out)
        np.cos(self._out, out=self._out)
        self._out *= -0.5 * self.amp
        self._out += 0.5 * self.amp
        self._out[obs.t >= self.width] = 0.0
        return self._out


def coupling_demo(
    *, duration: float = 2.0, seed: int = 0, config: PlantConfig | None = None
) -> SimResult:
    """Runs the demo: 1 s torque pulse with the elbow free, brake commanded on at 1 s."""
    return simulate(
        controller=CosinePulse(),
        duration=duration,
        config=config or PlantConfig(),
        brake_schedule=[(1.0, True)],
        seed=seed,
    )


def summary(result: SimResult) -> str:
    """A few lines a person can read: samples, final state, saturations, events."""
    log = result.log
    z, q, zd, qd = result.final_state
    lines = [
        f"samples: {log.length} at {result.config.sample_rate_hz:g} Hz "
        f"({log.length / result.config.sample_rate_hz:g} s simulated)",
        f"final: active {math.degrees(z):.2f} deg, passive {math.degrees(q):.2f} deg, "
        f"rates {zd:.3f} / {qd:.3f} rad/s",
        f"passive range: {math.degrees(log.q.min()):.2f} .. {math.degrees(log.q.max()):.2f} deg",
        f"max |torque| applied: {np.abs(log.u_applied).max():.3f} N m; "
        f"max brake torque {np.abs(log.brake_torque).max():.3f} N m",
        f"saturated samples: D/A {result.dac_saturated}, tachometer {result.tach_saturated}; "
        f"limit hits {result.limit_hits}",
    ]
    lines += [f"event t={e.t:.4f} s {e.kind}: {e.detail}" for e in result.events]
    return "\n".join(lines)
