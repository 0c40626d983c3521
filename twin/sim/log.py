"""The run log: preallocated arrays, failures, stop hits, results.

Public channel names (the paper's symbols: z shoulder, q elbow) are listed in
:data:`CHANNELS` and :data:`FLAGS` and in docs/controllers.md; a controller's declared
telemetry channels follow them in the log.  The per-sample :class:`Frame`, the channel
tables and :class:`Event` are the rig's (``twin.rig.frame``, the layer below) and are
re-exported here.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Collection
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.rig.frame import CHANNELS, FLAGS, Event, Frame
from twin.rig.layout import Layout, paper_layout
from twin.sim.trace import Trace

__all__ = [
    "CHANNELS",
    "FLAGS",
    "Event",
    "Failure",
    "Frame",
    "Log",
    "PhysicsError",
    "SimResult",
    "StopHit",
    "joint_log",
]

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Failure:
    """Why and when a variant stopped: sample time [s], reason, state (z, q, zd, qd).

    ``trace``: where a controller that raised failed (``twin.sim.trace.Trace``: its
    frames in the user's code, the whole traceback), else None; not part of the equality
    (the reason is the failure; outputs keep the reason only).
    """

    t: float
    reason: str
    state: tuple[float, ...]
    trace: Trace | None = dataclasses.field(default=None, compare=False, repr=False)


@dataclasses.dataclass(frozen=True)
class StopHit:
    """One hit of a shoulder stop (the ends of its 210 deg sweep, the MJCF joint range).

    A hit starts at the first sample beyond the range and ends at the first sample back
    inside it.  The penetration is the deepest *sampled* (2.9 kHz) angle beyond the stop;
    the physics steps between samples may go a little deeper (docs/assumptions.md).

    Attributes:
        t: Sample time of the first sample beyond the stop [s].
        stop: ``lower`` or ``upper``.
        speed: abs(z') at the last sample before the hit [rad/s].
        penetration_deg: Deepest sampled angle beyond the stop [deg] (NaN while the hit
            is in progress).
        t_exit: Sample time of the first sample back inside [s]; None if the run ended
            (or the variant failed) at the stop.
        joint: The joint whose stop it was (any joint with stops; the paper's: shoulder).
    """

    t: float
    stop: str
    speed: float
    penetration_deg: float
    t_exit: float | None = None
    joint: str = "shoulder"

    def detail(self) -> str:
        """The event's text: stop, speed, penetration and time out."""
        text = f"{self.stop} stop at {self.speed:.2f} rad/s"
        if math.isnan(self.penetration_deg):
            return f"{text} (in the stop)"
        out = "at the stop at the end" if self.t_exit is None else f"out at {self.t_exit:.6f} s"
        return f"{text}, penetration {self.penetration_deg:.3f} deg, {out}"


class Log:
    """Preallocated arrays of N samples for B variants.

    ``t`` is (N,), every other channel (N, B).  A single run's log is :meth:`variant` 0,
    whose channels are (N,) views.

    ``length`` says how many samples are filled (per variant for a batch: ``lengths``).

    Args:
        n: Samples.
        size: Variants B.
        channels: Which of the arm's channels and flags to keep (None: all; names the
            arm does not have are ignored).
        layout: The arm's channels (default: the paper's arm, :data:`CHANNELS`).

    Attributes:
        layout: The arm's channel table (``twin.rig.layout``).
    """

    def __init__(
        self,
        n: int,
        size: int = 1,
        channels: Collection[str] | None = None,
        layout: Layout | None = None,
    ) -> None:
        self.n, self.size = n, size
        self.layout = layout = layout or paper_layout()
        self.length = 0
        self.lengths = np.zeros(size, dtype=np.int64)
        table, flags = layout.channels, layout.flags
        keep = set(table) | set(flags) if channels is None else set(channels) | {"t"}
        self.floats = [k for k in table if k in keep and k != "t"]
        self.flags = [k for k in flags if k in keep]
        # One block per dtype, (N, channels, B): a sample is written with one copy.
        self.block = np.zeros((n, len(self.floats), size))
        self.flag_block = np.zeros((n, len(self.flags), size), dtype=bool)
        self.arrays: dict[str, NDArray[Any]] = {"t": np.zeros(n)}
        self.arrays.update({k: self.block[:, j, :] for j, k in enumerate(self.floats)})
        self.arrays.update({k: self.flag_block[:, j, :] for j, k in enumerate(self.flags)})
        rows = layout.rows
        self._float_rows = np.array([rows.index(k) for k in self.floats], np.intp)
        self._flag_rows = np.array([list(flags).index(k) for k in self.flags], np.intp)
        self._all = len(self.floats) == len(rows) and len(self.flags) == len(flags)

    def record(self, k: int, frame: Frame) -> None:
        """Copies sample ``k`` of every kept channel from ``frame`` (one copy per dtype)."""
        if self._all:
            self.block[k] = frame.values
            self.flag_block[k] = frame.flags
        else:
            np.take(frame.values, self._float_rows, axis=0, out=self.block[k])
            np.take(frame.flags, self._flag_rows, axis=0, out=self.flag_block[k])

    def add_channel(self, name: str) -> NDArray[Any]:
        """Adds a float channel (e.g. a controller's telemetry) and returns its full array."""
        if name in self.arrays:
            raise ValueError(f"log channel {name!r} exists already")
        if not self.size:
            raise ValueError("a variant's log is a read-only view: add channels to the batch log")
        self.arrays[name] = np.zeros((self.n, self.size))
        return self.arrays[name]

    def variant(self, i: int) -> Log:
        """The log of variant ``i`` alone: (N,) views of its columns, its own length."""
        view = Log.__new__(Log)
        view.n, view.size, view.length = self.n, 0, int(self.lengths[i])
        view.layout = self.layout
        view.lengths = self.lengths[i : i + 1]
        view.arrays = {k: (v if v.ndim == 1 else v[:, i]) for k, v in self.arrays.items()}
        return view

    def __getattr__(self, name: str) -> NDArray[Any]:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name][: self.__dict__["length"]]
        raise AttributeError(name)

    def as_dict(self) -> dict[str, NDArray[Any]]:
        """The filled part of every channel, keyed by name."""
        return {k: v[: self.length] for k, v in self.arrays.items()}


def joint_log(log: Log, j: int) -> Any:
    """One joint's channels of a log under the paper's elbow names (the catch metrics' input).

    Args:
        log: A run's log (a variant's, (N,) channels).
        j: The joint's index in the arm.

    Returns:
        An object with ``t q qd q_meas qd_meas`` (joint j's) and, for a braked joint,
        ``brake brake_slip brake_torque`` (its brake's), each the filled part.
    """
    layout, arrays = log.layout, log.arrays
    arm, s = layout.arm, layout.arm.symbols[j]
    names = {"t": "t", "q": s, "qd": f"{s}d", "q_meas": f"{s}_meas", "qd_meas": f"{s}d_meas"}
    if j in arm.brake_index:
        k = arm.brake_index.index(j)
        for base in ("brake", "brake_slip", "brake_torque"):
            names[base] = layout.group(base)[k]
    view = {key: arrays[name][: log.length] for key, name in names.items() if name in arrays}
    return types.SimpleNamespace(**view)


@dataclasses.dataclass
class SimResult:
    """What :func:`twin.simulate` returns.

    Attributes:
        log: The per-sample log (filled up to ``log.length``).
        events: Events in time order.
        dac_saturated: Number of samples the D/A saturated.
        tach_saturated: Number of samples the tachometer A/D clipped.
        limit_hits: Number of times the shoulder hit a stop (= ``len(stop_hits)``).
        stop_hits: The shoulder's stop hits, in time order.
        disturbance_capped: Samples whose Sec IV disturbance torque was capped at its bound.
        final_state: (z, q, zd, qd) after the last period.
        config: The plant configuration used.
        mujoco_warnings: MuJoCo warnings raised during the run, name -> count.
        faults: The scheduled faults (``twin.rig.faults.Fault``).
        missed_samples: Samples whose D/A update was missed (loop overruns).
    """

    log: Log
    events: list[Event]
    dac_saturated: int = 0
    tach_saturated: int = 0
    limit_hits: int = 0
    stop_hits: list[StopHit] = dataclasses.field(default_factory=list)
    disturbance_capped: int = 0
    final_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    config: Any = None
    mujoco_warnings: dict[str, int] = dataclasses.field(default_factory=dict)
    faults: tuple[Any, ...] = ()
    missed_samples: int = 0

    def events_of(self, kind: str) -> list[Event]:
        """Events of one kind."""
        return [e for e in self.events if e.kind == kind]


class PhysicsError(RuntimeError):
    """The simulation diverged; carries the time, the state and everything computed.

    Attributes:
        t: Sample time of the failure [s].
        state: (z, q, zd, qd) at the failure (may be non-finite).
        result: The :class:`SimResult` up to the failure (log truncated, events so far).
        trace: Where a controller that raised failed (``twin.sim.trace.Trace``), or None.
    """

    def __init__(
        self,
        message: str,
        t: float,
        state: tuple[float, ...],
        result: SimResult,
        trace: Trace | None = None,
    ) -> None:
        super().__init__(f"{message} at t = {t:.6f} s, state (z, q, zd, qd) = {state}")
        self.t = t
        self.state = state
        self.result = result
        self.trace = trace
