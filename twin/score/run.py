"""Running the battery: every criterion's levels, parts and repeats as batched sweep variants.

Each run of the scorecard is one sweep variant (``twin.sweeps.run.run_group``: the batched
engine, the nominal controller, the scenario's metrics), so it equals ``twin run SCENARIO
--controller C --set NAME=VALUE ...`` with the same values, bit for bit.  Runs of all
criteria are batched together ``chunk`` at a time.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from twin.plant.arm import Arm, arm_record
from twin.scenarios.controllers import check_unique, parse_controller
from twin.scenarios.registry import get_scenario
from twin.scenarios.runs import check_controllers, values_for
from twin.score.battery import (
    QUICK_REPEATS,
    TOLERANCE_DEG,
    Criterion,
    arm_criteria,
    success_rule,
    wilson,
)
from twin.sweeps.run import run_group
from twin.sweeps.spec import SweepSpec

SCORED = ("tracking", "step", "position")  # the scenarios a scorecard judges
SCORE_CONTROLLERS = ("smc", "ctc", "pd")  # compared by default
CHUNK = 64  # runs per batch (a sweep's default)


@dataclasses.dataclass(frozen=True)
class Job:
    """One run of the battery: which criterion, part, level and repeat, and its values."""

    criterion: str
    part: str
    level: float
    repeat: int
    values: dict[str, Any]


def criteria_for(kind: str, arm: Arm | None = None) -> list[Criterion]:
    """The criteria that apply to a scenario kind on ``arm`` (default: the paper's)."""
    return [c for c in arm_criteria(arm) if kind in c.kinds]


def jobs(
    kind: str,
    *,
    quick: bool,
    seed: int,
    plant: Mapping[str, Any] | None = None,
    arm: Arm | None = None,
    values: Mapping[str, Any] | None = None,
) -> list[Job]:
    """Every run of the battery for a scenario kind, in a fixed order.

    Args:
        kind: The scenario kind.
        quick: The quick levels and repeats.
        seed: Base seed (repeat r runs with seed + r).
        plant: Plant values under every job's (a plant file's): a criterion's own values
            override them (the payload criterion sets ``payload_mass``).
        arm: The arm (default: the paper's; :func:`twin.score.battery.arm_criteria`).
        values: Parameter values under every job's, over ``plant``'s (``--set``: any
            name of ``twin run --set``, ``ctrl.NAME`` included): a criterion's own values
            override them too.
    """
    base = {**(plant or {}), **(values or {})}
    out = []
    for c in criteria_for(kind, arm):
        repeats = QUICK_REPEATS if quick else c.repeats
        for level in c.quick if quick else c.levels:
            for part, values in c.values(level).items():
                for r in range(repeats):
                    v = {**base, **values, "seed": seed + r}
                    out.append(Job(c.name, part, level, r, v))
    return out


def check_battery(
    controllers: Sequence[str],
    scenario: str,
    tolerance: float = TOLERANCE_DEG,
    values: Mapping[str, Any] | None = None,
    arm: Arm | None = None,
) -> list[Any]:
    """The controllers' specs, after checking the scenario, the tolerance, the names and values.

    ``values`` (``--set``) are judged as ``twin run --set`` judges them, each controller
    built with its ``ctrl.*`` keywords once (on ``arm``, default the paper's); ``seed`` is
    refused (the repeats' seeds are the battery's).

    Raises:
        ValueError: A scenario the card does not judge, a bad tolerance, an unknown or
            inapplicable controller, one given twice, a bad value or a ``ctrl.*`` keyword
            no controller takes (one line each).
    """
    if scenario not in SCORED:
        raise ValueError(f"twin score judges {', '.join(SCORED)}, not {scenario!r}")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a finite angle > 0 deg, got {tolerance!r}")
    kind = get_scenario(scenario).kind
    specs = [parse_controller(c) for c in controllers]
    check_unique(specs)
    for spec in specs:
        spec.factory(kind)  # a built-in that does not apply: refused here
    if values:
        if "seed" in values:
            raise ValueError(
                "--set seed: the scorecard's seeds are --seed's (repeat r runs seed + r): "
                "give --seed"
            )
        check_controllers([s.for_arm(arm) for s in specs], get_scenario(scenario), values)
    return specs


def run_battery(
    controllers: Sequence[str],
    scenario: str = "tracking",
    *,
    quick: bool = False,
    seed: int = 0,
    tolerance: float = TOLERANCE_DEG,
    progress: Callable[[float, float, str], None] | None = None,
    plant: Mapping[str, Any] | None = None,
    plant_path: str | None = None,
    arm: str = "paper",
    values: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Runs the battery for each controller SPEC; returns the scorecard and the rows.

    Args:
        controllers: Controller SPECs (built-in, ``module:Class``, ``file.py:Class``).
        scenario: ``tracking``, ``step`` or ``position``.
        quick: Fewer levels and repeats (same criteria).
        seed: Base seed; repeat r of a level runs with seed + r.
        tolerance: Success tolerance [deg] of tracking and step.
        progress: Called as ``progress(done, total, note)`` [runs] during every batch
            (``twin.scenarios.runs.Progress``; the note names the controller).
        plant: Plant values (a plant file's) under every run's (:func:`jobs`); the card
            then has ``plant_file``: ``{"path": plant_path, "values": plant}``.
        plant_path: The plant file's path, for the card.
        arm: The arm (a shipped arm's name or a description's path); the card records it.
        values: Parameter values (``--set``, ``ctrl.*`` included) under every run's, over
            ``plant``'s (:func:`jobs`); the card then has them under ``base``.

    Raises:
        ValueError: Unknown scenario or controller, one that does not apply, or bad
            ``values`` (:func:`check_battery`).
    """
    sweep = SweepSpec(
        scenario=scenario, controllers=tuple(controllers), grid={"seed": (seed,)}, arm=arm
    )
    specs = check_battery(controllers, scenario, tolerance, values, sweep.description)
    sc = get_scenario(scenario)
    names = [s.name for s in specs]
    todo = jobs(sc.kind, quick=quick, seed=seed, plant=plant, arm=sweep.description, values=values)
    rule = success_rule(sc.kind, tolerance, sweep.description)
    rows: list[dict[str, Any]] = []
    total, done = len(todo) * len(specs), 0
    for cspec in specs:
        for start in range(0, len(todo), CHUNK):
            part = todo[start : start + CHUNK]
            index = list(range(start, start + len(part)))
            tick = None
            if progress is not None:
                note, base, size = cspec.name, done, len(part)
                tick = lambda t, n, b=base, m=size, c=note: progress(b + m * t / n, total, c)  # noqa: E731
            mine = [values_for(cspec, sc, j.values) for j in part]  # its own ctrl.* only
            out = run_group(sweep, sc, cspec, mine, index, tick)
            for i, j in zip(index, part, strict=True):
                rows.append(_row(i, cspec.name, j, out[i], rule.judge(out[i])))
            done += len(part)
            if progress is not None:
                progress(done, total, cspec.name)
    card = scorecard(rows, names, scenario, rule.text, rule, quick=quick, arm=sweep.description)
    card["arm"] = arm_record(sweep.description)
    if plant:
        card["plant_file"] = {"path": plant_path, "values": dict(plant)}
    if values:
        card["base"] = dict(values)
    return card, rows


def _row(i: int, name: str, job: Job, result: dict[str, Any], ok: bool) -> dict[str, Any]:
    return {
        "variant": i,
        "controller": name,
        "criterion": job.criterion,
        "part": job.part,
        "level": job.level,
        "repeat": job.repeat,
        **job.values,
        **result,
        "success": ok,  # the scenario's rule (position: its two-step success and no stop hit)
    }


def scorecard(
    rows: Sequence[dict[str, Any]],
    controllers: Sequence[str],
    scenario: str,
    text: str,
    rule: Any,
    *,
    quick: bool,
    arm: Arm | None = None,
) -> dict[str, Any]:
    """The scorecard (the JSON contract of ``twin score``) from the result rows.

    Per controller and criterion: score = successes / runs, its 95 % Wilson interval, the
    levels and per level the metric (median over repeats; for the model criterion the
    worst part, each part also under ``parts``).  Overall = mean of the criteria's scores.
    """
    kind = get_scenario(scenario).kind
    out: dict[str, Any] = {
        "scenario": scenario,
        "success": text,
        "metric": rule.metric,
        "threshold": rule.threshold,
        "quick": quick,
        "controllers": {},
    }
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name]
        crit = {
            c.name: _criterion(c, [r for r in mine if r["criterion"] == c.name], rule)
            for c in criteria_for(kind, arm)
        }
        overall = float(np.mean([v["score"] for v in crit.values()]))
        out["controllers"][name] = {"overall": overall, "criteria": crit}
    return out


def _criterion(c: Criterion, rows: list[dict[str, Any]], rule: Any) -> dict[str, Any]:
    wins = sum(bool(r["success"]) for r in rows)
    levels = sorted({r["level"] for r in rows})
    parts = list(dict.fromkeys(r["part"] for r in rows))

    def curve(part_rows: list[dict[str, Any]]) -> list[float | None]:
        values = []
        for lv in levels:
            vals = [rule.value(r) for r in part_rows if r["level"] == lv]
            med = float(np.median(vals)) if vals else math.nan
            values.append(med)
        return values

    per_part = {p: curve([r for r in rows if r["part"] == p]) for p in parts}
    stacked = np.array(list(per_part.values()), dtype=float)
    # the worst part per level (NaN = a failed run: worst of all)
    worst = np.where(np.isnan(stacked).any(axis=0), np.nan, np.nanmax(stacked, axis=0))
    block: dict[str, Any] = {
        "title": c.title,
        "unit": c.unit,
        "score": wins / len(rows) if rows else 0.0,
        "ci": list(wilson(wins, len(rows))),
        "runs": len(rows),
        "successes": wins,
        "levels": levels,
        "metric": [None if not math.isfinite(v) else float(v) for v in worst],
        "success_by_level": [
            float(np.mean([bool(r["success"]) for r in rows if r["level"] == lv])) for lv in levels
        ],
    }
    if len(parts) > 1:
        block["parts"] = {
            p: {
                "score": float(np.mean([bool(r["success"]) for r in rows if r["part"] == p])),
                "metric": [None if not math.isfinite(v) else v for v in per_part[p]],
            }
            for p in parts
        }
    return block
