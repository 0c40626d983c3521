"""The rig's per-sample frame: the channels and flags it writes, and the events it reports.

The rig (``twin.rig.io``) writes one :class:`Frame` per control sample and reports what
happened as :class:`Event` records; the simulation's log (``twin.sim.log``, which re-exports
these names) keeps the frames.  Public channel names (the paper's symbols: z shoulder, q
elbow) are listed in :data:`CHANNELS` and :data:`FLAGS` and in docs/controllers.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Float channels of the log, one value per control sample (name: unit and meaning).
CHANNELS: dict[str, str] = {
    "t": "s, sample time k / sample_rate",
    "z": "rad, true shoulder angle at the sample",
    "q": "rad, true elbow angle",
    "zd": "rad/s, true shoulder rate",
    "qd": "rad/s, true elbow rate",
    "z_meas": "rad, shoulder encoder reading",
    "q_meas": "rad, elbow encoder reading",
    "zd_meas": "rad/s, tachometer reading",
    "qd_meas": "rad/s, filtered elbow-rate estimate",
    "q_ref": "rad, the scenario's elbow reference q_d (NaN: none)",
    "qd_ref": "rad/s, reference rate q_d'",
    "qdd_ref": "rad/s^2, reference acceleration q_d''",
    "u_cmd": "N m, commanded shoulder torque",
    "u_applied": "N m, motor torque at the joint after D/A and saturation (held over the period)",
    "tau_dist": "N m, Sec IV uncertainty torque computed at the sample, held (0 if off)",
    "brake_torque": "N m, brake torque on the elbow at the period's last substep: the lock's "
    "holding torque, or the kinetic friction torque while slipping (never above the rating)",
}
#: Boolean channels.
FLAGS: dict[str, str] = {
    "brake": "brake engaged (applied: elbow locked or slipping) during the period",
    "brake_slip": "the engaged brake slipped (kinetic friction, elbow unlocked) in the period",
    "dac_saturated": "the command saturated the D/A",
    "tach_saturated": "the tachometer reading was clipped by the A/D",
}


class Frame:
    """One control sample of every channel for B variants, written in place by its producers.

    The rig writes the true state, the sensor readings, the reference, the torques and the
    brake's holding torque into the rows of ``values``; the brake and saturation flags go
    into ``flags``.  :meth:`twin.sim.log.Log.record` copies a frame into the log with one
    call per dtype.

    Args:
        size: Variants B.
    """

    FLOAT_ROWS: tuple[str, ...] = tuple(k for k in CHANNELS if k != "t")

    def __init__(self, size: int) -> None:
        self.values = np.zeros((len(self.FLOAT_ROWS), size))
        self.flags = np.zeros((len(FLAGS), size), dtype=bool)
        row = {name: j for j, name in enumerate(self.FLOAT_ROWS)}
        self.row = row
        self.true = self.values[row["z"] : row["qd"] + 1]  # (4, B): z, q, zd, qd
        self.meas = self.values[row["z_meas"] : row["qd_meas"] + 1]  # (4, B)
        self.ref = self.values[row["q_ref"] : row["qdd_ref"] + 1]  # (3, B)
        self.u_cmd, self.u_applied = self.values[row["u_cmd"]], self.values[row["u_applied"]]
        self.tau_dist, self.brake_torque = (
            self.values[row["tau_dist"]],
            self.values[row["brake_torque"]],
        )
        self.flag_row = {name: j for j, name in enumerate(FLAGS)}
        self.brake, self.brake_slip, self.dac_saturated, self.tach_saturated = self.flags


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
