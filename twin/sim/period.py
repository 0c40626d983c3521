"""One 2.9 kHz control period of a wired rig, in the one order every path steps it.

The batched engine (``twin.sim.engine``), the dm_control environment
(``twin.scenarios.env``), the Gymnasium cohorts (``twin.gym.core``) and the
software-in-the-loop server (``twin.sil``) all step a period as:

1. :meth:`Period.sample` (sample k, t_k = k / rate): faults due at k start or end (their
   events to the monitor), the true state into the frame and the sensors' readings, the
   goal's references at t_k into the frame's reference rows, and the brake's switches due
   at t_k (so the computer reads the brake as it is);
2. :meth:`Period.brakes`: the computer's brake command (if any) starts its latency; a
   switch due now (zero latency) applies;
3. :meth:`Period.command`: the torque command through the rig (delay, overruns, D/A,
   actuator faults, the Sec IV torque), a D/A or tachometer saturation episode reported;
4. the physics steps the period (the one thing each path does its own way: one
   ``Batch.step``, dm_control's ``n_sub_steps``, a cohort's share of a batch step);
5. :meth:`Period.finish`: the brake's torque, rating and slip (``RigIO.after_step``, a
   breakaway re-steps the period through the brake's ``Stepper``), then the monitor's
   divergence and stop checks.

What is not the rig's stays with its caller: the engine's controller call, brake
schedule, log and progress; an environment's action, observation and reward.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from twin.rig.frame import Frame
from twin.sim.wiring import Rig

#: A reference: ``reference(t, q_d, q_d', q_d'')`` writes (B,) rows at times t (B,) [s].
Reference = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


class References:
    """The goal's references of B arms written into a frame's reference rows each sample.

    Args:
        frame: The frame whose ``ref`` rows receive q_d, q_d', q_d'' per joint of q.
        references: One per joint of q (None: that joint has none; its rows stay NaN).

    Attributes:
        t: (B,) the current sample's time [s].
        ref: (3, r, B) view of the frame's reference rows.
    """

    def __init__(self, frame: Frame, references: Sequence[Reference | None]) -> None:
        size, r = frame.values.shape[1], frame.layout.r
        self.t = np.zeros(size)
        self.ref = frame.ref.reshape(3, r, size)  # a view: the frame's rows
        self._each = [(f, tuple(self.ref[:, j])) for j, f in enumerate(references) if f]
        for j, f in enumerate(references):
            if f is None:
                self.ref[:, j] = np.nan

    def at(self, t: float) -> None:
        """Every reference at ``t`` [s] into the rows (and ``t`` into :attr:`t`)."""
        self.t[:] = t
        for reference, rows in self._each:
            reference(self.t, *rows)


class Period:
    """The per-period order of one wired rig of B arms.

    Args:
        rig: The wired rig (``twin.sim.wiring.wire_rig``).
        references: The goal's reference per joint of q (None: that joint has none; its
            rows stay NaN).
        refresh: Called in :meth:`finish` between the brake's check (which may re-step
            the period) and the monitor's: it brings the caller's copy of the MuJoCo
            warning counts up to date (None: the monitor reads live counts).

    Attributes:
        t: (B,) the current sample's time [s] (the observation's ``t`` may be this array).
        ref: (3, r, B) view of the frame's reference rows: q_d, q_d', q_d'' per joint of q.
    """

    def __init__(
        self,
        rig: Rig,
        references: Sequence[Reference | None],
        refresh: Callable[[], None] | None = None,
    ) -> None:
        self.io, self.monitor, self.frame, self._refresh = rig.io, rig.monitor, rig.frame, refresh
        frame, self.rate = rig.frame, rig.io.rate
        self.references = References(frame, references)
        self.t, self.ref = self.references.t, self.references.ref
        sat = frame.flags[2 * frame.layout.nb :]  # the D/A rows, then the tachometers'
        self._sat_rows, self._no_sat = sat, np.zeros_like(sat).tobytes()
        self._no_row = np.zeros_like(frame.dac_saturated).tobytes()
        self._tach_rate = frame.true[frame.layout.n + rig.io.h.z_index]  # what it reports

    def sample(self, k: int) -> None:
        """Sample k: faults due, true state and readings, references, due brake switches."""
        io, t = self.io, k / self.rate
        io.sample(k)
        if io.events:  # a fault started or ended
            self.monitor.record(io.events)
            io.events.clear()
        self.references.at(t)
        io.brake.update(t)  # a due switch applies (the brake reports it)

    def brakes(self, t: float, command: np.ndarray | bool | None = None) -> None:
        """The brake command at ``t`` [s]: (nb, B) or (B,) bool, or None (none); due switches."""
        if command is not None:
            self.io.brake.command(t, command)
        self.io.brake.update(t)

    def command(self, k: int, t: float, u: np.ndarray) -> None:
        """Torques u [N m], (r, B) or (B,) with one motor, through the rig for period k."""
        io, frame, mon = self.io, self.frame, self.monitor
        io.command(t, u, mon.stopped)
        # bool buffers tested by their bytes: cheaper than any ufunc reduction or count
        if self._sat_rows.tobytes() != self._no_sat:
            if frame.dac_saturated.tobytes() != self._no_row:
                mon.saturation(k, t, "dac", frame.dac_saturated.any(axis=0), io.dac_in[0])
            if frame.tach_saturated.tobytes() != self._no_row:
                mon.saturation(k, t, "tach", frame.tach_saturated.any(axis=0), self._tach_rate)

    def finish(self, k: int) -> None:
        """After the physics stepped period k: the brakes' torque and rating, the checks."""
        self.io.after_step(k / self.rate)
        if self._refresh is not None:
            self._refresh()
        self.monitor.check(k, (k + 1) / self.rate)
