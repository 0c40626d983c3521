"""Robustness sweeps: grid or Monte Carlo over plant, sensor, gain and initial-state values.

Variants run as batches on ``twin.sim.engine`` (both cores, no Python loop over variants
inside a control period).

The unit of work is :func:`run_chunk`, a pure function of (spec, variant range) that
returns result rows; :func:`run_sweep` feeds it consecutive chunks and appends the rows to
CSV and JSON-lines files as each chunk finishes, so memory stays flat in the number of
variants and an interrupted sweep keeps what it finished.  A variant gives exactly the
metrics of the same run made alone with ``twin run``: both are assembled by
``twin.scenarios.runs.run_variants`` (``twin run`` is a batch of one).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import signal
import threading
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.fileio import atomic_write, describe, write_json
from twin.plant.arm import two_link
from twin.plant.config import per_part
from twin.scenarios.controllers import ControllerSpec, parse_controller
from twin.scenarios.parameters import PARAMETERS, is_ctrl
from twin.scenarios.registry import Scenario, get_scenario
from twin.scenarios.runs import METRIC_CHANNELS, Progress, run_variants, values_for
from twin.sweeps.engines import Engine, LocalEngine
from twin.sweeps.manifest import ChunkList, SweepFolder, opened
from twin.sweeps.spec import SUMMARY_METRICS, SweepSpec, count, variant, variant_range


def run_chunk(
    spec: SweepSpec, start: int, stop: int, progress: Callable[[float], None] | None = None
) -> list[dict[str, Any]]:
    """Runs variants ``start:stop`` of ``spec`` for every controller: one row each.

    A pure function of its arguments (the unit of work of a distributed sweep).  Each row
    has ``variant``, ``controller``, the parameters, ``failed`` / ``reason`` (and
    ``trace`` where a controller failed in its author's code: :func:`_result`) and the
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
    todo = variant_range(spec, start, stop)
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

    The batch is ``twin.scenarios.runs.run_variants``, the assembly ``twin run`` runs too,
    keeping only :data:`METRIC_CHANNELS`; variant i's seed is ``spec.seed + i`` (unless its
    values have a ``seed``).  ``progress(simulated, total)`` [s] is the engine's, once per
    simulated second.
    """
    outcomes = run_variants(
        scenario,
        cspec,
        values,
        [spec.seed + i for i in index],
        duration=scenario.duration if spec.duration is None else spec.duration,
        ideal=spec.ideal,
        faults=spec.faults,
        channels=METRIC_CHANNELS if two_link(spec.description) else None,
        progress=progress,
        arm=spec.description,
    )
    return {i: _result(o) for i, o in zip(index, outcomes, strict=True)}


def _result(outcome: Any) -> dict[str, Any]:
    """A variant's ``failed``, ``reason`` and metrics; ``trace`` too if it failed in user code.

    ``trace``: the frames of the traceback inside the controller author's own files
    (``twin.sim.trace.Trace.frames``, as [file, line, function, source line] lists,
    outermost first), so a variant that failed in a sweep or a scorecard shows where.
    """
    failure = outcome.failure
    row = {"failed": failure is not None, "reason": failure.reason if failure else ""}
    if failure is not None and failure.trace is not None and failure.trace.frames:
        row["trace"] = [list(f) for f in failure.trace.frames]
    return {**row, **outcome.metrics}


#: Log metrics a run has only in some conditions (uncertainty on, faults, missed samples):
#: always CSV columns, empty where a run has none.
CONDITIONAL_METRICS = ("disturbance_capped_samples", "faults", "missed_samples")
#: A result row's keys that are not metrics: the status and where a failure was.
NOT_METRICS = ("failed", "reason", "trace")
#: Simulated time [s] of the dry run that names the metrics (a few control samples).
DRY_RUN_S = 0.01


def metric_names(spec: SweepSpec) -> list[str]:
    """The metric names of the spec's rows, from a dry run (not from any chunk's rows).

    Each controller runs the scenario's nominal plant for ``DRY_RUN_S`` with variant 0's
    ``ctrl.*`` values through :func:`run_group`, the code the sweep runs, so the names are
    those the real rows have (a controller that fails in the dry run is replaced by the
    scenario's first default controller: the names depend on the scenario kind, not the
    law); :data:`CONDITIONAL_METRICS` are added after them.
    """
    scenario = get_scenario(spec.scenario)
    dry = dataclasses.replace(spec, duration=DRY_RUN_S, faults=spec.faults)
    first = variant(spec, 0)
    names: dict[str, None] = {}
    for text in spec.names:
        cspec = parse_controller(text)
        ctrl = {k: v for k, v in values_for(cspec, scenario, first).items() if is_ctrl(k)}
        row = run_group(dry, scenario, cspec, [ctrl], [0])[0]
        if row["failed"]:  # e.g. a law that fails at once: the names are the scenario's
            stock = parse_controller(scenario.controllers[0])
            row = run_group(dry, scenario, stock, [{}], [0])[0]
        names.update(dict.fromkeys(k for k in row if k not in NOT_METRICS))
    names.update(dict.fromkeys(CONDITIONAL_METRICS))
    return list(names)


def csv_fields(spec: SweepSpec) -> list[str]:
    """The ``variants.csv`` header, fixed by the spec before the first chunk.

    ``variant``, ``controller``, the plant file's, the ``--set`` (``base``) and the swept
    parameters, ``failed``, ``reason``, then every metric (:func:`metric_names`;
    ``shoulder_range_deg`` as ``shoulder_min_deg`` and ``shoulder_max_deg``).
    """
    params = dict.fromkeys([*spec.plant, *spec.base, *spec.grid, *spec.ranges])
    row = {"variant": 0, "controller": "", **params, "failed": False, "reason": ""}
    row.update(dict.fromkeys(metric_names(spec)))
    for key in row:
        if key.endswith("_range_deg"):
            row[key] = [0.0, 0.0]
    if "brakes" in row:  # any arm's brake-catch: the brakes and metric names of a dry run
        row["brakes"] = _dry_brakes(spec)
    row["faults"] = []
    return list(_flat(row))


#: Wall time [s] per simulated second of one run on this machine (2 cores, local engine):
#: measured, a 64-variant tracking chunk of 4 s runs in about 16 s (0.0625 s).
WALL_PER_RUN_S = 0.0625
#: Output bytes per row (variants.jsonl + variants.csv): measured 603 + 209 B on tracking.
BYTES_PER_ROW = 1000
#: Variant runs (variants x controllers) a sweep may have without ``force``.
MAX_RUNS = 10**6
#: Estimated row files [bytes] a sweep may write without ``force``.
MAX_BYTES = 2 * 10**9
#: Variant runs refused even with ``force`` (about 70 days of this machine at 4 s a run).
HARD_MAX_RUNS = 10**8
#: Memory [bytes] one chunk's batch holds per variant and control sample (the metric
#: channels, the controller's telemetry, the batch state): measured 125 B with smc on
#: tracking (tracemalloc peak of a 32-variant chunk); 160 leaves room for other laws.
BYTES_PER_VARIANT_SAMPLE = 160
#: A chunk's estimated memory [bytes] allowed without ``force`` (this machine has 24 GiB).
MAX_CHUNK_BYTES = 4 * 10**9


def plan(spec: SweepSpec) -> dict[str, Any]:
    """What a sweep would do: variants, runs, estimated wall time and output size.

    Returns:
        ``variants``, ``controllers``, ``runs`` (variants x controllers; a payload scenario
        runs each with its nominal twin too, counted in the time), ``seconds`` (estimated
        wall time [s] at :data:`WALL_PER_RUN_S`), ``bytes`` (the row files, at
        :data:`BYTES_PER_ROW`) and ``chunk_bytes`` (one chunk's memory, at
        :data:`BYTES_PER_VARIANT_SAMPLE`).
    """
    scenario = get_scenario(spec.scenario)
    n = count(spec)
    runs = n * len(spec.names)
    duration = scenario.duration if spec.duration is None else spec.duration
    sims = runs * (2 if scenario.payload else 1)
    batch = min(spec.chunk, n) * (2 if scenario.payload else 1)
    samples = round(duration * scenario.plant_config().sample_rate_hz)
    return {
        "variants": n,
        "controllers": list(spec.names),
        "runs": runs,
        "seconds": sims * duration * WALL_PER_RUN_S,
        "bytes": runs * BYTES_PER_ROW,
        "chunk_bytes": batch * samples * BYTES_PER_VARIANT_SAMPLE,
    }


#: Simulated times [s] of the two probe runs of :func:`measure` (the chunk's cost is linear
#: in the duration: a fixed part, then a part per simulated second).
PROBE_S = (0.02, 0.2)


def measure(spec: SweepSpec, pictures: bool = True) -> dict[str, Any]:
    """The sweep's wall time on this machine (local engine), from short probe runs.

    What the sweep runs, shortened: :func:`metric_names` (its first step, which also pays
    the process's first-dispatch costs), then the first chunk (``min(chunk, variants)``
    variants of every controller, in its batches) at the two simulated times of
    :data:`PROBE_S`, which give the chunk's fixed cost and its cost per simulated second
    (the scenario's, the controllers', the first chunk's values); then the PNGs drawn
    from the probe's rows into a temporary folder (removed).  The estimate is the names'
    time + chunks x (fixed + per second x duration) + the PNGs' time; a smaller last
    chunk is counted whole.

    Returns:
        ``seconds`` (the estimate), ``names_s``, ``fixed_s`` and ``per_second_s`` (one
        chunk), ``pictures_s``, ``chunks``, ``chunk_variants``, ``probe_s`` (the probes'
        simulated times) and ``wall_s`` (what measuring took).
    """
    import math
    import tempfile
    import time

    scenario = get_scenario(spec.scenario)
    duration = scenario.duration if spec.duration is None else spec.duration
    n = count(spec)
    size = min(spec.chunk, n)
    start = time.perf_counter()
    metric_names(spec)
    names_s = time.perf_counter() - start
    probes = tuple(min(d, duration) for d in PROBE_S)
    walls, rows = [], []
    for d in dict.fromkeys(probes):
        t0 = time.perf_counter()
        rows = run_chunk(dataclasses.replace(spec, duration=d), 0, size)
        walls.append((d, time.perf_counter() - t0))
    if len(walls) == 2:
        (d1, w1), (d2, w2) = walls
        per_second = max((w2 - w1) / (d2 - d1), 0.0)
        fixed = max(w1 - per_second * d1, 0.0)
    else:  # the sweep is no longer than the first probe: its chunk was measured whole
        per_second, fixed = walls[0][1] / walls[0][0], 0.0
    pictures_s = 0.0
    if pictures:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            _write_pictures(spec, Path(tmp), rows)
        pictures_s = time.perf_counter() - t0
    chunks = math.ceil(n / size)
    seconds = names_s + chunks * (fixed + per_second * duration) + pictures_s
    return {
        "seconds": seconds,
        "names_s": names_s,
        "fixed_s": fixed,
        "per_second_s": per_second,
        "pictures_s": pictures_s,
        "chunks": chunks,
        "chunk_variants": size,
        "duration": duration,
        "probe_s": [d for d, _ in walls],
        "wall_s": time.perf_counter() - start,
    }


def check_size(spec: SweepSpec, force: bool = False) -> dict[str, Any]:
    """:func:`plan`, refused past the caps on runs, row bytes and a chunk's memory.

    The caps: :data:`MAX_RUNS`, :data:`MAX_BYTES`, :data:`MAX_CHUNK_BYTES`.

    Raises:
        ValueError: Too large (``force`` lifts the cap, not :data:`HARD_MAX_RUNS`).
    """
    size = plan(spec)
    if size["runs"] > HARD_MAX_RUNS:
        raise ValueError(
            f"the sweep has {size['runs']:,} variant runs, more than {HARD_MAX_RUNS:,} "
            "(even with --force): split it"
        )
    if size["chunk_bytes"] > MAX_CHUNK_BYTES and not force:
        raise ValueError(
            f"a chunk of {min(spec.chunk, size['variants']):,} variants would hold "
            f"~{size['chunk_bytes'] / 1e9:.1f} GB of logs in memory "
            f"({BYTES_PER_VARIANT_SAMPLE} B per variant and sample), past the cap of "
            f"{MAX_CHUNK_BYTES / 1e9:g} GB: lower --chunk (or give --force)"
        )
    big = size["runs"] > MAX_RUNS or size["bytes"] > MAX_BYTES
    if big and not force:
        raise ValueError(
            f"the sweep has {size['runs']:,} variant runs (~{size['bytes'] / 1e9:.1f} GB, "
            f"~{size['seconds'] / 3600:.1f} h here), past the cap of {MAX_RUNS:,} runs or "
            f"{MAX_BYTES / 1e9:g} GB: give --force to run it anyway"
        )
    return size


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


def _dry_brakes(spec: SweepSpec) -> dict[str, dict[str, None]]:
    """The ``brakes`` metrics' shape (joint -> metric names) of the spec's arm."""
    from twin.scenarios.metrics import catch_metrics

    arm = spec.description
    names = list(catch_metrics(types.SimpleNamespace(**_EMPTY_CATCH)))
    return {arm.names[i]: dict.fromkeys(names) for i in arm.brake_index}


_EMPTY_CATCH = {k: np.zeros(1) for k in ("t", "q", "qd", "brake_torque")} | {
    k: np.zeros(1, dtype=bool) for k in ("brake", "brake_slip")
}


def _flat(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row's CSV cells.

    A joint's range is its min and max (after the other cells, as the shoulder's always
    was), each brake's catch metrics ``<joint>_<metric>``, the faults one text cell.
    """
    flat: dict[str, Any] = {}
    ranges = {k: v for k, v in row.items() if k.endswith("_range_deg")}
    for key, value in row.items():
        if key in ranges:
            continue
        if key == "brakes" and isinstance(value, Mapping):  # any arm's brake-catch
            for joint, metrics in value.items():
                flat.update({f"{joint}_{k}": v for k, v in metrics.items()})
        else:
            flat[key] = value
    for key, (low, high) in ranges.items():
        stem = key.removesuffix("_range_deg")
        flat[f"{stem}_min_deg"], flat[f"{stem}_max_deg"] = low, high
    if "faults" in flat:  # one cell: the run's faults (their times are in variants.jsonl)
        flat["faults"] = " ".join(f["fault"] for f in flat["faults"])
    return flat


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of a ``variants.jsonl`` file, keeping parameters, status and summary metrics."""
    keep = {"variant", "controller", *NOT_METRICS, *SUMMARY_METRICS, *PARAMETERS}
    with path.open() as fh:
        return [
            {k: v for k, v in json.loads(line).items() if k in keep or is_ctrl(k) or per_part(k)}
            for line in fh
            if line
        ]


class SweepInterrupted(Exception):  # noqa: N818 (a stop, not an error)
    """A signal stopped the sweep at a chunk boundary (its files are consistent).

    Attributes:
        signum: The signal (``signal.SIGINT``, ``signal.SIGTERM``).
        done: Variants whose rows are written.
        total: Variants of the sweep.
        out: The sweep folder.
    """

    def __init__(self, signum: int, done: int, total: int, out: Path) -> None:
        super().__init__(
            f"interrupted: {done} of {total} variants written in {out}; resume with --resume"
        )
        self.signum, self.done, self.total, self.out = signum, done, total, out


class _Abandon(Exception):  # noqa: N818
    """Raised inside a chunk (from its progress callback) when a signal asks to stop."""


@contextlib.contextmanager
def _stop_flag() -> Iterator[dict[str, int | None]]:
    """SIGINT / SIGTERM set ``flag["signum"]`` instead of raising (main thread only)."""
    flag: dict[str, int | None] = {"signum": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, _frame: Any) -> None:
        flag["signum"] = signum

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _chunk_texts(rows: Sequence[Mapping[str, Any]], fields: list[str], header: bool) -> dict:
    """One chunk's lines for ``variants.jsonl`` and ``variants.csv``."""
    lines = "".join(json.dumps(row, allow_nan=False) + "\n" for row in rows)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    if header:
        writer.writeheader()
    writer.writerows(_flat(r) for r in rows)
    return {"variants.jsonl": lines, "variants.csv": buf.getvalue()}


def run_sweep(
    spec: SweepSpec,
    out: Path,
    progress: Progress | None = None,
    *,
    pictures: bool = True,
    engine: Engine | None = None,
    resume: bool = False,
    overwrite: bool = False,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Runs the sweep chunk by chunk into the folder ``out`` and returns its summary.

    The folder is locked for the sweep's life and keeps ``manifest.json``
    (``twin.sweeps.manifest``); each chunk's rows are appended whole to ``variants.jsonl``
    and ``variants.csv`` (header fixed by :func:`csv_fields`); at the end the rows are
    read back for ``summary.json``, ``summary.csv`` and the PNGs.  SIGINT / SIGTERM abandon
    the running chunk (its rows are not written), write the summary marked
    ``interrupted`` and raise :class:`SweepInterrupted`.

    Args:
        spec: The sweep.
        out: Output folder (made if missing; must be empty unless ``resume``/``overwrite``).
        progress: Called as ``progress(done, total, "N failed")`` in variants (fractions
            inside a chunk), at least once per chunk (``twin.scenarios.runs.Progress``).
        pictures: Draw the PNGs.
        engine: Where the chunks run (default: ``LocalEngine``, this process).
        resume: Continue the folder's sweep (same spec), skipping its finished chunks.
        overwrite: Remove the folder's sweep files first.
        argv: The command line recorded in the manifest (default ``sys.argv``).

    Returns:
        The summary of ``summary.json``, plus ``pictures``: the PNG files written ([] when
        not asked for), or None when matplotlib is not installed (the ``[report]`` extra),
        and ``traced``: the first failed row with frames in the user's code, or None.

    Raises:
        SweepError: The folder is locked, not empty, or holds another sweep.
        OutputError: A file cannot be written (the row files keep whole chunks).
        SweepInterrupted: A signal stopped the sweep.
    """
    fields = csv_fields(spec)
    total = count(spec)
    engine = engine or LocalEngine()
    with opened(out, spec, resume=resume, overwrite=overwrite, argv=argv) as folder:
        with _stop_flag() as flag:
            _run_chunks(spec, folder, engine, fields, flag, progress)
        rows = read_rows(out / "variants.jsonl") if folder.variants_done else []
        status = "complete" if flag["signum"] is None else "interrupted"
        summary = {"scenario": spec.scenario, "variants": total, "status": status}
        summary.update(variants_written=folder.variants_done, **summarize(rows))
        _write_summaries(out, summary)
        if flag["signum"] is not None:
            folder.close("interrupted", signal.Signals(flag["signum"]).name)
            raise SweepInterrupted(flag["signum"], folder.variants_done, total, out)
        drawn = _write_pictures(spec, out, rows) if pictures else []
        folder.close("complete")
    return {**summary, "pictures": drawn, "traced": first_traced(rows)}


def first_traced(rows: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The first failed row with a ``trace`` (frames in the user's code, :func:`_result`)."""
    return next((r for r in rows if r.get("failed") and r.get("trace")), None)


def _run_chunks(
    spec: SweepSpec,
    folder: SweepFolder,
    engine: Engine,
    fields: list[str],
    flag: dict[str, int | None],
    progress: Progress | None,
) -> None:
    """Feeds the chunks not yet written to the engine and appends their rows in order."""
    total = count(spec)
    todo = ChunkList(total, spec.chunk, folder.chunks_done)
    failed = 0
    if folder.variants_done:
        failed = sum(r["failed"] for r in read_rows(folder.out / "variants.jsonl"))

    def tick(start: int, fraction: float) -> None:
        if flag["signum"] is not None:
            raise _Abandon
        if progress is not None:
            stop = min(start + spec.chunk, total)
            progress(start + fraction * (stop - start), total, f"{failed} failed")

    if progress is not None:
        progress(folder.variants_done, total, f"{failed} failed")
    if flag["signum"] is not None or not todo:
        return
    results = engine.map(spec, todo, tick)
    try:
        for start, rows in results:
            stop = min(start + spec.chunk, total)
            header = folder.manifest["bytes"]["variants.csv"] == 0
            folder.append(_chunk_texts(rows, fields, header), stop)
            failed += sum(r["failed"] for r in rows)
            if progress is not None:
                progress(stop, total, f"{failed} failed")
            if flag["signum"] is not None:
                break
    except _Abandon:
        pass
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()


def _write_summaries(out: Path, summary: Mapping[str, Any]) -> None:
    """``summary.json`` and ``summary.csv`` (one row per controller and metric), atomically."""
    write_json(out / "summary.json", summary)
    buf = io.StringIO()
    table = csv.writer(buf)
    table.writerow(["controller", "metric", "mean", "median", "p95", "max", "n"])
    for name, block in summary["controllers"].items():
        for metric, st in block["metrics"].items():
            table.writerow([name, metric, st["mean"], st["median"], st["p95"], st["max"], st["n"]])
    atomic_write(out / "summary.csv", buf.getvalue())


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
    except OSError as err:  # e.g. the disk filled up after the rows were written
        raise describe(out, err, "write into") from None
