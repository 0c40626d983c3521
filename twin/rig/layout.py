"""The channels of an arm: one name per joint, motor and brake, in the frame's row order.

Every layer names an arm's signals by this table (the log, ``.npz``, JSON, recordings):

* per joint (symbol s, the description's ``symbol``, default the joint's name; the paper's
  arm: ``z`` shoulder, ``q`` elbow): ``s`` true angle, ``sd`` true rate, ``s_meas`` encoder,
  ``sd_meas`` measured rate (the tachometer on a motor that has one, else the filtered
  derivative of the encoder);
* per joint of q = [q_act; q_pas] (eq. 2, ``Arm.q_index``, in that order: the r joints
  the reduced dynamics (10) control; the paper's arm: the elbow): ``s_ref``, ``sd_ref``,
  ``sdd_ref``, the scenario's reference;
* per motor: ``u_cmd``, ``u_applied``, ``tau_dist`` and the flags ``dac_saturated``,
  ``tach_saturated``; per braked joint: ``brake_torque`` and the flags ``brake``,
  ``brake_slip``.  Where the arm has several motors (brakes), each of these names carries
  the joint's name: ``u_cmd_elbow``, ``brake_wrist``; with one, the bare name (the
  paper's ``u_cmd``, ``brake``).

Rows are grouped (true angles, true rates, readings, reference rows, commands, ...) so a
group is one (k, B) block of the frame; on the paper's arm the table is the one the twin
has always logged (``z, q, zd, qd, z_meas, ...``), row for row.
"""

from __future__ import annotations

import dataclasses
import functools

from twin.plant.arm import Arm, arm_error, paper_arm


def _suffixed(base: str, names: tuple[str, ...]) -> tuple[str, ...]:
    """``base`` alone for one element, ``base_<name>`` for each of several."""
    return (base,) if len(names) == 1 else tuple(f"{base}_{n}" for n in names)


@dataclasses.dataclass(frozen=True)
class Layout:
    """An arm's channel names, in the frame's order, and the groups they form.

    Attributes:
        arm: The description.
        channels: Float channels (name: unit and meaning), ``t`` first, then the frame's
            rows in order.
        flags: Boolean channels, in the frame's flag-row order.
    """

    arm: Arm
    channels: dict[str, str]
    flags: dict[str, str]

    @property
    def n(self) -> int:
        """Joints."""
        return self.arm.n

    @property
    def r(self) -> int:
        """Motors."""
        return self.arm.r

    @property
    def p(self) -> int:
        """Passive joints."""
        return len(self.arm.passive_index)

    @property
    def nb(self) -> int:
        """Brakes."""
        return len(self.arm.brake_index)

    @property
    def rows(self) -> tuple[str, ...]:
        """The frame's float rows (every channel but ``t``)."""
        return tuple(k for k in self.channels if k != "t")

    def group(self, base: str) -> tuple[str, ...]:
        """The channel names of one per-motor or per-brake quantity (``u_cmd``, ``brake``)."""
        arm = self.arm
        if base in ("u_cmd", "u_applied", "tau_dist", "dac_saturated", "tach_saturated"):
            return _suffixed(base, tuple(arm.names[i] for i in arm.motor_index))
        if base in ("brake", "brake_slip", "brake_torque"):
            return _suffixed(base, tuple(arm.names[i] for i in arm.brake_index))
        raise KeyError(base)


def _joint_channels(arm: Arm) -> dict[str, str]:
    names, symbols = arm.names, arm.symbols
    out: dict[str, str] = {}
    for s, name in zip(symbols, names, strict=True):
        out[s] = f"rad, true {name} angle at the sample"
    for s, name in zip(symbols, names, strict=True):
        out[f"{s}d"] = f"rad/s, true {name} rate"
    for s, name in zip(symbols, names, strict=True):
        out[f"{s}_meas"] = f"rad, {name} encoder reading"
    for i, (s, name) in enumerate(zip(symbols, names, strict=True)):
        j = arm.joints[i]
        how = "tachometer reading" if j.is_motor and j.tach_resolution else "filtered rate estimate"
        out[f"{s}d_meas"] = f"rad/s, {name} {how}"
    tracked = [(symbols[i], names[i]) for i in arm.q_index]
    for s, name in tracked:
        out[f"{s}_ref"] = f"rad, the scenario's {name} reference (NaN: none)"
    for s, name in tracked:
        out[f"{s}d_ref"] = f"rad/s, reference rate of the {name}"
    for s, name in tracked:
        out[f"{s}dd_ref"] = f"rad/s^2, reference acceleration of the {name}"
    return out


@functools.cache
def layout_of(arm: Arm) -> Layout:
    """The channel table of ``arm``.

    Raises:
        ValueError: Two channels would have one name (``arm file 'F': joint: ...``).
    """
    channels = {"t": "s, sample time k / sample_rate", **_joint_channels(arm)}
    motors = tuple(arm.names[i] for i in arm.motor_index)
    brakes = tuple(arm.names[i] for i in arm.brake_index)
    per_motor = (
        ("u_cmd", "N m, commanded {} torque"),
        ("u_applied", "N m, {} motor torque at the joint after D/A and saturation (held)"),
        ("tau_dist", "N m, Sec IV uncertainty torque on the {}, held (0 if off)"),
    )
    for base, text in per_motor:
        for name, joint in zip(_suffixed(base, motors), motors, strict=True):
            channels[name] = text.format(joint)
    for name, joint in zip(_suffixed("brake_torque", brakes), brakes, strict=True):
        channels[name] = (
            f"N m, brake torque on the {joint} at the period's last substep: the lock's "
            "holding torque, or the kinetic friction torque while slipping"
        )
    flags: dict[str, str] = {}
    for name, joint in zip(_suffixed("brake", brakes), brakes, strict=True):
        flags[name] = f"the {joint} brake engaged (locked or slipping) during the period"
    for name, joint in zip(_suffixed("brake_slip", brakes), brakes, strict=True):
        flags[name] = f"the engaged {joint} brake slipped in the period"
    for name, joint in zip(_suffixed("dac_saturated", motors), motors, strict=True):
        flags[name] = f"the {joint} command saturated its D/A"
    for name, joint in zip(_suffixed("tach_saturated", motors), motors, strict=True):
        flags[name] = f"the {joint} tachometer reading was clipped by its A/D"
    names = [*channels, *flags]
    dup = next((x for x in names if names.count(x) > 1), None)
    if dup is not None:
        raise arm_error(arm, "joint", f"two channels would be named {dup!r} (set symbol)")
    return Layout(arm, channels, flags)


def paper_layout() -> Layout:
    """The paper's arm's table (``z, q, ...``; ``twin.rig.frame.CHANNELS``)."""
    return layout_of(paper_arm())
