"""Rerun recordings of any arm (docs/arms.md): n links, every joint, motor and brake.

The paper's two-link arms get the paper's recording (``twin.viz.recording``: tracking
error, sliding variable, the elbow's phase portrait); every other arm gets this one, written
from the arm's channel table (``twin.rig.layout``).  Entity layout, per run ``C``::

    /C/joints/<joint>, /C/joints/<joint>_meas   angle: true, encoder [deg]
    /C/joints/<joint>_ref, /C/errors/<joint>    a tracked joint's reference and its error
                                                (the joints of q with a reference) [deg]
    /C/torque/<motor>                           torque applied at the joint [N m]
    /C/brake/<joint>, /C/brake/<joint>_torque   brake engaged (0/1), its torque [N m]
    /C/phase/<joint>                            a passive joint's phase portrait (2D):
                                                angle [deg] against rate [deg/s]
    /C/arm/link1/link2/...                      the arm in 3D: one transform per joint
                                                (its angle), links, tip masses, payload,
                                                the last link's tip trail
    /C/events                                   brake, stop hits, saturation, faults

Visualization only receives data: each ``_log_*`` writes its streams with ``send_columns``
on the timeline ``sim_time``; the blueprint is built once, from what was written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.sim.log import Event
from twin.viz.recording import data_range, events_view, eye, recording_id, save, tabbed
from twin.viz.streams import DEG, log_events, time_columns, zquat

#: Joint colours, base outwards (matplotlib's tab10; the n <= 6 of docs/arms.md).
HUES = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75))  # fmt: skip


def _scalar(rec: rr.RecordingStream, path: str, t: np.ndarray, y: np.ndarray, name: str,
            rgb: tuple[int, int, int], width: float = 1.0) -> None:  # fmt: skip
    """One scalar stream: its style (static), its values on the timeline."""
    rec.log(path, rr.SeriesLines(names=name, colors=[rgb], widths=width), static=True)
    rec.send_columns(path, indexes=time_columns(t), columns=rr.Scalars.columns(scalars=y))


def _log_joints(rec: rr.RecordingStream, run: str, log: Any) -> dict[str, np.ndarray]:
    """Every joint's true angle and encoder reading [deg], every motor's and brake's."""
    layout, n = log.layout, log.length
    arm, a, t = layout.arm, log.arrays, log.t
    out: dict[str, np.ndarray] = {}
    for i, (name, s) in enumerate(zip(arm.names, arm.symbols, strict=True)):
        hue = HUES[i % len(HUES)]
        out[f"joints/{name}"] = a[s][:n] * DEG
        _scalar(rec, f"{run}/joints/{name}", t, out[f"joints/{name}"], f"{name} true", hue)
        meas = a[f"{s}_meas"][:n] * DEG
        _scalar(rec, f"{run}/joints/{name}_meas", t, meas, f"{name} encoder", hue, 0.5)
        ref = a.get(f"{s}_ref")
        if ref is not None and n and np.isfinite(ref[:n]).all():  # a joint of q, tracked
            out[f"joints/{name}_ref"] = ref[:n] * DEG
            _scalar(rec, f"{run}/joints/{name}_ref", t, ref[:n] * DEG, f"{name} reference",
                    (90, 90, 90), 0.75)  # fmt: skip
            out[f"errors/{name}"] = out[f"joints/{name}"] - ref[:n] * DEG
            _scalar(rec, f"{run}/errors/{name}", t, out[f"errors/{name}"], f"{name} error", hue)
    for i, channel in zip(arm.motor_index, layout.group("u_applied"), strict=True):
        out[f"torque/{arm.names[i]}"] = a[channel][:n]
        name = arm.names[i]
        _scalar(rec, f"{run}/torque/{name}", t, a[channel][:n], f"{name} torque", HUES[i])
    for k, i in enumerate(arm.brake_index):
        name, hue = arm.names[i], HUES[i % len(HUES)]
        engaged = a[layout.group("brake")[k]][:n].astype(float)
        out[f"brake/{name}"] = engaged
        _scalar(rec, f"{run}/brake/{name}", t, engaged, f"{name} brake", hue)
        torque = a[layout.group("brake_torque")[k]][:n]
        out[f"brake/{name}_torque"] = torque
        _scalar(rec, f"{run}/brake/{name}_torque", t, torque, f"{name} brake torque", hue)
    return out


def _log_phase(rec: rr.RecordingStream, run: str, log: Any) -> list[str]:
    """Each passive joint's path in (angle [deg], rate [deg/s]) and its point in time."""
    arm, a, n = log.layout.arm, log.arrays, log.length
    names = []
    for i in arm.passive_index:
        name, s, hue = arm.names[i], arm.symbols[i], HUES[i % len(HUES)]
        xy = np.column_stack([a[s][:n] * DEG, a[f"{s}d"][:n] * DEG])
        path = f"{run}/phase/{name}"
        rec.log(f"{path}/path", rr.LineStrips2D([xy], colors=[hue], radii=0.5), static=True)
        rec.log(f"{path}/now", rr.Points2D.from_fields(radii=3.0, colors=[hue]), static=True)
        rec.send_columns(
            f"{path}/now", indexes=time_columns(log.t), columns=rr.Points2D.columns(positions=xy)
        )
        names.append(name)
    return names


def _log_links(rec: rr.RecordingStream, run: str, log: Any, payload_mass: float) -> np.ndarray:
    """The arm in 3D, one transform per joint; returns the plane box it swept [m]."""
    arm, a, n = log.layout.arm, log.arrays, log.length
    base = f"{run}/arm"
    rec.log(base, rr.Points3D([[0, 0, 0]], radii=0.03, colors=[(60, 60, 60)]), static=True)
    path, heading = base, np.zeros(n)
    points = [np.zeros((n, 2))]
    for i, (link, s) in enumerate(zip(arm.links, arm.symbols, strict=True)):
        path = f"{path}/link{i + 1}"
        shift = [arm.links[i - 1].length, 0.0, 0.0] if i else [0.0, 0.0, 0.0]
        rec.send_columns(
            path,
            indexes=time_columns(log.t),
            columns=rr.Transform3D.columns(
                translation=np.tile(shift, (n, 1)), quaternion=zquat(a[s][:n])
            ),
        )
        geom = [[[0, 0, 0], [link.length, 0, 0]]]
        hue = HUES[i % len(HUES)]
        rec.log(f"{path}/geom", rr.LineStrips3D(geom, radii=0.012, colors=[hue]), static=True)
        if link.tip_mass > 0:
            tip = rr.Points3D([[link.length, 0, 0]], radii=0.03, colors=[(70, 70, 70)])
            rec.log(f"{path}/{link.tip_name}", tip, static=True)
        if link.payload:
            radius = 0.02 + 0.02 * min(payload_mass, 2.0)
            mass = rr.Points3D([[link.length, 0, 0]], radii=radius, colors=[(230, 180, 30)],
                               labels=[f"payload {payload_mass:.2f} kg"])  # fmt: skip
            rec.log(f"{path}/payload", mass, static=True)
        heading = heading + a[s][:n]
        step = link.length * np.column_stack([np.cos(heading), np.sin(heading)])
        points.append(points[-1] + step)
    trail = np.column_stack([points[-1], np.zeros(n)])
    rec.send_columns(f"{base}/trail", indexes=time_columns(log.t),
                     columns=rr.Points3D.columns(positions=trail))  # fmt: skip
    rec.log(f"{base}/trail", rr.Points3D.from_fields(radii=0.006), static=True)
    swept = np.vstack(points)
    return np.array([swept.min(axis=0), swept.max(axis=0)])


def _plot(name: str, paths: Sequence[str], values: Sequence[np.ndarray]) -> rrb.TimeSeriesView:
    lo, hi = data_range(list(values), None)
    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=list(paths),
        axis_y=rrb.ScalarAxis(range=(lo, hi), zoom_lock=False),
    )


def _blueprint(runs: Mapping[str, dict[str, Any]], tab: str | None = None) -> rrb.Blueprint:
    """Arms and events left; angles, torques and brakes right; a tab of phase portraits."""
    names = list(runs)
    box = np.array([
        np.min([r["box"][0] for r in runs.values()], axis=0),
        np.max([r["box"][1] for r in runs.values()], axis=0),
    ])  # fmt: skip
    left = rrb.Vertical(
        rrb.Spatial3DView(
            name="arm", origin="/", contents=[f"/{r}/arm/**" for r in names], eye_controls=eye(box)
        ),
        events_view(),
        row_shares=[3, 1],
    )
    plots = []
    groups = (
        ("joints/", "joint angles [deg]", lambda k: True),
        ("errors/", "tracking errors [deg]", lambda k: True),
        ("torque/", "motor torques at the joints [N m]", lambda k: True),
        ("brake/", "brakes engaged (0/1)", lambda k: not k.endswith("_torque")),
        ("brake/", "brake torques [N m]", lambda k: k.endswith("_torque")),
    )
    for group, title, keep in groups:
        keys = [(r, k) for r in names for k in runs[r]["series"] if k.startswith(group) and keep(k)]
        if keys:
            paths = [f"/{r}/{k}" for r, k in keys]
            plots.append(_plot(title, paths, [runs[r]["series"][k] for r, k in keys]))
    phases = [
        rrb.Spatial2DView(name=f"{r}: {j} angle [deg] vs rate [deg/s]", origin=f"/{r}/phase/{j}")
        for r in names
        for j in runs[r]["phase"]
    ]
    tabs = [rrb.Horizontal(left, rrb.Vertical(*plots), column_shares=[1, 1], name="arm")]
    if phases:
        tabs.append(rrb.Grid(*phases, name="phase portraits"))
    return tabbed(tabs, tab)


def write_arm_recording(
    path: str | Path,
    *,
    title: str,
    runs: Mapping[str, tuple[Any, Sequence[Event]]],
    payload_mass: float = 0.0,
    tab: str | None = None,
) -> None:
    """Writes one .rrd of runs of any arm (controller -> (log, events)), atomically.

    Args:
        path: Output file.
        title: Recording name (the scenario).
        runs: Logs (their layout names the arm) and events per controller.
        payload_mass: Payload mass shown at the payload link's tip [kg].
        tab: The tab the viewer opens on (``arm``, ``phase portraits``); the first by
            default.

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
        ValueError: ``tab`` is not one of the recording's tabs.
    """
    rec = rr.RecordingStream(
        application_id="passive_arm_twin", recording_id=recording_id(title, runs)
    )
    memory = rec.memory_recording()
    written: dict[str, dict[str, Any]] = {}
    for name, (log, events) in runs.items():
        series = _log_joints(rec, name, log)
        phase = _log_phase(rec, name, log)
        box = _log_links(rec, name, log, payload_mass)
        log_events(rec, name, events)
        written[name] = {"series": series, "phase": phase, "box": box}
    save(rec, memory, path, lambda: _blueprint(written, tab))
