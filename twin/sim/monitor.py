"""The run monitor: what happened to each of B variants, checked cheaply once per sample.

* events: brake switches, shoulder stop (sweep limit) hits, saturation episodes of the D/A
  and the tachometer (one event per episode: ``EPISODE_GAP`` quiet samples end one);
* divergence: a joint rate beyond ``MAX_RATE`` or NaN, or a MuJoCo bad-qacc warning;
* failures: a variant that diverged, raised a MuJoCo error or whose controller failed is
  frozen (not stepped again) with its reason, time and state; the others go on.

The common case costs a few array reductions per sample; per-variant Python work happens
only when something happened.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from twin.sim.log import Event, Failure

MAX_RATE = 1.0e3  # rad/s; a joint faster than this is taken as diverged
EPISODE_GAP = 29  # samples (10 ms) without saturation that end a saturation episode
BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


class RunMonitor:
    """Events, divergence and failures of a batch.

    Args:
        size: Variants B.
        rate: Sample rate [Hz].
        z_range: (lower, upper) shoulder stops [rad].
        qvel: The batch's live (B, nv) velocities.
        z: The live (B,) shoulder angles.
        q: The live (B,) elbow angles.
        warnings: The live (B, n_warnings, 2) MuJoCo warning array (count in [..., 1]).
        state: Returns the current (B, 4) states (z, q, zd, qd), for failure records.
    """

    def __init__(
        self,
        size: int,
        rate: float,
        z_range: tuple[float, float],
        qvel: np.ndarray,
        z: np.ndarray,
        q: np.ndarray,
        warnings: np.ndarray,
        state: Callable[[], np.ndarray],
    ) -> None:
        self.size, self.rate = size, rate
        self.events: list[list[Event]] = [[] for _ in range(size)]
        self.failures: list[Failure | None] = [None] * size
        self.alive = np.ones(size, dtype=bool)
        self.stopped: np.ndarray | None = None  # ~alive once something failed
        self.ids: np.ndarray | None = None  # None: step all
        self.done = np.zeros(size, dtype=np.int64)  # valid samples of a failed variant
        self.limit_hits = np.zeros(size, dtype=np.int64)
        self._qvel, self._z, self._q, self._state = qvel, z, q, state
        self._warn = warnings[:, BAD_QACC, 1]
        self._warn0 = self._warn.copy()
        self._warn_sum = self._warn0.sum()
        self.warn_start = warnings[:, :, 1].copy()
        self._mid = 0.5 * (z_range[0] + z_range[1])
        self._half = 0.5 * (z_range[1] - z_range[0])
        self._at_limit = np.zeros(size, dtype=bool)
        self._any_at_limit = False
        self._last = {
            "dac": np.full(size, -EPISODE_GAP - 1),
            "tach": np.full(size, -EPISODE_GAP - 1),
        }
        self._vbuf, self._lbuf = np.zeros_like(qvel), np.zeros(size)
        self._ok, self._okv = np.zeros(size, dtype=bool), np.zeros(qvel.shape, dtype=bool)
        self._hit = np.zeros(size, dtype=bool)

    def fail(self, mask: np.ndarray, t: float, reason: str, done: int) -> None:
        """Freezes the live variants in ``mask``: reason, time [s], samples kept."""
        state = self._state()
        for i in np.flatnonzero(mask & self.alive):
            self.failures[i] = Failure(t, reason, tuple(float(x) for x in state[i]))
            self.done[i] = done
        self.alive[mask] = False
        self.stopped = ~self.alive
        self.ids = np.flatnonzero(self.alive)

    def brake_switched(self, t: float, switched: np.ndarray, engaged: np.ndarray) -> None:
        """Brake events for the variants that switched at sample time ``t``."""
        for i in np.flatnonzero(switched & self.alive):
            kind = "brake_engage" if engaged[i] else "brake_release"
            self.events[i].append(Event(t, kind, f"elbow at {self._q[i]:.6f} rad"))

    def brake_event(self, t: float, i: int, kind: str, detail: str) -> None:
        """A slip or re-lock of variant i's brake at time ``t`` [s] (reported by the brake)."""
        if self.alive[i]:
            self.events[i].append(Event(t, kind, detail))

    def saturation(
        self, k: int, t: float, which: str, flags: np.ndarray, value: np.ndarray
    ) -> None:
        """One event per saturation episode of the D/A (``dac``) or tachometer (``tach``)."""
        last = self._last[which]
        for i in np.flatnonzero(flags & (k - last > EPISODE_GAP) & self.alive):
            detail = (
                f"command {value[i]:.3f}" if which == "dac" else f"shoulder rate {value[i]:.3f}"
            )
            kind = "dac_saturation" if which == "dac" else "tach_saturation"
            self.events[i].append(Event(t, kind, detail))
        last[flags] = k

    def check(self, k: int, t_next: float) -> None:
        """After the step of sample k: divergence (fails variants) and shoulder stop hits."""
        fastest = np.abs(self._qvel, out=self._vbuf).max()
        if not fastest < MAX_RATE or self._warn.sum() != self._warn_sum:
            np.less(self._vbuf, MAX_RATE, out=self._okv)
            np.logical_and.reduce(self._okv, axis=1, out=self._ok)
            self._ok &= self._warn == self._warn0
            if not self._ok[self.alive].all():
                self.fail(~self._ok, t_next, "simulation diverged", k + 1)
            self._warn0[:] = self._warn
            self._warn_sum = self._warn.sum()
        lbuf = self._lbuf
        if np.abs(np.subtract(self._z, self._mid, out=lbuf), out=lbuf).max() > self._half or (
            self._any_at_limit
        ):
            hit = np.greater(lbuf, self._half, out=self._hit)
            new = hit & ~self._at_limit & self.alive
            self.limit_hits += new
            for i in np.flatnonzero(new):
                deg = math.degrees(self._z[i])
                self.events[i].append(Event(t_next, "limit_hit", f"shoulder at {deg:.2f} deg"))
            self._at_limit[:] = hit
            self._any_at_limit = bool(hit.any())
