"""Rerun recording of a sweep's summary: each metric against the swept parameter's value.

A Rerun time-series view plots against a timeline, so each swept parameter is a sequence
timeline holding its value (times a power of ten when the values are not whole numbers:
the timeline's name says so, e.g. ``payload_mass [kg] x100``), and the blueprint makes it
the active one.  What is drawn follows the sweep's layout (``twin.viz.sweep_data``):

* ``line``: per controller the median at each value (``.../median``), and the 5 % and 95 %
  quantiles (``.../p5``, ``.../p95``) when there are repeats;
* ``heatmap``: the first axis on the timeline, one series per value of the second
  (``.../<controller>/<parameter>=<value>``);
* ``distribution``: every finished variant as a point, one timeline per Monte Carlo
  parameter (switch timelines in the time panel to change the x axis).

Failed variants are counted in each series' name and listed in the text view ``/failed``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.viz.streams import COLORS
from twin.viz.sweep_data import (
    Layout,
    cells,
    controllers,
    layout,
    metric_label,
    numeric,
    parameter_label,
    plotted_metrics,
    without,
)

#: Monte Carlo values on a timeline are rounded to this fraction of their range.
RESOLUTION = 1e-3


def _scale(values: Sequence[float], span: float | None = None) -> int:
    """The power of ten that makes grid values whole (or resolves ``span`` to RESOLUTION)."""
    if span is not None:
        return 10 ** max(0, math.ceil(math.log10(1 / (RESOLUTION * span)))) if span > 0 else 1
    for k in range(7):
        if all(abs(v * 10**k - round(v * 10**k)) < 1e-9 for v in values):
            return 10**k
    return 10**6


def _timeline(name: str, levels: Sequence[Any], names: Sequence[str], span: float | None) -> tuple:
    """(timeline name, value -> sequence index) of one parameter."""
    if not numeric(levels):
        return f"{name} (index)", {v: i for i, v in enumerate(levels)}.get
    scale = _scale(levels, span)
    label = parameter_label(name, names) + (f" x{scale}" if scale != 1 else "")
    return label, lambda v: round(v * scale)


def _shade(rgb: tuple[int, int, int], i: int, n: int) -> list[int]:
    """The controller's colour, darker to lighter over ``n`` series."""
    f = 0.55 + 0.9 * i / max(n - 1, 1)
    return [min(255, round(c * f)) for c in rgb]


def write_sweep_recording(
    path: str | Path,
    rows: Sequence[Mapping[str, Any]],
    grid: Mapping[str, Sequence[Any]],
    ranges: Sequence[str],
    ignores: Mapping[str, Sequence[str]] | None = None,
) -> None:
    """Writes the recording of a sweep's summary (see the module docstring).

    Args:
        path: The ``.rrd`` file.
        rows: The sweep's rows (``twin.sweeps.run.read_rows``).
        grid: Grid parameter -> its values.
        ranges: The Monte Carlo parameters.
        ignores: Controller -> the swept ``ctrl.*`` parameters it does not take (said
            in its series' names).
    """
    rec = rr.RecordingStream(application_id="passive_arm_twin", recording_id="sweep")
    lay = layout(grid, ranges)
    names = controllers(rows)
    metrics = plotted_metrics(rows)
    if lay.kind == "distribution":
        timeline, seq = _distribution(rec, rows, metrics, names, lay)
    else:
        timeline, seq = _by_axis(rec, rows, metrics, names, lay, ignores or {})
    failed = [r for r in rows if r["failed"]]
    lines = [f"- variant {r['variant']} {r['controller']}: {r['reason']}" for r in failed]
    rec.log("/failed", rr.TextDocument("\n".join(lines) or "no variant failed"), static=True)
    pad = max(1, round(0.05 * (max(seq) - min(seq))))  # the end points off the view's edges
    x_axis = rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seq=min(seq) - pad),
            end=rrb.TimeRangeBoundary.absolute(seq=max(seq) + pad),
        )
    )
    views = [
        rrb.TimeSeriesView(
            name=f"{metric_label(m)} vs {timeline}", origin=f"/sweep/{m}", axis_x=x_axis
        )
        for m in metrics
    ]
    views.append(
        rrb.TextDocumentView(name=f"failed: {len(failed)} of {len(rows)}", origin="/failed")
    )
    blueprint = rrb.Blueprint(
        rrb.Grid(*views),
        rrb.TimePanel(timeline=timeline, expanded=False),
        collapse_panels=True,
    )
    rec.save(str(path), default_blueprint=blueprint)
    rec.flush()
    rec.disconnect()


def _series(rec: Any, entity: str, name: str, color: list[int], times: dict, ys: Any) -> None:
    """One series: a line through points, at sequence ``times`` (timeline -> (n,) ints)."""
    rec.log(entity, rr.SeriesLines(names=name, colors=[color], widths=1.5), static=True)
    rec.log(entity, rr.SeriesPoints(names=name, colors=[color], marker_sizes=3.0), static=True)
    index = [rr.TimeColumn(t, sequence=np.asarray(s, dtype=np.int64)) for t, s in times.items()]
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=ys))


def _by_axis(
    rec: Any,
    rows: Sequence[Mapping[str, Any]],
    metrics: Sequence[str],
    names: Sequence[str],
    lay: Layout,
    ignores: Mapping[str, Sequence[str]],
) -> tuple[str, list[int]]:
    """Line and heatmap layouts: medians (and quantiles) against the first axis."""
    xa = lay.axes[0]
    xs = lay.levels[xa]
    timeline, index = _timeline(xa, xs, names, None)
    ys = lay.levels[lay.axes[1]] if lay.kind == "heatmap" else (None,)
    for m in metrics:
        for name in [n for n in names if n not in without(rows, m)]:
            by = cells(rows, name, m, lay.axes)
            rgb = COLORS.get(name, (128, 0, 128))
            for j, yv in enumerate(ys):
                key = (lambda xv: (xv,)) if yv is None else (lambda xv, y=yv: (xv, y))
                got = [(xv, by[key(xv)]) for xv in xs if key(xv) in by]
                if not got:
                    continue
                times = {timeline: [index(xv) for xv, _ in got]}
                lost = sum(c.failed for _, c in got)
                tail = f" ({lost} failed)" if lost else ""
                unused = [a for a in lay.axes if a in ignores.get(name, ())]
                tail += f" (takes no {', '.join(unused)})" if unused else ""
                part = "" if yv is None else f"/{lay.axes[1]}={yv}"
                label = name + ("" if yv is None else f" {lay.axes[1]}={yv}")
                color = _shade(rgb, j, len(ys)) if yv is not None else list(rgb)
                med = np.array([c.median for _, c in got])
                _series(rec, f"/sweep/{m}/{name}{part}/median", f"{label} median{tail}", color,
                        times, med)  # fmt: skip
                if yv is None and max(c.values.size for _, c in got) > 1:
                    band = np.array([c.band for _, c in got])
                    for q, col in (("p5", 0), ("p95", 1)):
                        _series(rec, f"/sweep/{m}/{name}/{q}", f"{name} {q}", _shade(rgb, 2, 2),
                                times, band[:, col])  # fmt: skip
    return timeline, [index(xv) for xv in xs]


def _distribution(
    rec: Any,
    rows: Sequence[Mapping[str, Any]],
    metrics: Sequence[str],
    names: Sequence[str],
    lay: Layout,
) -> tuple[str, list[int]]:
    """Distribution layout: every finished variant against each Monte Carlo parameter."""
    params = list(lay.ranges) or ["variant"]
    timelines = {}
    for p in params:
        vals = [float(r[p]) for r in rows]
        span = (max(vals) - min(vals)) if p != "variant" else None
        timelines[p] = _timeline(p, sorted(set(vals)), names, span)
    for m in metrics:
        for name in names:
            ok = [
                r
                for r in rows
                if r["controller"] == name and not r["failed"] and isinstance(r.get(m), int | float)
            ]
            if not ok:
                continue
            lost = sum(r["controller"] == name and r["failed"] for r in rows)
            tail = f" ({lost} failed)" if lost else ""
            ok.sort(key=lambda r: r[params[0]])
            times = {t: [f(r[p]) for r in ok] for p, (t, f) in timelines.items()}
            entity = f"/sweep/{m}/{name}"
            rgb = list(COLORS.get(name, (128, 0, 128)))
            rec.log(entity, rr.SeriesPoints(names=f"{name}{tail}", colors=[rgb], marker_sizes=3.0),
                    static=True)  # fmt: skip
            cols = [rr.TimeColumn(t, sequence=np.asarray(s, np.int64)) for t, s in times.items()]
            rec.send_columns(
                entity, indexes=cols, columns=rr.Scalars.columns(scalars=[r[m] for r in ok])
            )
    first, index = timelines[params[0]]
    return first, [index(float(r[params[0]])) for r in rows]
