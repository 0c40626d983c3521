"""One Rerun recording per scenario run: the default layout and the writer.

The blueprint is built once per file: the animated arms and the phase portraits on the
left, overlaid time series on the right, events below.  ``write_recording`` calls the
``log_*`` functions of ``twin.viz.streams`` (one per stream) for every controller of the run.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.controllers.passive import LAMBDA, PHI
from twin.plant.params import ArmParams
from twin.sim.log import Event
from twin.viz.streams import (
    COLORS,
    TIMELINE,
    log_arm,
    log_brake,
    log_error,
    log_events,
    log_joint_motion,
    log_phase_portrait,
    log_sliding,
    log_torque,
)


def blueprint(controllers: Sequence[str]) -> rrb.Blueprint:
    """The default layout: arms and phase portraits left, overlaid time series right."""
    cs = list(controllers)
    past = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    trail = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-1.0),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    eye = rrb.EyeControls3D(
        position=(0.0, -0.8, 1.5), look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 0.0, 1.0)
    )
    arms = [
        rrb.Spatial3DView(
            name=f"arm ({c})", origin=f"/{c}/arm", time_ranges=[trail], eye_controls=eye
        )
        for c in cs
    ]
    phases = [
        rrb.Spatial2DView(name=f"phase portrait ({c})", origin=f"/{c}/phase", time_ranges=[past])
        for c in cs
    ]

    def overlay(name: str, sub: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name,
            origin="/",
            contents=[f"/{c}/{sub}/**" for c in cs] + [f"/{c}/{sub}" for c in cs],
        )

    right = rrb.Vertical(
        rrb.TimeSeriesView(
            name="elbow q, q_d [deg]",
            origin="/",
            contents=[f"/{c}/joints/{k}" for c in cs for k in ("q", "q_ref", "q_meas")],
        ),
        overlay("tracking error [deg]", "error"),
        overlay("shoulder torque [N m]", "torque"),
        overlay("sliding variable s [rad/s]", "sliding"),
        rrb.TimeSeriesView(
            name="shoulder z [deg]",
            origin="/",
            contents=[f"/{c}/joints/{k}" for c in cs for k in ("z", "z_meas")],
        ),
        rrb.TimeSeriesView(
            name="rates [deg/s]", origin="/", contents=[f"/{c}/rates/**" for c in cs]
        ),
        overlay("brake (on, torque N m)", "brake"),
    )
    left = rrb.Vertical(
        rrb.Horizontal(*arms),
        rrb.Horizontal(*phases),
        rrb.TextLogView(name="events", origin="/"),
        row_shares=[3, 3, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[2, 3]),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def recording_id(title: str, runs: Mapping[str, tuple[Any, Sequence[Event]]]) -> str:
    """A recording id unique to the recorded data and deterministic in it.

    Two recordings of different runs (say, two seeds) never share an id, so the viewer
    never merges them when both are opened; the same run recorded twice gets the same id
    (and the same bytes).
    """
    digest = hashlib.sha256(title.encode())
    for name, (log, _) in runs.items():
        digest.update(name.encode())
        for channel, values in sorted(log.as_dict().items()):  # every channel: seeds differ
            digest.update(channel.encode())
            digest.update(np.ascontiguousarray(values).tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def write_recording(
    path: str | Path,
    *,
    title: str,
    runs: Mapping[str, tuple[Any, Sequence[Event]]],
    params: ArmParams,
    payload_mass: float = 0.0,
    lam: float = LAMBDA,
    phi: float = PHI,
) -> None:
    """Writes one .rrd with every run in ``runs`` (controller -> (log, events)).

    Args:
        path: Output file.
        title: Recording name (the scenario).
        runs: Logs and events per controller; several controllers make a comparison.
        params: Arm geometry for the 3D view (the plant's: payload folded in is fine).
        payload_mass: Payload mass shown at the tip [kg].
        lam: lambda of the sliding surface (phase-portrait lines).
        phi: Boundary layer Phi [rad/s].
    """
    rec = rr.RecordingStream(
        application_id="passive_arm_twin", recording_id=recording_id(title, runs)
    )
    rec.save(str(path), default_blueprint=blueprint(list(runs)))
    for name, (log, events) in runs.items():
        color = COLORS.get(name, (128, 0, 128))
        log_joint_motion(rec, name, log, color)
        log_error(rec, name, log, color)
        log_torque(rec, name, log, color)
        log_sliding(rec, name, log, phi, color)
        log_brake(rec, name, log, color)
        log_phase_portrait(rec, name, log, lam, phi, color)
        log_arm(rec, name, log, params, payload_mass, color)
        log_events(rec, name, events)
    rec.flush()
    rec.disconnect()
