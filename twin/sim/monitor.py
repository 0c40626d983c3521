"""The run monitor: what happened to each of B variants, checked cheaply once per sample.

* events: brake switches, stop hits of every joint with stops
  (:class:`twin.sim.log.StopHit`: joint, time and speed at entry; the penetration, the
  deepest sampled angle beyond the stop, is known when the joint comes back inside or the
  run ends, and is then written into the hit and its event), saturation episodes of the
  D/A and the tachometer (one event per episode: ``EPISODE_GAP`` quiet samples end one),
  and the fault starts and ends the rig reports (:meth:`RunMonitor.record`);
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
from twin.sim.trace import Trace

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
        stops: Per joint with stops: (name, qpos address, (lower, upper) [rad], its row of
            ``rates_sampled``); the paper's arm: the shoulder alone.
        qvel: The batch's live (B, nv) velocities.
        qpos: The batch's live (B, nq) positions.
        warnings: The live (B, n_warnings, 2) MuJoCo warning array (count in [..., 1]).
        state: Returns the current (B, 2n) states (angles, rates), for failure records.
        rates_sampled: The (n, B) joint rates at the current sample, before its physics
            steps (the frame's true rates), read as a hit's entry speed [rad/s].
        first: The name of the joint whose hits are reported without it (the paper's
            shoulder, z: ``lower stop at ...``); another joint's event names it.
    """

    def __init__(
        self,
        size: int,
        rate: float,
        stops: list[tuple[str, int, tuple[float, float], int]],
        qvel: np.ndarray,
        qpos: np.ndarray,
        warnings: np.ndarray,
        state: Callable[[], np.ndarray],
        rates_sampled: np.ndarray,
        first: str = "shoulder",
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
        self._qvel, self._qpos, self._state = qvel, qpos, state
        self._rates = rates_sampled
        self._warn = warnings[:, BAD_QACC, 1]
        self._warn0 = self._warn.copy()
        self.warn_start = warnings[:, :, 1].copy()
        self._names = [s[0] for s in stops]
        self._first = first
        self._addr = np.array([s[1] for s in stops], dtype=np.intp)
        self._rows = [s[3] for s in stops]
        self._mid = np.array([0.5 * (s[2][0] + s[2][1]) for s in stops])
        self._half = np.array([0.5 * (s[2][1] - s[2][0]) for s in stops])
        shape = (size, len(stops))
        self._at_limit = np.zeros(shape, dtype=bool)
        self._any_at_limit = False
        self._deepest = np.zeros(shape)  # max |angle - mid| [rad] of the hit in progress
        self._open: dict[tuple[int, int], int] = {}  # (variant, stop) -> its hit's event
        self._last = {
            "dac": np.full(size, -EPISODE_GAP - 1),
            "tach": np.full(size, -EPISODE_GAP - 1),
        }
        self._lbuf = np.zeros(shape)
        self._ok, self._okv = np.zeros(size, dtype=bool), np.zeros(qvel.shape, dtype=bool)
        self._hit, self._new = np.zeros(shape, dtype=bool), np.zeros(size, dtype=bool)
        # the warning counts' bytes: one bytes compare per sample, not a ufunc reduction
        self._warn_bytes = self._warn.tobytes()

    def fail(
        self, mask: np.ndarray, t: float, reason: str, done: int, trace: Trace | None = None
    ) -> None:
        """Freezes the live variants in ``mask``: reason, time [s], samples kept, trace."""
        state = self._state()
        for i in np.flatnonzero(mask & self.alive):
            self.failures[i] = Failure(t, reason, tuple(float(x) for x in state[i]), trace)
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
        rates_ok, beyond = _watch(self._qvel, self._qpos, self._addr, self._mid, self._half,
                                  self._okv, self._lbuf, self._hit)  # fmt: skip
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
        lbuf = self._lbuf  # |angle - mid| [rad], (B, L)
        at = self._at_limit
        left = at & (lbuf < self._half - STOP_HYSTERESIS)  # a failed variant never leaves
        if left.any():
            self._close(np.argwhere(left), t_next)
            at &= ~left
        beyond = self._hit  # lbuf > half, from check()
        new = beyond & ~at & self.alive[:, None]
        at |= new
        np.maximum(self._deepest, lbuf, out=self._deepest, where=at)
        if new.any():
            self.limit_hits += new.sum(axis=1)
            for i, s in np.argwhere(new):
                angle = self._qpos[i, self._addr[s]]
                stop = "upper" if angle > self._mid[s] else "lower"
                speed = abs(float(self._rates[self._rows[s], i]))
                joint = self._names[s]
                record = StopHit(float(t_next), stop, speed, math.nan, joint=joint)
                self._open[(int(i), int(s))] = len(self.events[i])
                self.stop_hits[i].append(record)
                self.events[i].append(Event(t_next, "stop_hit", self._text(record)))
        self._any_at_limit = bool(at.any())

    def _text(self, hit: StopHit) -> str:
        """A hit's event text: the paper's joint's hits as ever, another's named first."""
        return hit.detail() if hit.joint == self._first else f"{hit.joint} {hit.detail()}"

    def _close(self, pairs: np.ndarray, t_exit: float | None) -> None:
        """Writes the depth (and exit time) into the open hits of (variant, stop) ``pairs``."""
        for i, s in pairs:
            j = self._open.pop((int(i), int(s)), None)
            if j is None:
                continue
            pen = math.degrees(float(self._deepest[i, s]) - self._half[s])
            k = max(n for n, h in enumerate(self.stop_hits[i]) if h.joint == self._names[s])
            done = dataclasses.replace(self.stop_hits[i][k], penetration_deg=pen, t_exit=t_exit)
            self.stop_hits[i][k] = done
            event = self.events[i][j]
            self.events[i][j] = Event(event.t, event.kind, self._text(done))
            self._deepest[i, s] = 0.0

    def finish(self) -> list[list[StopHit]]:
        """Closes the hits still open at the end (exit time None); the hits per variant."""
        if self._open:
            self._close(np.array(sorted(self._open)).reshape(-1, 2), None)
            self._at_limit[:] = False
            self._any_at_limit = False
        return self.stop_hits


@kernel
def _watch(
    qvel: np.ndarray,
    qpos: np.ndarray,
    addr: np.ndarray,
    mid: np.ndarray,
    half: np.ndarray,
    rate_ok: np.ndarray,
    beyond_by: np.ndarray,
    beyond: np.ndarray,
) -> tuple[bool, bool]:
    """The per-sample test: every joint rate below ``MAX_RATE`` (not NaN); a joint beyond.

    Args:
        qvel: (B, nv) joint rates [rad/s].
        qpos: (B, nq) joint angles [rad].
        addr: (L,) qpos addresses of the joints with stops.
        mid: (L,) the middle of each one's range [rad].
        half: (L,) half its width [rad].
        rate_ok: (B, nv) bool, written: |rate| < ``MAX_RATE``.
        beyond_by: (B, L) written: |angle - mid| [rad].
        beyond: (B, L) bool, written: |angle - mid| > half.

    Returns:
        (every rate is fine, some joint is beyond its range).
    """
    all_ok = True
    for i in range(qvel.shape[0]):
        for j in range(qvel.shape[1]):
            ok = abs(qvel[i, j]) < MAX_RATE
            rate_ok[i, j] = ok
            all_ok = all_ok and ok
    some = False
    for i in range(qpos.shape[0]):
        for s in range(addr.shape[0]):
            dist = abs(qpos[i, addr[s]] - mid[s])
            beyond_by[i, s] = dist
            beyond[i, s] = dist > half[s]
            some = some or dist > half[s]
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
