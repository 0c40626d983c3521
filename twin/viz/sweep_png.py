"""PNG pictures of a sweep: each headline metric against the swept parameters (matplotlib).

One file per metric, ``sweep_<metric>.png`` (e.g. ``sweep_rms_error_deg.png``), drawn by
the sweep's layout (``twin.viz.sweep_data``): a line per controller with its 5-95 % band
(one grid parameter), a heatmap per controller (two), or a histogram with a scatter per
Monte Carlo parameter (no grid axis).  Failed variants are drawn, never dropped: a cross on
the axis at their parameter value, a grey hatched cell, and a count in the title.

matplotlib is optional (the ``[report]`` extra): without it :func:`write_sweep_pngs`
raises :class:`NoMatplotlibError` and the sweep keeps its data files.  Figures are made
with ``matplotlib.figure.Figure`` and the Agg canvas: no pyplot state, no display.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.fileio import atomic_path, describe
from twin.viz.colors import COLORS
from twin.viz.sweep_data import (
    BAND,
    PLOTTED,
    Cell,
    Layout,
    cells,
    controllers,
    failure_note,
    layout,
    metric_label,
    numeric,
    parameter_label,
    plotted_metrics,
    without,
)

DPI = 120
FAILED_GREY = "0.82"  # a heatmap cell without a value
MAX_LABELLED = 80  # heatmap cells up to which each cell's value is written in it
PALETTE = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: How to get matplotlib, for a checkout or a wheel alike (it is the ``[report]`` extra).
HINT = "pip install 'matplotlib>=3.8' (the [report] extra)"


class NoMatplotlibError(ImportError):
    """matplotlib is not installed (the sweep's PNGs need the ``[report]`` extra)."""


def _figure(width: float, height: float) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise NoMatplotlibError(f"the sweep's PNGs need matplotlib: {HINT}") from exc
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _colors(names: Sequence[str]) -> dict[str, Any]:
    """Controller -> colour: the recordings' colours for built-ins, a palette otherwise."""
    out, spare = {}, iter(PALETTE * (1 + len(names) // len(PALETTE)))
    for name in names:
        rgb = COLORS.get(name)
        out[name] = tuple(x / 255 for x in rgb) if rgb else next(spare)
    return out


def write_sweep_pngs(
    out: Path,
    rows: Sequence[Mapping[str, Any]],
    grid: Mapping[str, Sequence[Any]],
    ranges: Sequence[str],
    *,
    title: str = "",
    ignores: Mapping[str, Sequence[str]] | None = None,
) -> list[Path]:
    """Writes ``sweep_<metric>.png`` into ``out`` for each plotted metric the rows have.

    Args:
        out: The sweep's folder; earlier ``sweep_<metric>.png`` of :data:`PLOTTED` there
            are removed first (a folder holds one sweep's pictures).
        rows: The sweep's rows, see :func:`sweep_figures`.
        grid: Grid parameter -> its values.
        ranges: The Monte Carlo parameters.
        title: What is swept (the scenario's name), first in every title.
        ignores: Controller -> the swept ``ctrl.*`` parameters it does not take.

    Returns:
        The files written, in :data:`PLOTTED` order.

    Each file is written to a temporary name and renamed (:mod:`twin.fileio`).

    Raises:
        NoMatplotlibError: matplotlib is not installed (nothing was written or removed).
        twin.fileio.OutputError: A file cannot be written or removed (one line).
    """
    figures = sweep_figures(rows, grid, ranges, title=title, ignores=ignores)
    for metric in PLOTTED:
        stale = out / f"sweep_{metric}.png"
        try:
            stale.unlink(missing_ok=True)
        except OSError as err:
            raise describe(stale, err, "remove") from None
    paths = []
    for metric, fig in figures.items():
        path = out / f"sweep_{metric}.png"
        with atomic_path(path) as tmp:  # a temporary name: the format is given
            fig.savefig(tmp, format="png")
        paths.append(path)
    return paths


def sweep_figures(
    rows: Sequence[Mapping[str, Any]],
    grid: Mapping[str, Sequence[Any]],
    ranges: Sequence[str],
    *,
    title: str = "",
    ignores: Mapping[str, Sequence[str]] | None = None,
) -> dict[str, Any]:
    """One matplotlib ``Figure`` per plotted metric the rows have (see the module docstring).

    Args:
        rows: The sweep's rows (``twin.sweeps.run.read_rows``): ``controller``,
            ``failed``, the parameters and the metrics.
        grid: Grid parameter -> its values.
        ranges: The Monte Carlo parameters.
        title: What is swept (the scenario's name), first in every title.
        ignores: Controller -> the swept ``ctrl.*`` parameters it does not take (its
            runs differ along them by their seeds only; said under the picture).

    Returns:
        Metric -> its figure, in :data:`PLOTTED` order.

    Raises:
        NoMatplotlibError: matplotlib is not installed.
    """
    _figure(1, 1)  # fails without matplotlib even for rows with no metric
    lay = layout(grid, ranges)
    draw = {"line": _line, "heatmap": _heatmap, "distribution": _distribution}[lay.kind]
    names = controllers(rows)
    colors = _colors(names)
    note = failure_note(rows)
    figures = {}
    for metric in plotted_metrics(rows):
        skip = without(rows, metric)
        what = _What(rows, metric, lay, [n for n in names if n not in skip], skip, colors)
        fig = draw(what)
        head = f"{title}: " if title else ""
        tail = f" vs {' and '.join(lay.axes)}" if lay.axes else ""
        if lay.kind == "distribution" and lay.ranges:
            tail = f", Monte Carlo over {', '.join(lay.ranges)}"
        tail += f" ({note})" if note else ""
        fig.suptitle(f"{head}{metric_label(metric)}{tail}")
        lines = [f"not defined for {', '.join(skip)}"] if skip else []
        for name, params in (ignores or {}).items():
            unused = [p for p in params if p in lay.axes]
            if name in what.names and unused:
                lines.append(f"{name} takes no {', '.join(unused)}: along it only the seeds differ")
        if lines:
            fig.supxlabel("; ".join(lines), fontsize="small")
        figures[metric] = fig
    return figures


@dataclasses.dataclass(frozen=True)
class _What:
    """What one picture draws: one metric of the rows, for the controllers that define it."""

    rows: Sequence[Mapping[str, Any]]
    metric: str
    lay: Layout
    names: list[str]
    skip: list[str]
    colors: Mapping[str, Any]


def _positions(levels: Sequence[Any]) -> np.ndarray:
    """The x of each level: its value (numbers) or its index (categories)."""
    return np.array(levels if numeric(levels) else range(len(levels)), dtype=float)


def _ticks(levels: Sequence[Any]) -> list[str]:
    return [f"{v:g}" if numeric(levels) else str(v) for v in levels]


def _mark_failed(
    ax: Any, x: Sequence[float], counts: Sequence[int], color: Any, *, count: bool = True
) -> None:
    """A cross on the bottom of the axes at each x with failures (and their count)."""
    trans = ax.get_xaxis_transform()  # x in data, y in axes fraction
    for xi, k in zip(x, counts, strict=True):
        if k:
            ax.plot([xi], [0.03], "x", color=color, ms=9, mew=2, transform=trans, clip_on=False)
            if count:
                ax.text(xi, 0.06, f"{k} failed", color=color, ha="center", transform=trans)


def _line(w: _What) -> Any:
    """The median per axis value, its band, and the failures, one line per controller."""
    axis = w.lay.axes[0]
    levels = w.lay.levels[axis]
    x = _positions(levels)
    by = {n: cells(w.rows, n, w.metric, w.lay.axes) for n in w.names}
    repeats = max(c.values.size + c.failed for b in by.values() for c in b.values())
    fig = _figure(7.5, 4.6)
    ax = fig.add_subplot()
    for name, mine in by.items():
        got = [mine.get((v,)) for v in levels]
        med = np.array([c.median if c else np.nan for c in got])
        band = np.array([c.band if c else (np.nan, np.nan) for c in got])
        label = name if repeats == 1 else f"{name} median"
        ax.plot(x, med, "o-", color=w.colors[name], label=label)
        width = band[:, 1] - band[:, 0]
        if np.any(width[np.isfinite(width)] > 0):  # repeats that differ
            ax.fill_between(x, band[:, 0], band[:, 1], color=w.colors[name], alpha=0.2, lw=0)
        _mark_failed(ax, x, [c.failed if c else 0 for c in got], w.colors[name])
    if not numeric(levels):
        ax.set_xticks(x, _ticks(levels), rotation=20, ha="right")
    ax.set_xlabel(parameter_label(axis, w.names))
    ax.set_ylabel(metric_label(w.metric))
    ax.grid(alpha=0.3)
    ax.legend()
    what = "one variant per value"
    if repeats > 1:
        what = f"median of {repeats} variants per value, band {BAND[0]:g}-{BAND[1]:g} %"
    if w.lay.others:
        what += f" (over {', '.join(w.lay.others)})"
    ax.set_title(what, fontsize="medium")
    return fig


def _heatmap(w: _What) -> Any:
    """A panel per controller: the median per (x, y) cell on one shared colour scale."""
    xa, ya = w.lay.axes
    xs, ys = w.lay.levels[xa], w.lay.levels[ya]
    grids = {}
    for name in w.names:
        by = cells(w.rows, name, w.metric, w.lay.axes)
        grids[name] = [[by.get((xv, yv)) for xv in xs] for yv in ys]
    meds = np.array([[[c.median if c else np.nan for c in r] for r in g] for g in grids.values()])
    finite = meds[np.isfinite(meds)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    fig = _figure(1.2 + 4.4 * len(w.names), 4.6)
    axes = fig.subplots(1, len(w.names), squeeze=False)[0]
    for ax, name, med in zip(axes, w.names, meds, strict=True):
        image = ax.imshow(med, origin="lower", cmap="viridis", vmin=low, vmax=high, aspect="auto")
        for j, row in enumerate(grids[name]):
            for i, cell in enumerate(row):
                if cell is not None:
                    _cell(ax, i, j, cell, (low, high), len(xs) * len(ys) <= MAX_LABELLED)
        ax.set_xticks(range(len(xs)), _ticks(xs))
        ax.set_yticks(range(len(ys)), _ticks(ys))
        ax.set_xlabel(parameter_label(xa, w.names))
        ax.set_ylabel(parameter_label(ya, w.names))
        note = failure_note([r for r in w.rows if r["controller"] == name])
        ax.set_title(name + (f" ({note})" if note else ""), fontsize="medium")
    bar = fig.colorbar(image, ax=list(axes), shrink=0.9)
    bar.set_label(metric_label(w.metric))
    if w.lay.others:
        axes[0].text(0, 1.08, f"each cell: median over {', '.join(w.lay.others)}",
                     transform=axes[0].transAxes, fontsize="small")  # fmt: skip
    return fig


def _cell(ax: Any, i: int, j: int, cell: Cell, scale: tuple[float, float], text: bool) -> None:
    """A heatmap cell: its median and failures as text, or a grey box without a value.

    A cell where every variant failed is hatched; one whose runs finished without the
    metric (e.g. ``time_s`` of a position run that did not succeed) is plain grey.
    """
    from matplotlib.patches import Rectangle

    if not cell.values.size:
        hatch = "///" if cell.failed else None
        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, fc=FAILED_GREY, ec="0.4", hatch=hatch))
        if text:
            what = f"{cell.failed} failed" if cell.failed else "no value"
            ax.text(i, j, what, ha="center", va="center", fontsize="small",
                    bbox={"fc": "white", "ec": "none", "pad": 1})  # fmt: skip
        return
    if not text:
        return
    low, high = scale
    label = f"{cell.median:.3g}" + (f"\n{cell.failed} failed" if cell.failed else "")
    dark = high <= low or (cell.median - low) < 0.6 * (high - low)  # viridis: dark below
    ax.text(i, j, label, ha="center", va="center", fontsize="small",
            color="white" if dark else "black")  # fmt: skip


def _distribution(w: _What) -> Any:
    """A histogram (controllers overlaid) and a scatter against each Monte Carlo parameter."""
    ranges = w.lay.ranges
    fig = _figure(4.8 * (1 + len(ranges)), 4.3)
    axes = fig.subplots(1, 1 + len(ranges), squeeze=False)[0]
    done = {n: cells(w.rows, n, w.metric, ())[()] for n in w.names}
    every = np.concatenate([c.values for c in done.values()])
    edges = np.histogram_bin_edges(every, bins=min(30, max(5, every.size // 3)))
    hist = axes[0]
    for name, cell in done.items():
        lost = f", {cell.failed} failed" if cell.failed else ""
        label = f"{name} (n = {cell.values.size}{lost})"
        hist.hist(cell.values, bins=edges, color=w.colors[name], alpha=0.45, label=label)
        if cell.values.size:
            hist.axvline(cell.median, color=w.colors[name], ls="--", lw=1.2)
    hist.set_xlabel(metric_label(w.metric))
    hist.set_ylabel("variants")
    hist.set_title("distribution (dashed: median)", fontsize="medium")
    hist.legend()
    for ax, param in zip(axes[1:], ranges, strict=True):
        for name in w.names:
            mine = [r for r in w.rows if r["controller"] == name]
            ok = [r for r in mine if not r["failed"] and isinstance(r.get(w.metric), int | float)]
            ax.plot([r[param] for r in ok], [r[w.metric] for r in ok], "o", ms=4, alpha=0.75,
                    color=w.colors[name], label=name)  # fmt: skip
            bad = sorted(r[param] for r in mine if r["failed"])
            _mark_failed(ax, bad, [1] * len(bad), w.colors[name], count=False)
        ax.set_xlabel(parameter_label(param, w.names))
        ax.set_ylabel(metric_label(w.metric))
        ax.grid(alpha=0.3)
        ax.legend()
        lost = any(r["failed"] for r in w.rows if r["controller"] in w.names)
        ax.set_title(f"against {param}" + (" (x: failed)" if lost else ""), fontsize="medium")
    return fig
