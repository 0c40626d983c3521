"""The run monitor: what happened to each of B variants, checked cheaply once per sample.

* events: brake switches, shoulder stop hits (:class:`twin.sim.log.StopHit`: time and
  speed at entry; the penetration, the deepest sampled angle beyond the stop, is known when
  the joint comes back inside or the run ends, and is then written into the hit and its
  event), saturation episodes of the D/A and the tachometer (one event per episode:
  ``EPISODE_GAP`` quiet samples end one), and the fault starts and ends the rig reports
  (:meth:`RunMonitor.record`);
* divergence: a joint rate beyond ``MAX_RATE`` or NaN, or a MuJoCo bad-qacc warning;
* failures: a variant that diverged, raised a MuJoCo error or whose controller failed is
  frozen (not stepped again) with its reason, time and state; the others go on.

The common case costs one compiled test (``_watch``) and a bytes compare per sample;
per-variant Python work happens only when something happened.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import mujoco
import numpy as np

from twin.kernel import kernel
from twin.rig.frame import Event
from twin.sim.log import Failure, StopHit

MAX_RATE = 1.0e3  # rad/s; a joint faster than this is taken as diverged
EPISODE_GAP = 29  # samples (10 ms) without saturation that end a saturation episode
BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
#: rad; a stop hit ends when the shoulder is this far back inside its range (0.1 deg, a
#: sixth of an encoder count): a joint resting on its stop chatters across the limit by
#: micro-radians, which is one contact, not many hits.
STOP_HYSTERESIS = math.radians(0.1)


class RunMonitor:
    """Events, divergence and failures of a batch.

    Args:
        size: Variants B.
        rate: Sample rate [Hz].
        z_range: (lower, upper) shoulder stops [rad].
        qvel: The batch's live (B, nv) velocities.
        z: The live (B,) shoulder angles.
        q: The live (B,) elbow angles.
        zd_sampled: The (B,) shoulder rates at the current sample, before its physics
            steps (the frame's true z'), read as a hit's entry speed [rad/s].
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
        zd_sampled: np.ndarray,
    ) -> None:
        self.size, self.rate = size, rate
        self.events: list[list[Event]] = [[] for _ in range(size)]
        self.failures: list[Failure | None] = [None] * size
        self.alive = np.ones(size, dtype=bool)
        self.any_alive = size > 0  # kept with alive: the loop tests it every sample
        self.stopped: np.ndarray | None = None  # ~alive once something failed
        self.ids: np.ndarray | None = None  # None: step all
        self.done = np.zeros(size, dtype=np.int64)  # valid samples of a failed variant
        self.limit_hits = np.zeros(size, dtype=np.int64)
        self.stop_hits: list[list[StopHit]] = [[] for _ in range(size)]
        self._qvel, self._z, self._q, self._state = qvel, z, q, state
        self._zd_sampled = zd_sampled
        self._warn = warnings[:, BAD_QACC, 1]
        self._warn0 = self._warn.copy()
        self.warn_start = warnings[:, :, 1].copy()
        self._mid = 0.5 * (z_range[0] + z_range[1])
        self._half = 0.5 * (z_range[1] - z_range[0])
        self._at_limit = np.zeros(size, dtype=bool)
        self._any_at_limit = False
        self._deepest = np.zeros(size)  # max |z - mid| [rad] of the hit in progress
        self._open: dict[int, int] = {}  # variant -> index of its open hit's event
        self._last = {
            "dac": np.full(size, -EPISODE_GAP - 1),
            "tach": np.full(size, -EPISODE_GAP - 1),
        }
        self._lbuf = np.zeros(size)
        self._ok, self._okv = np.zeros(size, dtype=bool), np.zeros(qvel.shape, dtype=bool)
        self._hit, self._new = np.zeros(size, dtype=bool), np.zeros(size, dtype=bool)
        # the warning counts' bytes: one bytes compare per sample, not a ufunc reduction
        self._warn_bytes = self._warn.tobytes()

    def fail(self, mask: np.ndarray, t: float, reason: str, done: int) -> None:
        """Freezes the live variants in ``mask``: reason, time [s], samples kept."""
        state = self._state()
        for i in np.flatnonzero(mask & self.alive):
            self.failures[i] = Failure(t, reason, tuple(float(x) for x in state[i]))
            self.done[i] = done
        self.alive[mask] = False
        self.stopped = ~self.alive
        self.ids = np.flatnonzero(self.alive)
        self.any_alive = bool(self.ids.size)

    def record(self, events: list[tuple[int, Event]]) -> None:
        """Events of other components (faults), as (variant, event), for the live variants."""
        for i, event in events:
            if self.alive[i]:
                self.events[i].append(event)

    def brake_event(self, t: float, i: int, kind: str, detail: str) -> None:
        """A switch, slip or re-lock of variant i's brake at ``t`` [s] (reported by the brake)."""
        if self.alive[i]:
            self.events[i].append(Event(t, kind, detail))

    def saturation(
        self, k: int, t: float, which: str, flags: np.ndarray, value: np.ndarray
    ) -> None:
        """One event per saturation episode of the D/A (``dac``) or tachometer (``tach``)."""
        new = self._new
        if _episodes(self._last[which], k, flags, new):  # an episode starts
            for i in np.flatnonzero(new & self.alive):
                detail = (
                    f"command {value[i]:.3f}" if which == "dac" else f"shoulder rate {value[i]:.3f}"
                )
                kind = "dac_saturation" if which == "dac" else "tach_saturation"
                self.events[i].append(Event(t, kind, detail))

    def check(self, k: int, t_next: float) -> None:
        """After the step of sample k: divergence (fails variants) and shoulder stop hits."""
        rates_ok, beyond = _watch(self._qvel, self._z, self._mid, self._half, self._okv,
                                  self._lbuf, self._hit)  # fmt: skip
        if not rates_ok or self._warn.tobytes() != self._warn_bytes:
            np.logical_and.reduce(self._okv, axis=1, out=self._ok)
            self._ok &= self._warn == self._warn0
            if not self._ok[self.alive].all():
                self.fail(~self._ok, t_next, "simulation diverged", k + 1)
            self._warn0[:] = self._warn
            self._warn_bytes = self._warn.tobytes()
        if beyond or self._any_at_limit:
            self._stops(t_next)

    def _stops(self, t_next: float) -> None:
        """Stop hits: opens a hit at entry, tracks its depth, closes it on the way out.

        A hit opens at the first sample beyond the range and closes at the first sample
        ``STOP_HYSTERESIS`` back inside; its penetration is the deepest sample between.
        """
        lbuf = self._lbuf  # |z - mid| [rad], (B,)
        at = self._at_limit
        left = at & (lbuf < self._half - STOP_HYSTERESIS)  # a failed variant never leaves
        if left.any():
            self._close(np.flatnonzero(left), t_next)
            at &= ~left
        beyond = self._hit  # lbuf > half, from check()
        new = beyond & ~at & self.alive
        at |= new
        np.maximum(self._deepest, lbuf, out=self._deepest, where=at)
        if new.any():
            self.limit_hits += new
            for i in np.flatnonzero(new):
                stop = "upper" if self._z[i] > self._mid else "lower"
                record = StopHit(float(t_next), stop, abs(float(self._zd_sampled[i])), math.nan)
                self._open[int(i)] = len(self.events[i])
                self.stop_hits[i].append(record)
                self.events[i].append(Event(t_next, "stop_hit", record.detail()))
        self._any_at_limit = bool(at.any())

    def _close(self, ids: np.ndarray, t_exit: float | None) -> None:
        """Writes the depth (and exit time) into the open hits of variants ``ids``."""
        for i in ids:
            j = self._open.pop(int(i), None)
            if j is None:
                continue
            pen = math.degrees(float(self._deepest[i]) - self._half)
            done = dataclasses.replace(self.stop_hits[i][-1], penetration_deg=pen, t_exit=t_exit)
            self.stop_hits[i][-1] = done
            event = self.events[i][j]
            self.events[i][j] = Event(event.t, event.kind, done.detail())
        self._deepest[ids] = 0.0

    def finish(self) -> list[list[StopHit]]:
        """Closes the hits still open at the end (exit time None); the hits per variant."""
        if self._open:
            self._close(np.array(sorted(self._open)), None)
            self._at_limit[:] = False
            self._any_at_limit = False
        return self.stop_hits


@kernel
def _watch(
    qvel: np.ndarray,
    z: np.ndarray,
    mid: float,
    half: float,
    rate_ok: np.ndarray,
    beyond_by: np.ndarray,
    beyond: np.ndarray,
) -> tuple[bool, bool]:
    """The per-sample test: every joint rate below ``MAX_RATE`` (not NaN); a shoulder beyond.

    Args:
        qvel: (B, nv) joint rates [rad/s].
        z: (B,) shoulder angles [rad].
        mid: The middle of the shoulder's range [rad].
        half: Half its width [rad].
        rate_ok: (B, nv) bool, written: |rate| < ``MAX_RATE``.
        beyond_by: (B,) written: |z - mid| [rad].
        beyond: (B,) bool, written: |z - mid| > half.

    Returns:
        (every rate is fine, some shoulder is beyond its range).
    """
    all_ok = True
    for i in range(qvel.shape[0]):
        for j in range(qvel.shape[1]):
            ok = abs(qvel[i, j]) < MAX_RATE
            rate_ok[i, j] = ok
            all_ok = all_ok and ok
    some = False
    for i in range(z.shape[0]):
        dist = abs(z[i] - mid)
        beyond_by[i] = dist
        beyond[i] = dist > half
        some = some or dist > half
    return all_ok, some


@kernel
def _episodes(last: np.ndarray, k: int, flags: np.ndarray, new: np.ndarray) -> bool:
    """Saturation episodes: ``new`` marks variants whose episode starts at sample k.

    An episode starts at a flagged sample more than ``EPISODE_GAP`` samples after the last
    flagged one (``last``, updated to k where flagged).  Returns: any starts.
    """
    started = False
    for i in range(flags.shape[0]):
        start = flags[i] and last[i] < k - EPISODE_GAP
        new[i] = start
        started = started or start
        if flags[i]:
            last[i] = k
    return started
