"""What a sweep's pictures show: the metrics, their units, the axes and the summary per cell.

The data side of ``twin.viz.sweep_png`` (no plotting library is imported here).

A sweep is drawn by its *layout*:

* ``line``: one grid parameter with more than one value (the axis); a line per controller
  of the median over the variants at each value (seeds, Monte Carlo draws: the repeats)
  with their 5-95 % band;
* ``heatmap``: two or more such grid parameters; the first two are the axes, a cell holds
  the median over the variants in it (the other parameters' values and repeats);
* ``distribution``: no such grid parameter (Monte Carlo, or a grid over seeds only): a
  histogram per metric and a scatter against each Monte Carlo parameter.

A grid over ``seed`` counts as repeats, not as an axis, when other parameters vary.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from twin.scenarios.controllers import BUILTINS
from twin.scenarios.metrics import informative
from twin.scenarios.parameters import DELAYS, PARAMETERS, is_ctrl

#: The metrics drawn when a sweep's rows have them (the headline ones of each scenario kind).
PLOTTED = (
    "rms_error_deg",
    "max_error_deg",
    "rms_torque_nm",
    "error_change_deg",
    "reach_time_s",
    "time_s",
    "stop_time_s",
    "slip_angle_deg",
    "peak_brake_torque_nm",
)
#: Units of metric names by suffix.
METRIC_UNITS = {"_deg": "deg", "_nm": "N m", "_s": "s"}
#: Units of the built-in controllers' keywords (twin.controllers.passive: s = e' + lam e,
#: boundary layer phi on s, eta on s', u from q'' = qdd_ref + kd e' + kp e).
CTRL_UNITS = {"lam": "1/s", "phi": "rad/s", "eta": "rad/s²", "kp": "1/s²", "kd": "1/s"}
#: Quantiles of the band around the median line.
BAND = (5.0, 95.0)


def metric_label(metric: str) -> str:
    """``rms_error_deg`` -> ``rms error [deg]``."""
    for suffix, unit in METRIC_UNITS.items():
        if metric.endswith(suffix):
            return f"{metric[: -len(suffix)].replace('_', ' ')} [{unit}]"
    return metric.replace("_", " ")


def parameter_unit(name: str, controllers: Sequence[str] = ()) -> str:
    """The unit of a sweep parameter ('' when it has none or it is not known).

    Plant, state and fault parameters: the ``[unit]`` of their meaning in
    ``twin.scenarios.parameters.PARAMETERS``; delays: samples; ``ctrl.NAME``: the built-in
    laws' unit when every controller of the sweep is built in.
    """
    if name in DELAYS:
        return "samples"
    if is_ctrl(name):
        key = name.partition(".")[2]
        builtin = all(c in BUILTINS for c in controllers)
        return CTRL_UNITS.get(key, "") if builtin else ""
    meaning = PARAMETERS.get(name, ("", 0, None, ""))[3]
    return meaning[meaning.rindex("[") + 1 : -1] if meaning.endswith("]") else ""


def parameter_label(name: str, controllers: Sequence[str] = ()) -> str:
    """``payload_mass [kg]``; the bare name without a unit."""
    unit = parameter_unit(name, controllers)
    return f"{name} [{unit}]" if unit else name


def plotted_metrics(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The metrics of :data:`PLOTTED` that a finished row has an informative number of.

    Informative: ``twin.scenarios.metrics.informative`` (not None; a reach time of 0, a
    run that started in the boundary layer, draws a flat line that says nothing).
    """
    return [
        m
        for m in PLOTTED
        if any(
            not r["failed"] and isinstance(r.get(m), int | float) and informative(m, r[m])
            for r in rows
        )
    ]


@dataclasses.dataclass(frozen=True)
class Layout:
    """How a sweep is drawn (see the module docstring).

    Attributes:
        kind: ``line``, ``heatmap`` or ``distribution``.
        axes: The grid parameters on the axes (1 for a line, 2 for a heatmap, else none).
        levels: Each axis's values in plotting order (numbers ascending, texts as given).
        others: Grid parameters summarized over in each point or cell.
        ranges: The Monte Carlo parameters (scatter axes of a distribution).
    """

    kind: str
    axes: tuple[str, ...]
    levels: Mapping[str, tuple[Any, ...]]
    others: tuple[str, ...]
    ranges: tuple[str, ...]


def layout(grid: Mapping[str, Sequence[Any]], ranges: Sequence[str]) -> Layout:
    """The layout of a sweep from its grid (parameter -> values) and Monte Carlo names."""
    varied = [p for p, v in grid.items() if len(set(map(str, v))) > 1]
    axes = [p for p in varied if p != "seed"][:2]
    others = tuple(p for p in varied if p not in axes)
    levels = {p: _levels(grid[p]) for p in axes}
    kind = {0: "distribution", 1: "line"}.get(len(axes), "heatmap")
    return Layout(kind, tuple(axes), levels, others, tuple(ranges))


def _levels(values: Sequence[Any]) -> tuple[Any, ...]:
    """Distinct values in plotting order: ascending numbers, or texts in the given order."""
    distinct = list(dict.fromkeys(values))
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in distinct):
        return tuple(sorted(distinct))
    return tuple(distinct)


def numeric(levels: Sequence[Any]) -> bool:
    """Whether an axis's levels are numbers (else: categories such as fault texts)."""
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in levels)


@dataclasses.dataclass(frozen=True)
class Cell:
    """The variants of one controller at one point or cell.

    Attributes:
        values: (n,) metric values of the finished variants.
        failed: How many variants there failed.
    """

    values: np.ndarray
    failed: int

    @property
    def median(self) -> float:
        """The median (NaN when no variant finished)."""
        return float(np.median(self.values)) if self.values.size else math.nan

    @property
    def band(self) -> tuple[float, float]:
        """The :data:`BAND` quantiles (NaN when no variant finished)."""
        if not self.values.size:
            return math.nan, math.nan
        low, high = np.percentile(self.values, BAND)
        return float(low), float(high)


def cells(
    rows: Sequence[Mapping[str, Any]], controller: str, metric: str, axes: Sequence[str]
) -> dict[tuple[Any, ...], Cell]:
    """One controller's rows grouped by their axis values: (values) -> :class:`Cell`."""
    groups: dict[tuple[Any, ...], tuple[list[float], list[bool]]] = {}
    for r in rows:
        if r["controller"] != controller:
            continue
        vals, fails = groups.setdefault(tuple(r.get(a) for a in axes), ([], []))
        fails.append(bool(r["failed"]))
        if not r["failed"] and isinstance(r.get(metric), int | float):
            vals.append(float(r[metric]))
    return {k: Cell(np.array(v, dtype=float), sum(f)) for k, (v, f) in groups.items()}


def controllers(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The controllers of the rows in their order."""
    return list(dict.fromkeys(r["controller"] for r in rows))


def without(rows: Sequence[Mapping[str, Any]], metric: str) -> list[str]:
    """Controllers whose finished runs do not define ``metric`` (e.g. ctc's reach time)."""
    return [
        c
        for c in controllers(rows)
        if not any(
            r["controller"] == c and not r["failed"] and isinstance(r.get(metric), int | float)
            for r in rows
        )
        and not all(r["failed"] for r in rows if r["controller"] == c)
    ]


def failure_note(rows: Sequence[Mapping[str, Any]]) -> str:
    """``2 of 18 runs failed`` ('' when none did)."""
    failed = sum(bool(r["failed"]) for r in rows)
    return f"{failed} of {len(rows)} runs failed" if failed else ""
