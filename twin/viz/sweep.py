"""Rerun recording of a sweep's summary: each metric against the swept parameter."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.viz.streams import COLORS


def write_sweep_recording(
    path: str | Path, rows: Sequence[Mapping[str, Any]], parameters: Sequence[str]
) -> None:
    """A recording of a sweep's summary: each metric against the first numeric swept parameter.

    Two sequence timelines index the variants: ``<parameter> x1000`` (the parameter's
    value in thousandths, so a time-series view plots metric vs parameter directly; for
    example error vs payload mass in grams) and ``variant`` (sorted by the parameter).
    Per controller ``C`` the entities ``/sweep/C/<metric>`` hold one point per variant;
    ``/sweep/parameter/<name>`` holds the parameter values.
    """
    rec = rr.RecordingStream(application_id="passive_arm_twin", recording_id="sweep")
    metrics = [
        m
        for m in (
            "rms_error_deg",
            "max_error_deg",
            "rms_torque_nm",
            "error_change_deg",
            "reach_time_s",
        )
        if any(r.get(m) is not None for r in rows)
    ]
    numeric = [  # a text parameter (a fault) cannot be an axis
        p for p in parameters if all(isinstance(r.get(p, 0), int | float) for r in rows)
    ]
    x = numeric[0] if numeric else "variant"
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    views = [
        rrb.TimeSeriesView(
            name=f"{m} vs {x}", origin="/sweep", contents=[f"/sweep/{c}/{m}" for c in controllers]
        )
        for m in metrics
    ]
    views.append(rrb.TimeSeriesView(name=f"{x} (per variant)", origin="/sweep/parameter"))
    rec.save(str(path), default_blueprint=rrb.Blueprint(rrb.Grid(*views), collapse_panels=True))
    ok = [r for r in rows if not r["failed"]]
    for c in controllers:
        mine = sorted(
            (r for r in ok if r["controller"] == c),
            key=lambda r: (r.get(x, r["variant"]), r["variant"]),
        )
        if not mine:
            continue
        xs = np.array([r.get(x, r["variant"]) for r in mine], dtype=float)
        index = [
            rr.TimeColumn(f"{x} x1000", sequence=np.round(xs * 1000).astype(np.int64)),
            rr.TimeColumn("variant", sequence=np.arange(len(mine))),
        ]
        color = COLORS.get(c, (128, 0, 128))
        for m in metrics:
            vals = np.array([np.nan if r.get(m) is None else r[m] for r in mine], dtype=float)
            rec.log(
                f"/sweep/{c}/{m}",
                rr.SeriesPoints(names=f"{c} {m}", colors=[color], marker_sizes=3.0),
                static=True,
            )
            rec.send_columns(
                f"/sweep/{c}/{m}", indexes=index, columns=rr.Scalars.columns(scalars=vals)
            )
        if c == controllers[0]:
            rec.send_columns(
                f"/sweep/parameter/{x}", indexes=index, columns=rr.Scalars.columns(scalars=xs)
            )
    rec.flush()
    rec.disconnect()
