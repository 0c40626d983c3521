"""Writing results: metrics JSON, full logs as .npz, and the printed metrics table.

Every file goes through :mod:`twin.fileio`: written to a temporary name in its folder,
flushed to disk and renamed into place, so a failed write (full disk, ...) leaves the
previous file or none, and raises :class:`twin.fileio.OutputError` (one line).  The files
of one command are written smallest first (JSON, then the logs, then the recordings), and
the first failure stops: the files written before it are complete and stay.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.fileio import FOLDER_MARKERS, atomic_path, write_json
from twin.plant.config import RATED_TORQUE
from twin.scenarios.metrics import HEADLINE, informative
from twin.scenarios.reproduce import Reproduction
from twin.scenarios.runs import ScenarioRuns
from twin.sim.log import SimResult


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Writes ``arrays`` as a compressed .npz, atomically (all of them or no file).

    numpy writes to an open file object, so the name is used as given (``np.savez`` given
    a name appends ``.npz`` to one without it).

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
        fh.flush()


def log_arrays(prefix: str, result: SimResult) -> dict[str, np.ndarray]:
    """The log's channels and events as npz entries named ``prefix/channel``."""
    out = {f"{prefix}/{k}": v for k, v in result.log.as_dict().items()}
    out[f"{prefix}/event_t"] = np.array([e.t for e in result.events], dtype=float)
    out[f"{prefix}/event_kind"] = np.array([e.kind for e in result.events], dtype=str)
    out[f"{prefix}/event_detail"] = np.array([e.detail for e in result.events], dtype=str)
    return out


def run_arrays(done: ScenarioRuns) -> dict[str, np.ndarray]:
    """Npz entries for every run (``smc/q``, ``smc/nominal/q``, ...) and a failed one."""
    arrays: dict[str, np.ndarray] = {}
    for name, run in done.runs.items():
        arrays.update(log_arrays(name, run.result))
        if run.nominal is not None:
            arrays.update(log_arrays(f"{name}/nominal", run.nominal))
    if done.failure is not None:
        arrays.update(log_arrays(done.failure.controller, done.failure.error.result))
    return arrays


def write_rrd(path: Path, done: ScenarioRuns, tab: str | None = None) -> None:
    """A Rerun recording of the runs (payload scenario: the nominal runs too), atomically.

    ``tab``: the tab the viewer opens on (its name; the first by default).

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
        ValueError: ``tab`` is not one of the recording's tabs.
    """
    from twin.plant.arm import two_link
    from twin.plant.nominal import NOMINAL
    from twin.viz.recording import write_recording

    entries: dict[str, tuple[Any, Any]] = {}
    mass = 0.0
    for name, run in done.runs.items():
        entries[name] = (run.result.log, run.result.events)
        mass = max(mass, run.result.config.payload_mass)
        if run.nominal is not None:
            entries[f"{name}_nominal"] = (run.nominal.log, run.nominal.events)
    failure = done.failure
    if failure is not None and failure.error.result.log.length:
        entries[failure.controller] = (failure.error.result.log, failure.error.result.events)
    if not two_link(next(iter(entries.values()))[0].layout.arm):  # n links: its own layout
        from twin.viz.arm_recording import write_arm_recording

        write_arm_recording(path, title=done.scenario, runs=entries, payload_mass=mass, tab=tab)
        return
    write_recording(
        path, title=done.scenario, runs=entries, params=NOMINAL, payload_mass=mass, tab=tab
    )


def plant_block(done: ScenarioRuns) -> dict[str, Any] | None:
    """Every :class:`twin.plant.config.PlantConfig` field of the scenario's runs.

    The controllers of one scenario run share the plant (``ctrl.*`` values are per
    controller, plant values are not); the payload scenario's nominal runs use the same
    fields with ``payload_mass`` 0.  None if nothing ran.
    """
    results = [r.result for r in done.runs.values()]
    if done.failure is not None:
        results.append(done.failure.error.result)
    config = next((r.config for r in results if r.config is not None), None)
    return None if config is None else dataclasses.asdict(config)


def arm_block(done: ScenarioRuns) -> dict[str, str]:
    """The arm the runs used: ``{"name", "file", "sha256"}`` (``twin.plant.arm.arm_record``)."""
    from twin.plant.arm import arm_record

    runs = [*(r.result for r in done.runs.values())]
    if done.failure is not None:
        runs.append(done.failure.error.result)
    return arm_record(runs[0].log.layout.arm)


def run_body(done: ScenarioRuns, plant_file: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``twin run`` JSON: ``{"scenario", "results": {CTRL: METRICS}, "plant"[, ...]}``.

    ``plant`` holds every plant-config field the runs used (:func:`plant_block`);
    ``plant_file`` (only with ``--plant``) the plant file's ``{"path", "values"}``;
    ``failed`` a failed run.
    """
    body: dict[str, Any] = {
        "scenario": done.scenario,
        "results": {c: r.metrics for c, r in done.runs.items()},
        "plant": plant_block(done),
        "arm": arm_block(done),
    }
    if plant_file is not None:
        body["plant_file"] = {"path": str(plant_file["path"]), "values": plant_file["values"]}
    if done.failure is not None:
        err = done.failure.error
        body["failed"] = {"controller": done.failure.controller, "error": str(err), "t": err.t}
    return body


def write_run(
    done: ScenarioRuns,
    json_path: Path | None,
    npz_path: Path | None,
    rrd_path: Path | None = None,
    plant_file: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> None:
    """Writes a ``twin run``: the JSON, the logs (.npz) and the recording (.rrd), in order.

    ``plant_file`` (``{"path", "values"}``, from ``--plant``) goes into the JSON, and so do
    the ``extra`` blocks (``twin serve``'s ``sil`` figures).

    Raises:
        twin.fileio.OutputError: A file cannot be written (those before it are written).
    """
    if json_path is not None:
        write_json(json_path, run_body(done, plant_file) | dict(extra or {}))
    if npz_path is not None:
        write_npz(npz_path, run_arrays(done))
    if rrd_path is not None:
        write_rrd(rrd_path, done)


def write_reproduce(rep: Reproduction, out_dir: Path | None, json_path: Path | None) -> None:
    """Writes the reproduce JSON; in ``out_dir`` reproduce.json, then .npz, then .rrd files.

    The files are those of :func:`reproduce_files`, smallest kind first.

    Raises:
        twin.fileio.OutputError: A file cannot be written (those before it are written).
    """
    if json_path is not None:
        write_json(json_path, rep.body)
    if out_dir is not None:
        out_dir.mkdir(exist_ok=True)
        write_json(out_dir / FOLDER_MARKERS["reproduction"], rep.body)
        for name, done in rep.scenarios.items():
            write_npz(out_dir / f"{name}.npz", run_arrays(done))
        for name, done in rep.scenarios.items():
            write_rrd(out_dir / f"{name}.rrd", done)


def reproduce_files(out_dir: Path) -> list[Path]:
    """The files ``twin reproduce --out OUT_DIR`` writes (reproduce.json, NAME.npz/.rrd)."""
    from twin.scenarios.reproduce import PAPER_SCENARIOS

    names = [f"{n}.{ext}" for ext in ("npz", "rrd") for n in PAPER_SCENARIOS]
    return [out_dir / n for n in (FOLDER_MARKERS["reproduction"], *names)]


#: The columns of ``twin run``'s table, in order: the headline metrics, then the position's
#: and the brake catch's verdicts.
TABLE = (*HEADLINE, "success", "final_elbow_error_deg", "final_shoulder_error_deg", "holds")


def format_metrics(done: ScenarioRuns) -> str:
    """A small table of the headline metrics, one row per controller.

    A column of :data:`TABLE` is shown when a run has an informative value of it
    (``twin.scenarios.metrics.informative``): an open-loop run has no tracking errors, a
    brake catch no reach time, a tracking run from its reference a reach time of 0.
    """
    runs = done.runs
    present = [k for k in TABLE if any(informative(k, r.metrics.get(k)) for r in runs.values())]
    width = max([10, *(len(n) for n in runs)])
    lines = [f"scenario {done.scenario}"]
    if present:  # another arm's open-loop runs have no headline metrics: no table
        lines.append(f"{'controller':{width}s}  " + "  ".join(f"{k:>14s}" for k in present))
    for name, run in runs.items() if present else ():
        cells = []
        for k in present:
            v = run.metrics.get(k)
            cells.append(f"{v:14.4f}" if isinstance(v, float) else f"{v!s:>14s}")
        lines.append(f"{name:{width}s}  " + "  ".join(cells))
    for name, run in runs.items():
        if "shoulder_range_deg" not in run.metrics:  # an arm of another kind: its metrics
            lines.append(f"{name}: {_arm_line(run.metrics)}")
            continue
        lo, hi = run.metrics["shoulder_range_deg"]
        first = run.metrics["first_stop_hit_s"]
        after = "" if first is None else f" (first at {first:.3f} s: metrics after a stop hit)"
        lines.append(
            f"{name}: shoulder range {lo:.1f} .. {hi:.1f} deg, saturated samples "
            f"D/A {run.result.dac_saturated}, tachometer {run.result.tach_saturated}, "
            f"stop hits {run.metrics['stop_hits']}{after}"
        )
        for f in run.metrics.get("faults", []):
            start, end = f["start_s"], f["end_s"]
            to = "the end" if end is None else f"{end:.4f} s"
            when = "not reached" if start is None else f"on from {start:.4f} s to {to}"
            lines.append(f"{name}: fault {f['fault']}: {when}")
        if "missed_samples" in run.metrics:
            lines.append(f"{name}: missed samples (overruns) {run.metrics['missed_samples']}")
    return "\n".join(lines)


def stop_hit_lines(done: ScenarioRuns) -> list[str]:
    """One line per run that hit a stop: count, first hit, deepest, the caveat."""
    out = []
    for name, run in done.runs.items():
        hits = run.result.stop_hits
        if hits:
            first = hits[0]
            joints = " or ".join(dict.fromkeys(h.joint for h in hits))  # in order of hits
            out.append(
                f"{name} hit a {joints} stop "
                f"{'once' if len(hits) == 1 else f'{len(hits)} times'}, "
                f"first at {first.t:.3f} s ({first.stop} stop, {first.speed:.2f} rad/s), "
                f"deepest {run.metrics['max_stop_penetration_deg']:.3f} deg; its metrics are "
                "after a stop hit, not tracking performance"
            )
    return out


def print_wrote(names: Sequence[str], folder: Path | None = None, note: str | None = None) -> None:
    """The one ``wrote ...`` line of every command that writes files, on stdout.

    ``wrote NAME, NAME in FOLDER (NOTE)``; without a folder the names are paths as given.
    """
    where = "" if folder is None else f" in {folder}"
    extra = "" if note is None else f" ({note})"
    print(f"wrote {', '.join(names)}{where}{extra}")


def print_run_notes(command: str, done: ScenarioRuns) -> None:
    """The lines on stderr after a run: absurd-torque warnings, then the stop hits.

    ``twin run`` and ``twin export-log`` print them alike, ``twin CMD: warning: ...`` for
    :func:`torque_lines` and ``twin CMD: ...`` for :func:`stop_hit_lines`.
    """
    for line in torque_lines(done):
        print(f"twin {command}: warning: {line}", file=sys.stderr)
    for line in stop_hit_lines(done):
        print(f"twin {command}: {line}", file=sys.stderr)


#: A commanded torque beyond this [N m] is no motor's (the rated torque is 229.585 N m):
#: the D/A clips it, and near float's range its scaling overflows; one warning line.
ABSURD_TORQUE = 1e6


def _arm_line(metrics: Mapping[str, Any]) -> str:
    """Another arm's metrics on one line: ranges in degrees, a brake's catch by its joint."""

    def cell(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.4g}"
        if isinstance(value, list | tuple) and len(value) == 2:
            return f"{value[0]:.1f} .. {value[1]:.1f}"
        return str(value)

    parts = []
    for key, value in metrics.items():
        if key == "brakes":
            for joint, catch in value.items():
                inner = ", ".join(f"{k} {cell(v)}" for k, v in catch.items())
                parts.append(f"{joint} brake: {inner}")
        elif key != "arm":
            parts.append(f"{key} {cell(value)}")
    return f"arm {metrics.get('arm')}: " + "; ".join(parts)


def torque_lines(done: ScenarioRuns) -> list[str]:
    """One line per run whose controller commanded an absurd (finite) torque."""
    out = []
    for name, run in done.runs.items():
        log = run.result.log
        u = np.concatenate([getattr(log, c) for c in log.layout.group("u_cmd")])
        peak = float(np.max(np.abs(u), initial=0.0))
        if peak > ABSURD_TORQUE:
            out.append(
                f"controller {name} commanded torques up to {peak:.3g} N m, beyond any "
                f"motor (the D/A clipped them at the rated {RATED_TORQUE:g} N m)"
            )
    return out
