"""Rerun recordings (.rrd) of twin runs, written headlessly (no viewer, no display).

Visualization only receives data: every ``log_*`` function takes arrays and writes one
stream with ``send_columns`` on the single timeline ``sim_time`` (the 2.9 kHz samples).
Entity layout, per controller ``C`` of the recording::

    /C/joints/{q, q_ref, q_meas, z, z_meas, qd, qd_meas, zd, zd_meas}   time series
    /C/error                     elbow tracking error q - q_ref [deg]
    /C/torque/{command, applied} shoulder torque [N m]
    /C/sliding/{s, phi_plus, phi_minus}  sliding variable and the layer [rad/s]
    /C/brake/{engaged, slipping, torque}  brake state and slip (0/1), its torque [N m]
    /C/phase/{trajectory, path, target, layer}   phase portrait (2D)
    /C/arm/...                   the arm in 3D: links, brake mass, payload, end-effector trail
    /C/events                    brake engage/release/slip/hold, stop hits, saturation, faults

The layout (``twin.viz.recording``) is built once per file; a comparison overlays their
errors, torques and sliding variables and shows the arms side by side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr

from twin.plant.params import ArmParams
from twin.sim.log import Event

TIMELINE = "sim_time"
COLORS = {"smc": (230, 90, 40), "ctc": (40, 120, 230), "pd": (60, 170, 90), "none": (128, 128, 128)}
DEG = 180.0 / math.pi


def _time(t: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, duration=t)]


def _series(
    rec: rr.RecordingStream,
    path: str,
    t: np.ndarray,
    values: np.ndarray,
    name: str,
    color: Sequence[int],
    width: float = 1.5,
) -> None:
    rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)
    rec.send_columns(path, indexes=_time(t), columns=rr.Scalars.columns(scalars=values))


def _shade(color: Sequence[int], k: float) -> tuple[int, int, int]:
    return tuple(int(min(255, c * k + 255 * (1 - k) * 0.5)) for c in color)  # type: ignore[return-value]


def _zquat(angle: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by ``angle`` [rad] about the vertical axis."""
    half = 0.5 * np.asarray(angle)
    zeros = np.zeros_like(half)
    return np.column_stack([zeros, zeros, np.sin(half), np.cos(half)])


def _has_reference(log: Any) -> bool:
    """Whether the run had an elbow reference (the engine logs NaN when it had none)."""
    return "q_ref" in log.arrays and log.length > 0 and bool(np.isfinite(log.q_ref).all())


def log_joint_motion(rec: rr.RecordingStream, prefix: str, log: Any, color: Sequence[int]) -> None:
    """q, q_ref, z and their rates, true and measured [deg, deg/s]."""
    t = log.t
    light = _shade(color, 0.5)
    _series(rec, f"{prefix}/joints/q", t, log.q * DEG, f"{prefix} q true", color)
    if _has_reference(log):
        _series(rec, f"{prefix}/joints/q_ref", t, log.q_ref * DEG, f"{prefix} q_d", (0, 0, 0), 1.0)
    _series(rec, f"{prefix}/joints/q_meas", t, log.q_meas * DEG, f"{prefix} q encoder", light, 1.0)
    _series(rec, f"{prefix}/joints/z", t, log.z * DEG, f"{prefix} z true", color)
    _series(rec, f"{prefix}/joints/z_meas", t, log.z_meas * DEG, f"{prefix} z encoder", light, 1.0)
    _series(rec, f"{prefix}/rates/qd", t, log.qd * DEG, f"{prefix} q' true", color)
    _series(
        rec, f"{prefix}/rates/qd_meas", t, log.qd_meas * DEG, f"{prefix} q' filtered", light, 1.0
    )
    _series(rec, f"{prefix}/rates/zd", t, log.zd * DEG, f"{prefix} z' true", color)
    _series(rec, f"{prefix}/rates/zd_meas", t, log.zd_meas * DEG, f"{prefix} z' tach", light, 1.0)


def log_error(rec: rr.RecordingStream, prefix: str, log: Any, color: Sequence[int]) -> None:
    """Elbow tracking error q - q_ref [deg] (nothing without a reference)."""
    if _has_reference(log):
        _series(rec, f"{prefix}/error", log.t, (log.q - log.q_ref) * DEG, f"{prefix} error", color)


def log_torque(rec: rr.RecordingStream, prefix: str, log: Any, color: Sequence[int]) -> None:
    """Commanded and applied (post-D/A) shoulder torque [N m]."""
    _series(
        rec,
        f"{prefix}/torque/command",
        log.t,
        log.u_cmd,
        f"{prefix} u command",
        _shade(color, 0.5),
        1.0,
    )
    _series(rec, f"{prefix}/torque/applied", log.t, log.u_applied, f"{prefix} u applied", color)


def log_sliding(
    rec: rr.RecordingStream, prefix: str, log: Any, phi: float, color: Sequence[int]
) -> None:
    """The sliding variable s = e' + lambda e [rad/s] with the +-Phi band (when logged)."""
    if "s" not in log.arrays:
        return
    _series(rec, f"{prefix}/sliding/s", log.t, log.s, f"{prefix} s", color)
    band = log.phi if "phi" in log.arrays else np.full(log.length, phi)  # the run's own Phi
    for sign, name in ((1.0, "phi_plus"), (-1.0, "phi_minus")):
        _series(
            rec,
            f"{prefix}/sliding/{name}",
            log.t,
            sign * band,
            f"{prefix} {'+' if sign > 0 else '-'}Phi",
            (0, 0, 0),
            1.0,
        )


def log_brake(rec: rr.RecordingStream, prefix: str, log: Any, color: Sequence[int]) -> None:
    """Brake engaged (0/1), slipping (0/1, when logged) and its torque [N m]."""
    _series(
        rec, f"{prefix}/brake/engaged", log.t, log.brake.astype(float), f"{prefix} brake on", color
    )
    if "brake_slip" in log.arrays:
        _series(
            rec,
            f"{prefix}/brake/slipping",
            log.t,
            log.brake_slip.astype(float),
            f"{prefix} brake slipping",
            _shade(color, 0.75),
        )
    _series(
        rec,
        f"{prefix}/brake/torque",
        log.t,
        log.brake_torque,
        f"{prefix} brake torque",
        _shade(color, 0.5),
    )


def log_phase_portrait(
    rec: rr.RecordingStream, prefix: str, log: Any, lam: float, phi: float, color: Sequence[int]
) -> None:
    """Fig. 10: the trajectory in the (q, q') plane, the target, and the lines s = +-Phi.

    With a constant reference (the step) the plane is (q, q'); with a moving one it is the
    error plane (e, e'), whose target is the origin.  A 2D view has one scale for both axes,
    so the vertical axis is q' / lambda [rad] (the lines s = +-Phi then have slope -1 and sit
    +-Phi/lambda from the target) and it points up.  Units on both axes: rad.
    """
    if not _has_reference(log):
        return
    fixed = bool(np.ptp(log.q_ref) == 0.0)
    if fixed:
        x, y, target = log.q, log.qd / lam, float(log.q_ref[0])
    else:
        x, y, target = log.q - log.q_ref, (log.qd - log.qd_ref) / lam, 0.0
    pts = np.column_stack([x, -y])  # 2D views have y down: flip so q' grows upwards
    size = max(float(np.ptp(x)), float(np.ptp(y)), 2 * phi / lam)
    rec.send_columns(
        f"{prefix}/phase/trajectory",
        indexes=_time(log.t),
        columns=rr.Points2D.columns(positions=pts),
    )
    rec.log(
        f"{prefix}/phase/trajectory",
        rr.Points2D.from_fields(radii=0.006 * size, colors=[color]),
        static=True,
    )
    rec.log(
        f"{prefix}/phase/path",
        rr.LineStrips2D(
            [pts[:: max(1, len(pts) // 4000)]], colors=[_shade(color, 0.4)], radii=0.002 * size
        ),
        static=True,
    )
    rec.log(
        f"{prefix}/phase/target",
        rr.Points2D([[target, 0.0]], radii=0.015 * size, colors=[(0, 160, 0)], labels=["target"]),
        static=True,
    )
    xs = np.array([target - 0.6 * size, target + 0.6 * size])
    lines = [np.column_stack([xs, (xs - target) - sign * phi / lam]) for sign in (1, -1)]
    rec.log(
        f"{prefix}/phase/layer",
        rr.LineStrips2D(
            lines, colors=[(0, 0, 0)], radii=0.002 * size, labels=["s = +Phi", "s = -Phi"]
        ),
        static=True,
    )
    axes = [[[xs[0], 0.0], [xs[1], 0.0]], [[target, -0.6 * size], [target, 0.6 * size]]]
    rec.log(
        f"{prefix}/phase/axes",
        rr.LineStrips2D(
            axes,
            colors=[(170, 170, 170)],
            radii=0.001 * size,
            labels=["q [rad]" if fixed else "e [rad]", "q'/lambda [rad]" if fixed else "e'/lambda"],
        ),
        static=True,
    )


def log_arm(
    rec: rr.RecordingStream,
    prefix: str,
    log: Any,
    params: ArmParams,
    payload_mass: float,
    color: Sequence[int],
) -> None:
    """The arm animated in 3D: link 1 turns by z, link 2 by q; brake mass, payload, trail."""
    base = f"{prefix}/arm"
    rec.log(
        base,
        rr.Points3D([[0, 0, 0]], radii=0.03, colors=[(60, 60, 60)], labels=["shoulder"]),
        static=True,
    )
    rec.send_columns(
        f"{base}/link1",
        indexes=_time(log.t),
        columns=rr.Transform3D.columns(quaternion=_zquat(log.z)),
    )
    rec.log(
        f"{base}/link1/geom",
        rr.LineStrips3D([[[0, 0, 0], [params.l1, 0, 0]]], radii=0.015, colors=[color]),
        static=True,
    )
    rec.log(
        f"{base}/link1/brake",
        rr.Points3D([[params.l1, 0, 0]], radii=0.035, colors=[(200, 40, 40)], labels=["brake m3"]),
        static=True,
    )
    rec.send_columns(
        f"{base}/link1/link2",
        indexes=_time(log.t),
        columns=rr.Transform3D.columns(
            translation=np.tile([params.l1, 0.0, 0.0], (log.length, 1)), quaternion=_zquat(log.q)
        ),
    )
    rec.log(
        f"{base}/link1/link2/geom",
        rr.LineStrips3D([[[0, 0, 0], [params.l2, 0, 0]]], radii=0.012, colors=[_shade(color, 0.7)]),
        static=True,
    )
    radius = 0.02 + 0.02 * min(payload_mass, 2.0)
    rec.log(
        f"{base}/link1/link2/payload",
        rr.Points3D(
            [[params.l2, 0, 0]],
            radii=radius,
            colors=[(230, 180, 30)],
            labels=[f"payload {payload_mass:.2f} kg"],
        ),
        static=True,
    )
    tip = np.column_stack(
        [
            params.l1 * np.cos(log.z) + params.l2 * np.cos(log.z + log.q),
            params.l1 * np.sin(log.z) + params.l2 * np.sin(log.z + log.q),
            np.zeros(log.length),
        ]
    )
    rec.send_columns(
        f"{base}/trail", indexes=_time(log.t), columns=rr.Points3D.columns(positions=tip)
    )
    rec.log(
        f"{base}/trail",
        rr.Points3D.from_fields(radii=0.006, colors=[_shade(color, 0.6)]),
        static=True,
    )


def log_events(rec: rr.RecordingStream, prefix: str, events: Sequence[Event]) -> None:
    """Events as a text log on the timeline (brake, stop hits, saturation, faults)."""
    if not events:
        return
    t = np.array([e.t for e in events])
    text = [f"{prefix}: {e.kind} {e.detail}" for e in events]
    level = [
        "WARN"
        if e.kind in ("stop_hit", "brake_slip", "dac_saturation", "tach_saturation", "fault_start")
        else "INFO"
        for e in events
    ]
    rec.send_columns(
        f"{prefix}/events", indexes=_time(t), columns=rr.TextLog.columns(text=text, level=level)
    )
