"""The rig's per-sample frame: the channels and flags it writes, and the events it reports.

The rig (``twin.rig.io``) writes one :class:`Frame` per control sample and reports what
happened as :class:`Event` records; the simulation's log (``twin.sim.log``, which re-exports
these names) keeps the frames.  Channel names are the arm's
(``twin.rig.layout``; the paper's symbols z shoulder, q elbow on the paper's arm, listed in
:data:`CHANNELS` and :data:`FLAGS` and in docs/controllers.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from twin.rig.layout import Layout, paper_layout

#: The paper's arm's float channels, one value per control sample (name: unit and meaning);
#: any arm's: ``twin.rig.layout.layout_of(arm).channels``.
CHANNELS: dict[str, str] = paper_layout().channels
#: The paper's arm's boolean channels.
FLAGS: dict[str, str] = paper_layout().flags


class Frame:
    """One control sample of every channel for B variants, written in place by its producers.

    The rig writes the true state, the sensor readings, the reference, the torques and the
    brakes' holding torques into the rows of ``values``; the brake and saturation flags go
    into ``flags``.  :meth:`twin.sim.log.Log.record` copies a frame into the log with one
    call per dtype.  Each group of rows is one (k, B) block (n joints, r joints of q, r
    motors, nb brakes; ``twin.rig.layout``).

    Args:
        size: Variants B.
        layout: The arm's channels (default: the paper's arm).

    Attributes:
        true: (2n, B) true angles then rates.
        meas: (2n, B) encoder readings then measured rates.
        ref: (3r, B) the references of q = [q_act; q_pas] (``Arm.q_index``), then their
            rates, then their accelerations.
        u_cmd, u_applied, tau_dist: (r, B) per motor [N m].
        brake_torque: (nb, B) per brake [N m].
        brake, brake_slip: (nb, B) bool flags; dac_saturated, tach_saturated: (r, B).
    """

    def __init__(self, size: int, layout: Layout | None = None) -> None:
        self.layout = layout = layout or paper_layout()
        self.FLOAT_ROWS: tuple[str, ...] = layout.rows
        n, r, nb = layout.n, layout.r, layout.nb
        self.values = np.zeros((len(self.FLOAT_ROWS), size))
        self.flags = np.zeros((len(layout.flags), size), dtype=bool)
        self.row = {name: j for j, name in enumerate(self.FLOAT_ROWS)}
        v = self.values
        self.true, self.meas, self.ref = v[0 : 2 * n], v[2 * n : 4 * n], v[4 * n : 4 * n + 3 * r]
        o = 4 * n + 3 * r
        self.u_cmd, self.u_applied = v[o : o + r], v[o + r : o + 2 * r]
        self.tau_dist, self.brake_torque = v[o + 2 * r : o + 3 * r], v[o + 3 * r : o + 3 * r + nb]
        self.flag_row = {name: j for j, name in enumerate(layout.flags)}
        f = self.flags
        self.brake, self.brake_slip = f[0:nb], f[nb : 2 * nb]
        self.dac_saturated, self.tach_saturated = f[2 * nb : 2 * nb + r], f[2 * nb + r :]


@dataclasses.dataclass(frozen=True)
class Event:
    """Something that happened at one sample.

    Attributes:
        t: Sample time [s].
        kind: One of ``brake_engage``, ``brake_release``, ``brake_slip`` (the brake starts
            slipping: engaged on a moving elbow, or its holding torque was exceeded),
            ``brake_hold`` (a slip stopped: locked again), ``stop_hit`` (the shoulder ran
            into a stop of its sweep; see :class:`StopHit`), ``dac_saturation``,
            ``tach_saturation``, ``fault_start``, ``fault_end``.
        detail: Human-readable detail (a fault's: its text, ``motor_loss@2``).
    """

    t: float
    kind: str
    detail: str = ""
