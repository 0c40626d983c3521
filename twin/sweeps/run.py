"""Robustness sweeps: grid or Monte Carlo over plant, sensor, gain and initial-state values.

Variants run as batches on ``twin.sim.engine`` (both cores, no Python loop over variants
inside a control period).

The unit of work is :func:`run_chunk`, a pure function of (spec, variant range) that
returns result rows; :func:`run_sweep` feeds it consecutive chunks and appends the rows to
CSV and JSON-lines files as each chunk finishes, so memory stays flat in the number of
variants and an interrupted sweep keeps what it finished.  A variant gives exactly the
metrics of the same run made alone with ``twin run`` (same engine, B = 1).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.scenarios.controllers import ControllerSpec, parse_controller
from twin.scenarios.parameters import PARAMETERS, is_ctrl, setup, stack
from twin.scenarios.registry import Scenario, get_scenario
from twin.scenarios.runs import Progress, scenario_metrics, values_for
from twin.sim.contract import bind
from twin.sim.engine import run_batch, variant_result
from twin.sweeps.engines import Engine, LocalEngine
from twin.sweeps.spec import SUMMARY_METRICS, SweepSpec, variants


def run_chunk(
    spec: SweepSpec, start: int, stop: int, progress: Callable[[float], None] | None = None
) -> list[dict[str, Any]]:
    """Runs variants ``start:stop`` of ``spec`` for every controller: one row each.

    A pure function of its arguments (the unit of work of a distributed sweep).  Each row
    has ``variant``, ``controller``, the parameters, ``failed`` / ``reason`` and the
    metrics of ``twin run``.

    Args:
        spec: The sweep.
        start: First variant index.
        stop: One past the last variant index.
        progress: Called with the fraction (0 to 1) of the chunk's simulated time run so
            far, once per simulated second of each batch and after each batch; it only
            observes.
    """
    scenario = get_scenario(spec.scenario)
    todo = variants(spec)[start:stop]
    if not todo:
        return []
    rows = []
    for ci, text in enumerate(spec.names):
        cspec = parse_controller(text)
        mine = [values_for(cspec, scenario, v) for v in todo]
        ctrl = [{k: x for k, x in v.items() if is_ctrl(k)} for v in mine]
        if cspec.batched(scenario.kind):
            groups = [list(range(len(todo)))]
        else:  # one batch per distinct set of constructor values
            keyed: dict[str, list[int]] = {}
            for j, c in enumerate(ctrl):
                keyed.setdefault(repr(sorted(c.items())), []).append(j)
            groups = list(keyed.values())
        done: dict[int, dict[str, Any]] = {}
        share = len(spec.names) * len(groups)  # of the chunk: one batch's part
        for g, group in enumerate(groups):
            first = (ci * len(groups) + g) / share
            tick = None
            if progress is not None:
                tick = lambda t, n, a=first, s=share: progress(a + t / n / s)  # noqa: E731
            done.update(
                run_group(
                    spec,
                    scenario,
                    cspec,
                    [mine[j] for j in group],
                    [start + j for j in group],
                    tick,
                )
            )
            if progress is not None:
                progress(first + 1 / share)
        for j, v in enumerate(todo):
            rows.append({"variant": start + j, "controller": cspec.name, **v, **done[start + j]})
    return rows


def run_group(
    spec: SweepSpec,
    scenario: Scenario,
    cspec: ControllerSpec,
    values: list[dict[str, Any]],
    index: list[int],
    progress: Callable[[float, float], None] | None = None,
) -> dict[int, dict[str, Any]]:
    """One batch: variants with their parameter values -> {index: failed/reason/metrics}.

    ``progress(simulated, total)`` [s] is the engine's, once per simulated second.
    """
    base = scenario.plant_config(ideal=spec.ideal)
    runs = [
        setup(base, v, spec.seed + i, spec.faults, scenario.initial_state)
        for v, i in zip(values, index, strict=True)
    ]
    paired = scenario.payload  # each payload variant runs with its nominal twin
    configs = [r.config for r in runs]
    states = np.array([r.initial_state for r in runs])
    seeds = [r.seed for r in runs]
    faults = [r.faults for r in runs]
    if paired:
        configs = configs + [c.replace(payload_mass=0.0) for c in configs]
        states, seeds = np.concatenate([states, states]), seeds + seeds
        faults = faults + faults
    keys = runs[0].ctrl.keys()
    kwargs = {k: stack([r.ctrl[k] for r in runs] * (2 if paired else 1)) for k in keys}
    controller = cspec.build(scenario.kind, kwargs)
    locked = bind(controller).elbow_locked_at_start
    targets = scenario.targets()
    goal = scenario.goal(states[:, 1], *targets, elbow_locked=locked)
    batch = run_batch(
        controller=controller,
        configs=configs,
        duration=scenario.duration if spec.duration is None else spec.duration,
        initial_states=states,
        brake_engaged=np.zeros(len(configs), dtype=bool),
        brake_schedule=scenario.brake_schedule,
        seeds=seeds,
        goal=goal,
        channels=METRIC_CHANNELS,
        faults=faults,
        progress=progress,
    )
    q_targets = goal.targets(len(configs))[0]
    out: dict[int, dict[str, Any]] = {}
    n = len(runs)
    for j, i in enumerate(index):
        fail = batch.failures[j] or (batch.failures[j + n] if paired else None)
        row: dict[str, Any] = {"failed": fail is not None, "reason": fail.reason if fail else ""}
        if fail is None:
            nominal = variant_result(batch, j + n) if paired else None
            row.update(
                scenario_metrics(
                    scenario,
                    variant_result(batch, j),
                    nominal,
                    targets=(float(q_targets[j]), targets[1]),
                )
            )
        out[i] = row
    return out


#: The log channels the metrics read (a sweep keeps only these).
METRIC_CHANNELS = (
    "q",
    "qd",
    "z",
    "q_ref",
    "u_applied",
    "brake",
    "brake_slip",
    "brake_torque",
    "dac_saturated",
    "tach_saturated",
)


def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean, median, 95th percentile and max of each metric per controller; failures."""
    out: dict[str, Any] = {"controllers": {}, "failures": []}
    for row in rows:
        if row["failed"]:
            out["failures"].append({k: row[k] for k in ("variant", "controller", "reason")})
    for name in dict.fromkeys(r["controller"] for r in rows):
        ok = [r for r in rows if r["controller"] == name and not r["failed"]]
        stats = {}
        for m in SUMMARY_METRICS:
            vals = np.array([r[m] for r in ok if r.get(m) is not None], dtype=float)
            if vals.size:
                stats[m] = {
                    "mean": float(vals.mean()),
                    "median": float(np.median(vals)),
                    "p95": float(np.percentile(vals, 95)),
                    "max": float(vals.max()),
                    "n": int(vals.size),
                }
        out["controllers"][name] = {
            "variants": sum(r["controller"] == name for r in rows),
            "failed": sum(r["controller"] == name and r["failed"] for r in rows),
            "metrics": stats,
        }
    return out


def _flat(row: Mapping[str, Any]) -> dict[str, Any]:
    flat = dict(row)
    if "shoulder_range_deg" in flat:
        flat["shoulder_min_deg"], flat["shoulder_max_deg"] = flat.pop("shoulder_range_deg")
    if "faults" in flat:  # one cell: the run's faults (their times are in variants.jsonl)
        flat["faults"] = " ".join(f["fault"] for f in flat["faults"])
    return flat


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of a ``variants.jsonl`` file, keeping parameters, status and summary metrics."""
    keep = {"variant", "controller", "failed", "reason", *SUMMARY_METRICS, *PARAMETERS}
    with path.open() as fh:
        return [
            {k: v for k, v in json.loads(line).items() if k in keep or is_ctrl(k)}
            for line in fh
            if line
        ]


def run_sweep(
    spec: SweepSpec,
    out: Path,
    progress: Progress | None = None,
    *,
    pictures: bool = True,
    engine: Engine | None = None,
) -> dict[str, Any]:
    """Runs the whole sweep chunk by chunk and returns its summary (also summary.csv).

    Rows are appended to ``variants.jsonl`` and ``variants.csv`` after every chunk (memory
    holds one chunk; an interrupted sweep keeps the chunks it finished); at the end the
    rows are read back for ``summary.json`` and the PNGs (``twin.viz.sweep_png``).

    Args:
        spec: The sweep.
        out: Output folder (made if missing).
        progress: Called as ``progress(done, total, "N failed")`` in variants (fractions
            inside a chunk), at least once per chunk (``twin.scenarios.runs.Progress``).
        pictures: Draw the PNGs.
        engine: Where the chunks run (default: ``LocalEngine``, this process).

    Returns:
        The summary of ``summary.json``, plus ``pictures``: the PNG files written ([] when
        not asked for), or None when matplotlib is not installed (the ``[report]`` extra).
    """
    from twin.cli.output import write_json

    out.mkdir(parents=True, exist_ok=True)
    total = len(variants(spec))
    jsonl, csv_path = out / "variants.jsonl", out / "variants.csv"
    jsonl.write_text("")
    writer, failed = None, 0
    engine = engine or LocalEngine()
    chunks = [(a, min(a + spec.chunk, total)) for a in range(0, total, spec.chunk)]
    size = dict(chunks)
    tick = None
    if progress is not None:
        progress(0, total, "0 failed")
        tick = lambda a, f: progress(a + f * (size[a] - a), total, f"{failed} failed")  # noqa: E731
    with csv_path.open("w", newline="") as fh:
        for start, chunk in engine.map(spec, chunks, tick):
            stop = size[start]
            with jsonl.open("a") as jf:
                for row in chunk:
                    jf.write(json.dumps(row, allow_nan=False) + "\n")
            flat = [_flat(r) for r in chunk]
            if writer is None:
                fields = list(dict.fromkeys(k for r in flat for k in r))
                writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
                writer.writeheader()
            writer.writerows(flat)
            fh.flush()
            failed += sum(r["failed"] for r in chunk)
            if progress is not None:
                progress(stop, total, f"{failed} failed")
    rows = read_rows(jsonl)
    summary = {"scenario": spec.scenario, "variants": total, **summarize(rows)}
    write_json(out / "summary.json", summary)
    _write_summary_csv(out / "summary.csv", summary)
    return {**summary, "pictures": _write_pictures(spec, out, rows) if pictures else []}


def _write_summary_csv(path: Path, summary: Mapping[str, Any]) -> None:
    """One row per (controller, metric): mean, median, p95, max, n."""
    with path.open("w", newline="") as fh:
        table = csv.writer(fh)
        table.writerow(["controller", "metric", "mean", "median", "p95", "max", "n"])
        for name, block in summary["controllers"].items():
            for metric, st in block["metrics"].items():
                table.writerow(
                    [name, metric, st["mean"], st["median"], st["p95"], st["max"], st["n"]]
                )


def _write_pictures(
    spec: SweepSpec, out: Path, rows: Sequence[Mapping[str, Any]]
) -> list[Path] | None:
    """The PNGs (``twin.viz.sweep_png``); None without matplotlib."""
    from twin.viz.sweep_png import NoMatplotlibError, write_sweep_pngs

    kind = get_scenario(spec.scenario).kind
    ignores = {}  # controller -> swept ctrl.* keywords it does not take
    for text in spec.names:
        cspec = parse_controller(text)
        keys = [p for p in (*spec.grid, *spec.ranges) if is_ctrl(p)]
        ignores[cspec.name] = [p for p in keys if not cspec.accepts(kind, p[len("ctrl.") :])]
    try:
        return write_sweep_pngs(
            out,
            rows,
            {k: tuple(v) for k, v in spec.grid.items()},
            list(spec.ranges),
            title=spec.scenario,
            ignores=ignores,
        )
    except NoMatplotlibError:
        return None
