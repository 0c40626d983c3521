"""Writing results: metrics JSON, full logs as .npz, and the printed metrics table."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.scenarios.metrics import HEADLINE
from twin.scenarios.runs import Run
from twin.sim.log import PhysicsError, SimResult


def _clean(value: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, body: dict[str, Any]) -> None:
    """Writes ``body`` as strict JSON (no NaN)."""
    path.write_text(json.dumps(_clean(body), indent=2, allow_nan=False) + "\n")


def log_arrays(prefix: str, result: SimResult) -> dict[str, np.ndarray]:
    """The log's channels and events as npz entries named ``prefix/channel``."""
    out = {f"{prefix}/{k}": v for k, v in result.log.as_dict().items()}
    out[f"{prefix}/event_t"] = np.array([e.t for e in result.events], dtype=float)
    out[f"{prefix}/event_kind"] = np.array([e.kind for e in result.events], dtype=str)
    out[f"{prefix}/event_detail"] = np.array([e.detail for e in result.events], dtype=str)
    return out


def run_arrays(runs: dict[str, Run], failure: PhysicsError | None = None) -> dict[str, np.ndarray]:
    """Npz entries for every run (``smc/q``, ``smc/nominal/q``, ...) and a failed one."""
    arrays: dict[str, np.ndarray] = {}
    for name, run in runs.items():
        arrays.update(log_arrays(name, run.result))
        if run.nominal is not None:
            arrays.update(log_arrays(f"{name}/nominal", run.nominal))
    if failure is not None:
        arrays.update(log_arrays(getattr(failure, "controller", "failed"), failure.result))
    return arrays


def write_rrd(
    path: Path, scenario: str, runs: dict[str, Run], failure: PhysicsError | None = None
) -> None:
    """A Rerun recording of the runs (payload scenario: the nominal runs too)."""
    from twin.scenarios.registry import nominal_params
    from twin.viz.recording import write_recording

    entries: dict[str, tuple[Any, Any]] = {}
    mass = 0.0
    for name, run in runs.items():
        entries[name] = (run.result.log, run.result.events)
        mass = max(mass, run.result.config.payload_mass)
        if run.nominal is not None:
            entries[f"{name}_nominal"] = (run.nominal.log, run.nominal.events)
    if failure is not None and failure.result.log.length:
        name = getattr(failure, "controller", "failed")
        entries[name] = (failure.result.log, failure.result.events)
    write_recording(path, title=scenario, runs=entries, params=nominal_params(), payload_mass=mass)


def write_run(
    scenario: str,
    runs: dict[str, Run],
    json_path: Path | None,
    npz_path: Path | None,
    failure: PhysicsError | None = None,
    rrd_path: Path | None = None,
) -> None:
    """Writes a ``twin run``: ``{"scenario", "results": {CTRL: METRICS}}`` and the logs."""
    if json_path is not None:
        body: dict[str, Any] = {
            "scenario": scenario,
            "results": {c: r.metrics for c, r in runs.items()},
        }
        if failure is not None:
            body["failed"] = {
                "controller": getattr(failure, "controller", None),
                "error": str(failure),
                "t": failure.t,
            }
        write_json(json_path, body)
    if npz_path is not None:
        np.savez_compressed(npz_path, **run_arrays(runs, failure))
    if rrd_path is not None:
        write_rrd(rrd_path, scenario, runs, failure)


def write_reproduce(rep: dict[str, Any], out_dir: Path | None, json_path: Path | None) -> None:
    """Writes the reproduce JSON and, in ``out_dir``, one .npz per scenario + claims.json."""
    if json_path is not None:
        write_json(json_path, rep["json"])
    if out_dir is not None:
        out_dir.mkdir(exist_ok=True)
        for name, runs in rep["runs"].items():
            np.savez_compressed(out_dir / f"{name}.npz", **run_arrays(runs))
            write_rrd(out_dir / f"{name}.rrd", name, runs)
        write_json(out_dir / "reproduce.json", rep["json"])


def format_metrics(scenario: str, runs: dict[str, Run]) -> str:
    """A small table of the headline metrics, one row per controller."""
    keys = [*HEADLINE, "success", "final_passive_error_deg", "final_active_error_deg"]
    present = [k for k in keys if any(k in r.metrics for r in runs.values())]
    lines = [f"scenario {scenario}", "controller  " + "  ".join(f"{k:>14s}" for k in present)]
    for name, run in runs.items():
        cells = []
        for k in present:
            v = run.metrics.get(k)
            cells.append(f"{v:14.4f}" if isinstance(v, float) else f"{v!s:>14s}")
        lines.append(f"{name:10s}  " + "  ".join(cells))
    for name, run in runs.items():
        lo, hi = run.metrics["active_range_deg"]
        lines.append(
            f"{name}: active range {lo:.1f} .. {hi:.1f} deg, saturated samples "
            f"D/A {run.result.dac_saturated}, tachometer {run.result.tach_saturated}, "
            f"limit hits {run.result.limit_hits}"
        )
    return "\n".join(lines)
