"""Robustness sweeps: grid or Monte Carlo over plant, sensor, gain and initial-state values.

Variants run as batches on ``twin.engine`` (both cores, no Python loop over variants
inside a control period).

The unit of work is :func:`run_chunk`, a pure function of (spec, variant range) that
returns result rows; :func:`run_sweep` feeds it consecutive chunks and appends the rows to
CSV and JSON-lines files as each chunk finishes, so memory stays flat in the number of
variants and an interrupted sweep keeps what it finished.  A variant gives exactly the
metrics of the same run made alone with ``twin run`` (same engine, B = 1).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.engine import run_batch, variant_result
from twin.scenarios import (
    GAINS,
    SCENARIOS,
    get_scenario,
    make_controller,
    nominal_params,
    plant_config,
    scenario_metrics,
)

#: Sweepable parameters: name -> (group, lower bound, upper bound or None, meaning).
PARAMETERS: dict[str, tuple[str, float, float | None, str]] = {
    "payload_mass": ("plant", 0.0, None, "payload at the payload body [kg]"),
    "payload_distance": ("plant", 0.0, None, "elbow to payload along link 2 [m]"),
    "uncertainty_f": ("plant", 0.0, None, "Sec IV amplitude on f (needs the uncertainty on)"),
    "uncertainty_b": ("plant", 0.0, 0.999, "Sec IV amplitude on b"),
    "friction_viscous": ("plant", 0.0, None, "shoulder viscous friction [N m s/rad]"),
    "friction_coulomb": ("plant", 0.0, None, "shoulder Coulomb friction [N m]"),
    "tach_noise_std": ("plant", 0.0, None, "tachometer noise [rad/s rms]"),
    "tach_resolution": ("plant", 1e-9, None, "tachometer A/D resolution [rad/s]"),
    "velocity_filter_hz": ("plant", 0.1, 1449.0, "passive-velocity filter cut-off [Hz]"),
    "brake_engage_latency": ("plant", 0.0, None, "brake engage latency [s]"),
    "lam": ("gain", 1e-9, None, "SMC lambda [1/s]"),
    "phi": ("gain", 1e-9, None, "SMC boundary layer Phi [rad/s]"),
    "eta": ("gain", 1e-9, None, "SMC reaching rate eta [rad/s^2]"),
    "upsilon_f": ("gain", 0.0, None, "SMC bound on f's uncertainty"),
    "upsilon_b": ("gain", 0.0, 0.999, "SMC bound on b's uncertainty"),
    "kp": ("gain", 0.0, None, "CTC / PD position gain [1/s^2]"),
    "kd": ("gain", 0.0, None, "CTC / PD rate gain [1/s]"),
    "z0": ("state", -math.pi, math.pi, "initial shoulder angle [rad]"),
    "q0": ("state", -math.pi, math.pi, "initial elbow angle [rad]"),
    "zd0": ("state", -50.0, 50.0, "initial shoulder rate [rad/s]"),
    "qd0": ("state", -50.0, 50.0, "initial elbow rate [rad/s]"),
    "seed": ("seed", 0.0, None, "seed of the variant's generator"),
}
#: Metrics summarized (mean, median, p95, max) when present.
SUMMARY_METRICS = (
    "rms_error_deg",
    "max_error_deg",
    "final_error_deg",
    "rms_torque_nm",
    "max_torque_nm",
    "reach_time_s",
    "error_change_deg",
    "time_s",
)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        scenario: Scenario name.
        controllers: Controllers, each run on every variant.
        grid: Parameter -> values; the variants are their cartesian product.
        samples: Monte Carlo variants drawn uniformly from ``ranges`` (0: grid only).
        ranges: Parameter -> (low, high) for Monte Carlo.
        seed: Seed of the Monte Carlo draw and base of the variants' seeds.
        duration: Simulated time per run [s] (None: the scenario's).
        ideal: Override the scenario's ideal switch (None: keep).
        chunk: Variants per batch.
    """

    scenario: str
    controllers: tuple[str, ...] = ()
    grid: Mapping[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    samples: int = 0
    ranges: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    seed: int = 0
    duration: float | None = None
    ideal: bool | None = None
    chunk: int = 64

    def __post_init__(self) -> None:
        scenario = get_scenario(self.scenario)
        for c in self.controllers:
            if c not in scenario.allowed:
                raise ValueError(
                    f"controller {c!r} does not apply to scenario {self.scenario!r}"
                    f"; allowed: {', '.join(scenario.allowed)}"
                )
        for name, value in (("samples", self.samples), ("chunk", self.chunk), ("seed", self.seed)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"sweep {name} must be a non-negative integer, got {value!r}")
        if self.chunk < 1:
            raise ValueError(f"sweep chunk must be >= 1, got {self.chunk!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"sweep duration must be finite and > 0 s, got {self.duration!r}")
        for name, values in self.grid.items():
            _check_name(name)
            if len(values) == 0:
                raise ValueError(f"grid parameter {name!r} has no values")
            for v in values:
                _check_value(name, v)
        for name, bounds in self.ranges.items():
            _check_name(name)
            if len(bounds) != 2 or not bounds[0] <= bounds[1]:
                raise ValueError(
                    f"range of {name!r} must be [low, high] with low <= high, got {list(bounds)!r}"
                )
            for v in bounds:
                _check_value(name, v)
        if self.ranges and not self.samples:
            raise ValueError("Monte Carlo ranges need samples > 0")
        if not self.grid and not self.samples:
            raise ValueError("empty sweep: give grid values or Monte Carlo samples")
        gains = {n for n in (*self.grid, *self.ranges) if PARAMETERS[n][0] == "gain"}
        usable = {g for c in self.names for g in GAINS[c]}
        for g in sorted(gains - usable):  # a gain applies to the controllers that have it
            raise ValueError(
                f"gain {g!r} applies to none of the controllers "
                f"{', '.join(self.names)}; their gains: {', '.join(sorted(usable))}"
            )

    @property
    def names(self) -> tuple[str, ...]:
        """The controllers run (the scenario's default set if none were given)."""
        return self.controllers or SCENARIOS[self.scenario].controllers


def _check_name(name: str) -> None:
    if name not in PARAMETERS:
        raise ValueError(f"unknown sweep parameter {name!r}; allowed: {', '.join(PARAMETERS)}")


def _check_value(name: str, value: Any) -> None:
    _, low, high, _ = PARAMETERS[name]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"sweep parameter {name} must be a finite number, got {value!r}")
    if value < low or (high is not None and value > high):
        bound = f">= {low:g}" if high is None else f"in [{low:g}, {high:g}]"
        raise ValueError(f"sweep parameter {name} must be {bound}, got {value!r}")


def variants(spec: SweepSpec) -> list[dict[str, float]]:
    """The variants in a fixed order: the grid's product, then the Monte Carlo draws."""
    names = list(spec.grid)
    out = (
        [
            dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(spec.grid[n] for n in names))
        ]
        if names
        else []
    )
    if spec.samples:
        rng = np.random.default_rng(spec.seed)
        draws = {n: rng.uniform(lo, hi, spec.samples) for n, (lo, hi) in spec.ranges.items()}
        base = out or [{}]
        out = [
            {**b, **{n: float(d[i]) for n, d in draws.items()}}
            for i in range(spec.samples)
            for b in base
        ]
    return out


def load_spec(path: Path) -> SweepSpec:
    """Reads a sweep TOML file (see docs/sweeps.md).

    Raises:
        ValueError: The file does not parse, or names an unknown key or parameter.
    """
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"sweep file {str(path)!r} does not parse: {exc}") from None
    known = {"scenario", "controllers", "grid", "monte_carlo", "duration", "ideal", "chunk", "seed"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(
            f"unknown key {unknown[0]!r} in {str(path)!r}; allowed: {', '.join(sorted(known))}"
        )
    if "scenario" not in data:
        raise ValueError(f"sweep file {str(path)!r} has no 'scenario'")
    mc = data.get("monte_carlo", {})
    return SweepSpec(
        scenario=data["scenario"],
        controllers=tuple(data.get("controllers", ())),
        grid={
            k: tuple(v) if isinstance(v, list) else (v,) for k, v in data.get("grid", {}).items()
        },
        samples=mc.get("samples", 0),
        ranges={k: tuple(v) for k, v in mc.get("ranges", {}).items()},
        seed=data.get("seed", mc.get("seed", 0)),
        duration=data.get("duration"),
        ideal=data.get("ideal"),
        chunk=data.get("chunk", 64),
    )


def run_chunk(spec: SweepSpec, start: int, stop: int) -> list[dict[str, Any]]:
    """Runs variants ``start:stop`` of ``spec`` for every controller: one row each.

    A pure function of its arguments (the unit of work of a distributed sweep).  Each row
    has ``variant``, ``controller``, the parameters, ``failed`` / ``reason`` and the
    metrics of ``twin run``.
    """
    scenario = get_scenario(spec.scenario)
    todo = variants(spec)[start:stop]
    if not todo:
        return []
    params = nominal_params()
    duration = scenario.duration if spec.duration is None else spec.duration
    base = plant_config(scenario, ideal=spec.ideal)
    configs, states, seeds = [], [], []
    for i, v in enumerate(todo, start):
        plant = {k: x for k, x in v.items() if PARAMETERS[k][0] == "plant"}
        configs.append(base.replace(**plant))
        states.append([v.get("z0", 0.0), v.get("q0", 0.0), v.get("zd0", 0.0), v.get("qd0", 0.0)])
        seeds.append(int(v["seed"]) if "seed" in v else spec.seed + i)
    paired = scenario.payload  # each payload variant runs with its nominal twin
    if paired:
        configs = configs + [c.replace(payload_mass=0.0) for c in configs]
        states, seeds = states + states, seeds + seeds
    rows = []
    for name in spec.names:
        gains = {
            k: np.array([v.get(k, np.nan) for v in todo])
            for k in GAINS[name]
            if any(k in v for v in todo)
        }
        gains = {k: np.tile(g, 2) if paired else g for k, g in gains.items()}
        ctrl = make_controller(scenario, name, params, **gains)
        batch = run_batch(
            controller=ctrl,
            configs=configs,
            duration=duration,
            initial_states=np.array(states),
            brake_engaged=np.full(len(configs), scenario.kind == "position" and name == "pd"),
            seeds=seeds,
            channels=("q", "z", "u_applied", "brake", "dac_saturated", "tach_saturated"),
        )
        for j, v in enumerate(todo):
            row: dict[str, Any] = {"variant": start + j, "controller": name, **v}
            fail = batch.failures[j] or (batch.failures[j + len(todo)] if paired else None)
            row["failed"], row["reason"] = fail is not None, fail.reason if fail else ""
            if fail is None:
                nominal = variant_result(batch, j + len(todo)) if paired else None
                row.update(scenario_metrics(scenario, name, variant_result(batch, j), nominal))
            rows.append(row)
    return rows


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
    if "active_range_deg" in flat:
        flat["active_min_deg"], flat["active_max_deg"] = flat.pop("active_range_deg")
    return flat


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of a ``variants.jsonl`` file, keeping parameters, status and summary metrics."""
    keep = {"variant", "controller", "failed", "reason", *SUMMARY_METRICS, *PARAMETERS}
    with path.open() as fh:
        return [{k: v for k, v in json.loads(line).items() if k in keep} for line in fh if line]


def run_sweep(
    spec: SweepSpec, out: Path, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Runs the whole sweep chunk by chunk and returns its summary (also summary.csv).

    Rows are appended to ``variants.jsonl`` and ``variants.csv`` after every chunk (memory
    holds one chunk; an interrupted sweep keeps the chunks it finished); at the end the
    rows are read back for ``summary.json`` and the recording ``summary.rrd``.
    """
    from twin.output import write_json
    from twin.viz import write_sweep_recording

    out.mkdir(parents=True, exist_ok=True)
    total = len(variants(spec))
    jsonl, csv_path = out / "variants.jsonl", out / "variants.csv"
    jsonl.write_text("")
    writer, failed = None, 0
    with csv_path.open("w", newline="") as fh:
        for start in range(0, total, spec.chunk):
            chunk = run_chunk(spec, start, min(start + spec.chunk, total))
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
            if progress:
                done = min(start + spec.chunk, total)
                progress(
                    f"sweep {spec.scenario}: {done}/{total} variants x "
                    f"{len(spec.names)} controllers ({100 * done // total}%), "
                    f"{failed} failed"
                )
    rows = read_rows(jsonl)
    summary = {"scenario": spec.scenario, "variants": total, **summarize(rows)}
    write_json(out / "summary.json", summary)
    with (out / "summary.csv").open("w", newline="") as fh:
        table = csv.writer(fh)
        table.writerow(["controller", "metric", "mean", "median", "p95", "max", "n"])
        for name, block in summary["controllers"].items():
            for metric, st in block["metrics"].items():
                table.writerow(
                    [name, metric, st["mean"], st["median"], st["p95"], st["max"], st["n"]]
                )
    write_sweep_recording(
        out / "summary.rrd", rows, list(dict.fromkeys([*spec.grid, *spec.ranges]))
    )
    return summary
