"""``twin replay`` and ``twin calibrate``: the twin held against rig logs (docs/calibration.md).

The handlers of the two commands (their arguments are in ``twin.cli.parser``).  The work is
in ``twin.calibration`` (replay, fit) and ``twin.rig.compare`` (the error measure); this
module reads the logs, prints, and writes the outputs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin.cli.common import plant_record, run_values
from twin.cli.exits import fail_usage
from twin.plant.arm import arm_record, two_link

if TYPE_CHECKING:
    from twin.rig.logs import RigLog


@dataclasses.dataclass(frozen=True)
class Loaded:
    """A log read from a file: its unique name, path, contents and the file's sha256."""

    name: str
    path: Path
    log: RigLog
    sha256: str


def read_logs(
    paths: Sequence[Path], command: str = "replay", arm: str | None = None
) -> list[Loaded]:
    """Reads and validates every log (unique names: the file stems, numbered on clashes).

    ``arm``: the description every log must be of (``--arm``; None: each log's own).

    A read that takes longer than ``LONG_WALL_S`` shows a bar in MiB of the files
    (:func:`_reading`).

    Raises:
        ValueError: ``LOG: row N, column 'C': ...`` for a malformed log.
        OSError: A log cannot be read.
    """
    from twin.plant.arm import load_arm
    from twin.rig.logs import read_log

    description = None if arm is None else load_arm(arm)
    out: list[Loaded] = []
    names: set[str] = set()
    with _reading(paths, command) as advance:
        for k, path in enumerate(paths):
            try:
                log = read_log(path, description)
            except ValueError as err:
                raise ValueError(f"{str(path)!r}: {err}") from None
            advance(k)
            out.append(_loaded(path, log, names))
    arms = sorted({g.log.arm.name for g in out})
    if len(arms) > 1:
        raise ValueError(f"the logs are of different arms: {', '.join(arms)} (one at a time)")
    rates = {g.log.sample_rate_hz for g in out}
    if len(rates) > 1:
        raise ValueError(f"the logs have different sample rates: {sorted(rates)} Hz")
    return out


def _loaded(path: Path, log: RigLog, names: set[str]) -> Loaded:
    """``log`` under a name not in ``names`` (its file stem, numbered on a clash)."""
    name, k = path.stem, 2
    while name in names:
        name, k = f"{path.stem}-{k}", k + 1
    names.add(name)
    return Loaded(name, path, log, hashlib.sha256(path.read_bytes()).hexdigest())


@contextlib.contextmanager
def _reading(paths: Sequence[Path], command: str) -> Iterator[Callable[[int], None]]:
    """A bar over the logs' sizes [MiB] while they are read; yields ``advance(k)``.

    The one progress mechanism (``ProgressBar``, held back ``LONG_WALL_S``): a log is
    parsed whole (``twin.rig.logs.read_log``), so the bar moves a file at a time, and the
    wall-time heartbeat (``twin.sim.heartbeat.watch``) redraws it about once per second
    with the log being read as its note.  A log past ``MAX_LOG_BYTES`` is refused.
    """
    from twin.cli.progress import LONG_WALL_S, ProgressBar
    from twin.sim.heartbeat import watch

    sizes = [_mib(p) for p in paths]
    done = np.zeros(1)  # MiB read so far, what the heartbeat reports
    total, current = sum(sizes), [str(paths[0]) if paths else ""]
    with ProgressBar(f"twin {command}: reading", "MiB", delay=LONG_WALL_S) as bar:
        start = time.monotonic()

        def beat(mib: float, of: float) -> None:
            bar(mib, of, f"{current[0]} ({time.monotonic() - start:.0f} s)")

        def advance(k: int) -> None:
            done[0] += sizes[k]
            current[0] = str(paths[k + 1]) if k + 1 < len(paths) else ""
            bar(float(done[0]), total, current[0])

        with watch(done, total, beat):
            yield advance


def _mib(path: Path) -> float:
    """The file's size [MiB] rounded up to 0.1 (0 unreadable: ``read_log`` says why)."""
    try:
        return math.ceil(path.stat().st_size / 2**20 * 10) / 10
    except OSError:
        return 0.0


def _start_warnings(loaded: Sequence[Loaded], values: Mapping[str, Any]) -> list[str]:
    """One warning per log whose start angles are neither in its metadata nor set."""
    from twin.rig.logs import start_key

    out = []
    for g in loaded:
        if not two_link(g.log.arm):  # the v2 writer records every start angle
            continue
        arm = g.log.arm
        joints = {"z0": arm.names[arm.steer_index[0]], "q0": arm.names[arm.passive_index[0]]}
        missing = [
            k for k, v in (("z0", g.log.z0), ("q0", g.log.q0)) if v is None and k not in values
        ]
        if missing:
            keys = "/".join(start_key(joints[m]) for m in missing)
            out.append(
                f"{g.name}: no {keys} metadata; the replay "
                f"starts at {' = '.join(missing)} = 0 rad (give --set {missing[-1]}=RAD)"
            )
    return out


def _log_record(g: Loaded, run: Any, replayed: Any, errors: dict) -> dict[str, Any]:
    arm = g.log.arm
    if two_link(arm):
        z, q, zd, qd = run.initial_state
        state = {"z0": z, "q0": q, "zd0": zd, "qd0": qd}
    else:
        state = dict(
            zip([*arm.symbols, *(f"{s}d" for s in arm.symbols)], run.initial_state, strict=True)
        )
    return {
        "name": g.name,
        "path": str(g.path),
        "sha256": g.sha256,
        "samples": len(g.log.t),
        "duration_s": len(g.log.t) / g.log.sample_rate_hz,
        "arm": arm_record(arm),
        "initial_state": state,
        "failure": replayed.failure,
        "channels": errors,
    }


def replay_all(
    loaded: Sequence[Loaded], values: Mapping[str, Any], seed: int, command: str = "replay"
) -> tuple[list[Any], list[Any]]:
    """Each log's replay setup and replay, on the plant of ``values``.

    The twin's sensor noise is seeded with ``seed`` unless ``values`` has one (``--set seed=``).
    """
    from twin.calibration.replay import replay, replay_setup
    from twin.cli.progress import LONG_WALL_S, ProgressBar

    runs = [replay_setup(g.log, {"seed": seed, **values}) for g in loaded]
    spans = [len(g.log.t) / g.log.sample_rate_hz for g in loaded]
    total, replays = sum(spans), []
    with ProgressBar(f"twin {command}: replaying", "s", delay=LONG_WALL_S) as bar:
        for k, (g, run) in enumerate(zip(loaded, runs, strict=True)):
            base = sum(spans[:k])
            tick = lambda done, _, b=base, n=g.name: bar(b + done, total, n)  # noqa: E731
            replays.append(replay(g.name, g.log, run, progress=tick))
            bar(base + spans[k], total, g.name)  # the engine's last call is before the end
    return runs, replays


@dataclasses.dataclass(frozen=True)
class Prepared:
    """What both commands start from: the values, the logs, their setups and replays."""

    values: dict[str, Any]
    loaded: list[Loaded]
    runs: list[Any]
    replays: list[Any]


def _prepare(args: argparse.Namespace, command: str) -> Prepared:
    """Reads ``--plant``/``--set`` and the logs, replays each on that plant, warns once.

    Raises:
        ValueError: A bad value or a malformed log (one line).
    """
    values = run_values(args)
    loaded = read_logs(args.logs, command, getattr(args, "arm", None))
    if getattr(args, "rrd", None) is not None and not two_link(loaded[0].log.arm):
        raise ValueError(f"--rrd: the replay recording draws two-link arms only; the logs are "
                         f"of {loaded[0].log.arm.name!r}")  # fmt: skip
    runs, replays = replay_all(loaded, values, args.seed, command)
    for line in _start_warnings(loaded, values):
        print(f"twin {command}: warning: {line}", file=sys.stderr)
    return Prepared(values, loaded, runs, replays)


def _print_errors(title: str, errors: Mapping[str, Mapping[str, Any]]) -> None:
    def num(x: Any, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    cells = [
        f"{c} {num(e['nrmse'], '.4f')} (max {num(e['max_abs'], '.0f')})" for c, e in errors.items()
    ]
    print(f"{title:<22s} NRMSE " + "  ".join(cells))


def replay_command(args: argparse.Namespace) -> int:
    """``twin replay LOG ...``: each log replayed open loop, compared in counts."""
    from twin.rig.compare import channel_errors, pooled_errors

    try:
        prep = _prepare(args, "replay")
    except ValueError as err:
        return fail_usage("replay", str(err))
    values, loaded, runs, replays = prep.values, prep.loaded, prep.runs, prep.replays
    pooled = pooled_errors([(r.rig, r.twin) for r in replays])
    body = {
        "logs": [
            _log_record(g, run, r, channel_errors(r.rig, r.twin))
            for g, run, r in zip(loaded, runs, replays, strict=True)
        ],
        "channels": pooled,
        "values": dict(values),
        "plant_file": plant_record(args),
        "seed": args.seed,
    }
    _write_outputs(args, body, [_pair(r, "") for r in replays], "twin replay")
    for r in replays:
        _print_errors(r.name, channel_errors(r.rig, r.twin))
    if len(replays) > 1:
        _print_errors("pooled", pooled)
    failed = [r for r in replays if r.failure is not None]
    for r in failed:
        print(f"twin replay: {r.name}: simulation failed: {r.failure}", file=sys.stderr)
    return 1 if failed else 0


def _pair(r: Any, note: str, suffix: str = "") -> Any:
    from twin.viz.replay_recording import ReplayPair

    return ReplayPair(r.name + suffix, r.rig, r.twin, note)


def _write_outputs(args: argparse.Namespace, body: dict, pairs: list, title: str) -> None:
    """The JSON (smallest first), then the recording; each atomically."""
    from twin.fileio import write_json

    if args.json is not None:
        write_json(args.json, body)
    if args.rrd is not None:
        from twin.viz.replay_recording import write_replay_recording

        write_replay_recording(args.rrd, pairs, title=title)


def _fit_names(text: str) -> list[str]:
    from twin.calibration.fittable import FITTABLE, fittable

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("--fit: give at least one parameter")
    for n in names:
        try:
            fittable(n)
        except KeyError:
            allowed = ", ".join(FITTABLE)
            raise ValueError(
                f"--fit {n}: not a fitted parameter; allowed: {allowed}, link<i>.mass_scale, "
                "link<i>.inertia_scale, link<i>.com_scale, <joint>.friction_coulomb, "
                "<joint>.friction_viscous"
            ) from None
        if names.count(n) > 1:
            raise ValueError(f"--fit {n} is given twice")
    return names


def _tails(replays: Sequence[Any], holdout: float) -> list[tuple[Any, Any]]:
    """(rig, twin) channels of each log's held-out end (the samples the fit did not see)."""
    from twin.calibration.fit import fit_length
    from twin.rig.compare import channel_values, compared

    out = []
    for r in replays:
        k = fit_length(len(r.rig.t), holdout)
        names = compared(r.rig)
        out.append(tuple({c: channel_values(g, c)[k:] for c in names} for g in (r.rig, r.twin)))
    return out  # type: ignore[return-value]


def calibrate_command(args: argparse.Namespace) -> int:
    """``twin calibrate LOG ... --fit NAME``: the fit, before/after errors, the plant file."""
    from twin.calibration.fit import fit
    from twin.cli.progress import ProgressBar

    start = time.perf_counter()
    try:
        names = _fit_names(args.fit)
        prep = _prepare(args, "calibrate")
    except ValueError as err:
        return fail_usage("calibrate", str(err))
    values, loaded, runs, before = prep.values, prep.loaded, prep.runs, prep.replays
    with ProgressBar("twin calibrate", "stages") as bar:
        found = fit(
            [g.log for g in loaded],
            runs[0].config,
            [run.initial_state for run in runs],
            names,
            holdout=args.holdout,
            progress=bar,
        )
    fitted = {**values, **dict(zip(names, found.value.tolist(), strict=True))}
    _, after = replay_all(loaded, fitted, args.seed, "calibrate")
    body = _calibration_body(found, before, after, args.holdout)
    body.update(
        logs=[_log_record(g, run, r, {}) for g, run, r in zip(loaded, runs, after, strict=True)],
        values=dict(values),
        plant_file=plant_record(args),
        seed=args.seed,
        seconds=time.perf_counter() - start,
    )
    pairs = [_pair(r, "before calibration", " before") for r in before]
    pairs += [_pair(r, "after calibration", " after") for r in after]
    if args.plant_out is not None:
        _write_plant(args.plant_out, fitted, found, loaded)
    _write_outputs(args, body, pairs, "twin calibrate")
    _print_calibration(found, body)
    failed = [r for r in after if r.failure is not None]
    for r in failed:
        print(f"twin calibrate: {r.name}: simulation failed: {r.failure}", file=sys.stderr)
    return 1 if failed else 0


def _calibration_body(found: Any, before: list, after: list, holdout: float) -> dict[str, Any]:
    """The JSON contract: parameters, correlation, before, after, validation (+ details)."""
    import numpy as np

    from twin.rig.compare import pooled_errors

    corr = [[None if not np.isfinite(v) else float(v) for v in row] for row in found.correlation]
    errors = {
        k: pooled_errors([(r.rig, r.twin) for r in g]) for k, g in (("b", before), ("a", after))
    }
    return {
        "parameters": {
            k: {
                "value": float(v),
                "std": None if not np.isfinite(s) else float(s),
                "start": float(a),
            }
            for k, v, s, a in zip(found.names, found.value, found.std, found.start, strict=True)
        },
        "correlation": corr,
        "before": errors["b"],
        "after": errors["a"],
        "validation": pooled_errors(_tails(after, holdout)),
        "validation_before": pooled_errors(_tails(before, holdout)),
        "warnings": list(found.warnings) + _worse(errors["b"], errors["a"]),
        "holdout": holdout,
        "stages": [dataclasses.asdict(s) for s in found.stages],
        "evaluations": found.evaluations,
    }


def _worse(before: Mapping[str, Any], after: Mapping[str, Any]) -> list[str]:
    """A warning per channel whose pooled replay error (before, after) rose with the fit."""
    return [
        f"{c}: the replay error rose from NRMSE {before[c]['nrmse']:.3g} to "
        f"{after[c]['nrmse']:.3g} (the fit's smooth residual is not the counts': a start that "
        "matched to the count cannot improve; else a local minimum)"
        for c in before
        if before[c]["nrmse"] is not None
        and after[c]["nrmse"] is not None
        and after[c]["nrmse"] > before[c]["nrmse"]
    ]


def _write_plant(path: Path, values: Mapping[str, Any], found: Any, loaded: list) -> None:
    from twin.plant.config import per_part
    from twin.scenarios.parameters import plant_only
    from twin.scenarios.plant_file import write_plant
    from twin.sweeps.manifest import versions

    plant = plant_only(values) | {k: v for k, v in values.items() if per_part(k)}
    v = versions()
    lines = [
        f"twin calibrate (twin {v['twin']}, mujoco {v['mujoco']}): fitted "
        f"{', '.join(found.names)} to"
    ]
    lines += [f"  {g.path} (sha256 {g.sha256[:16]}...)" for g in loaded]
    std = {k: {"std": float(s)} for k, s in zip(found.names, found.std, strict=True)}
    write_plant(path, plant, comment_lines=lines, calibration=std)


def _print_calibration(found: Any, body: dict) -> None:
    for k, a, v, s in zip(found.names, found.start, found.value, found.std, strict=True):
        spread = "not identifiable" if s != s else f"+- {s:.3g}"
        print(f"{k:<22s} {a:.6g} -> {v:.6g} {spread}")
    for key in ("before", "after", "validation_before", "validation"):
        _print_errors(key.replace("_", " "), body[key])
    for w in body["warnings"]:
        print(f"twin calibrate: warning: {w}", file=sys.stderr)
    print(
        f"{found.evaluations} log replays in {body['seconds']:.1f} s (this machine)",
        file=sys.stderr,
    )
