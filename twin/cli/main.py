"""The ``twin`` command line.

Exit status: 0 done; 1 the simulation failed (what was computed is still written), or an
internal error (one line asking for a report); 2 bad usage, with one line on stderr naming
the argument and the allowed values; 3 (:data:`EXIT_OUTPUT`) an output could not be
written: an operating-system error (full disk, read-only, permission, name too long, stdout
on a full device; a closed stdout pipe exits 3 without a message); 130 interrupted
(SIGINT), 143 terminated (SIGTERM; a sweep stops at a chunk boundary).
No exception ends in a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from twin.cli import args as args_t
from twin.cli.args import Parser
from twin.cli.version import VersionAction
from twin.fileio import OutputError, check_file, check_writable

#: Exit status of an output that could not be written (an operating-system error).
EXIT_OUTPUT = 3
#: Exit status of an unexpected exception (reported as an internal error, one line).
EXIT_INTERNAL = 1


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with its subcommands."""
    from twin.scenarios.registry import SCENARIOS

    parser = Parser(prog="twin", description="Digital twin of the passive-jointed arm.")
    parser.add_argument("--version", action=VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    sub.add_parser("list", help="scenarios and controllers, one line each")

    run = sub.add_parser("run", help="run one scenario and print its metrics")
    run.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    _controller_option(run)
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter, as in sweeps (payload_mass, friction_coulomb, q0, seed, "
        "ctrl.NAME, ...; repeat)",
    )
    _fault_option(run)
    _plant_option(run)
    run.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    run.add_argument("--payload-mass", type=args_t.mass, help="same as --set payload_mass=KG")
    run.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    run.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    run.add_argument("--target-elbow", type=args_t.angle, help="step/position: elbow target [deg]")
    run.add_argument("--target-shoulder", type=args_t.angle, help="position: shoulder target [deg]")
    run.add_argument("--json", type=args_t.json_out, help="write the metrics as JSON")
    run.add_argument("--npz", type=args_t.npz_out, help="write the full log as .npz")
    run.add_argument("--rrd", type=args_t.rrd_out, help="write a Rerun recording (.rrd)")

    rep = sub.add_parser("reproduce", help="run every paper scenario and judge the claims")
    rep.add_argument(
        "--out", type=args_t.out_dir, help="folder for logs (.npz), recordings (.rrd), claims"
    )
    rep.add_argument("--json", type=args_t.json_out, help="write scenarios and claims as JSON")
    rep.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")

    _sweep_parser(sub)
    _score_parser(sub)
    _export_log_parser(sub)
    from twin.cli.rig import calibrate_parser, replay_parser

    replay_parser(sub)
    calibrate_parser(sub)

    report = sub.add_parser("report", help="PNG figures in the paper's layout (needs [report])")
    report.add_argument("--out", type=args_t.out_dir, required=True, help="folder for the PNGs")
    report.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")

    view = sub.add_parser("view", help="open a recording (native viewer, or how to serve it)")
    view.add_argument("file", type=args_t.rrd_file, help="a .rrd file")

    return parser


def _sweep_parser(sub: argparse._SubParsersAction) -> None:
    from twin.scenarios.registry import SCENARIOS

    sweep = sub.add_parser("sweep", help="grid / Monte Carlo robustness sweep (batched)")
    sweep.add_argument(
        "scenario", nargs="?", choices=list(SCENARIOS), help="scenario (or give --file)"
    )
    sweep.add_argument("--file", type=args_t.toml_file, help="sweep description (TOML)")
    _controller_option(sweep)
    sweep.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="grid values of a parameter (repeat: cartesian product)",
    )
    sweep.add_argument("--samples", type=args_t.count, default=0, help="Monte Carlo variants")
    sweep.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH",
        help="uniform Monte Carlo range of a parameter (repeat)",
    )
    _fault_option(sweep)
    _plant_option(sweep)
    sweep.add_argument("--seed", type=args_t.seed, default=0, help="Monte Carlo / base seed")
    sweep.add_argument("--duration", type=args_t.duration, help="simulated seconds per run")
    sweep.add_argument("--chunk", type=args_t.count, default=64, help="variants per batch (64)")
    sweep.add_argument("--ideal", action="store_true", help="ideal sensors for every variant")
    sweep.add_argument(
        "--out",
        type=args_t.out_dir,
        required=True,
        help="folder for variants.csv/.jsonl, summary.json/.csv, manifest.json, sweep_METRIC.png "
        "(must be empty unless --resume or --overwrite)",
    )
    again = sweep.add_mutually_exclusive_group()
    again.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out (same spec)"
    )
    again.add_argument(
        "--overwrite", action="store_true", help="remove the sweep files in --out first"
    )
    sweep.add_argument(
        "--force", action="store_true", help="run past the size cap (docs/sweeps.md)"
    )
    sweep.add_argument(
        "--dry-run", action="store_true", help="print the size and estimated time; write nothing"
    )
    sweep.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="where chunks run: this process (local) or Ray tasks (ray; needs [ray])",
    )
    sweep.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="--engine ray: join the cluster whose head is here (default: an embedded Ray)",
    )


def _score_parser(sub: argparse._SubParsersAction) -> None:
    from twin.score.battery import TOLERANCE_DEG

    score = sub.add_parser("score", help="robustness scorecard of controllers (batched)")
    _controller_option(score, default="smc, ctc, pd")
    score.add_argument(
        "--scenario",
        choices=["tracking", "step", "position"],
        default="tracking",
        help="the scenario judged (default tracking)",
    )
    score.add_argument(
        "--quick", action="store_true", help="fewer levels and repeats, same criteria (CI)"
    )
    _plant_option(score)
    score.add_argument("--seed", type=args_t.seed, default=0, help="base seed (default 0)")
    score.add_argument(
        "--tolerance",
        type=args_t.tolerance,
        default=TOLERANCE_DEG,
        help=f"success tolerance of tracking and step [deg] (default {TOLERANCE_DEG:g})",
    )
    score.add_argument(
        "--out",
        type=args_t.out_dir,
        required=True,
        help="folder for scorecard.json/.md/.png and variants.csv/.jsonl",
    )


def _export_log_parser(sub: argparse._SubParsersAction) -> None:
    from twin.scenarios.registry import SCENARIOS

    exp = sub.add_parser("export-log", help="run a scenario once, write its rig log (v1)")
    exp.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    exp.add_argument(
        "--controller", metavar="SPEC", help="one controller (default: the scenario's first)"
    )
    exp.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter (repeat)"
    )
    _plant_option(exp)
    exp.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    exp.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    exp.add_argument(
        "--out",
        dest="log_out",
        type=args_t.log_out,
        required=True,
        metavar="FILE",
        help="the log: .csv or .npz (docs/rig-logs.md)",
    )


def _controller_option(
    parser: argparse.ArgumentParser, default: str = "the scenario's set"
) -> None:
    parser.add_argument(
        "--controller",
        action="append",
        metavar="SPEC",
        help="a built-in name (smc, ctc, pd, none, pulse), package.module:Class or "
        f"path/to/file.py:Class (repeat for several; default: {default})",
    )


def _fault_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME@START[+DURATION]",
        help="a scheduled fault, NAME[:JOINT][=VALUE]@START[+DURATION] in seconds, e.g. "
        "motor_loss@2.0, tach_dropout@1.0+0.5, encoder_stuck:elbow@1 (repeat; see twin list)",
    )


def _plant_option(parser: argparse.ArgumentParser) -> None:
    """``--plant FILE``: a plant file (docs/plant-file.md), the base of every run's values."""
    parser.add_argument(
        "--plant",
        type=args_t.plant_file,
        metavar="FILE",
        help="a plant file (twin calibrate --out; docs/plant-file.md): its values are the "
        "base of every run, --set and swept values override them",
    )


def _fail_usage(command: str, message: str) -> int:
    sys.stderr.write(f"twin {command}: error: {message}\n")
    return 2


def _list(_: argparse.Namespace) -> int:
    from twin.rig.faults import SYNTAX, catalogue
    from twin.scenarios.controllers import BUILTINS
    from twin.scenarios.registry import SCENARIOS

    width = max(len(name) for name in (*SCENARIOS, *BUILTINS))
    print("scenarios:")
    for s in SCENARIOS.values():
        valid = "any length" if s.validated_s == math.inf else f"up to {s.validated_s:g} s"
        print(
            f"  {s.name:{width}s} {s.summary} ({s.paper}; default: {', '.join(s.controllers)}; "
            f"{s.duration:g} s, validated {valid})"
        )
    print("controllers (or your own: --controller module:Class / file.py:Class):")
    for name, b in BUILTINS.items():
        print(f"  {name:{width}s} {b.summary} [{', '.join(b.factories)}]")
    print(
        f"faults (--fault {SYNTAX}, times in seconds, on for START <= t < START + DURATION, "
        "no DURATION: to the end; JOINT: shoulder or elbow; repeatable):"
    )
    for line in catalogue():
        print(f"  {line}")
    return 0


def _plant_values(args: argparse.Namespace) -> dict[str, float | int] | None:
    """The ``--plant`` file's values (read once, then kept on ``args``); None without one.

    Raises:
        ValueError: The file is not a plant file (one line naming it and the key).
    """
    path = getattr(args, "plant", None)
    if path is None:
        return None
    if getattr(args, "plant_values", None) is None:
        from twin.plant.plant_file import read_plant

        args.plant_values = read_plant(path)
    return args.plant_values


def _plant_record(args: argparse.Namespace) -> dict[str, object] | None:
    """``{"path", "values"}`` of the ``--plant`` file for a JSON output; None without one."""
    values = _plant_values(args)
    return None if values is None else {"path": str(args.plant), "values": dict(values)}


def _values(args: argparse.Namespace) -> dict[str, object]:
    """The run's parameter values: the ``--plant`` file's under ``--set NAME=VALUE``.

    ``--set`` (and ``--payload-mass``) override a value of the plant file, silently.

    Raises:
        ValueError: A bad ``--set`` or plant file (one line).
    """
    from twin.scenarios.parameters import check, parse_param

    values: dict[str, object] = {}
    for item in args.set:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        if name in values:
            raise ValueError(f"--set {name} is given twice")
        try:
            values[name] = parse_param(name, text)
        except ValueError as err:
            raise ValueError(f"--set {name}: {err}") from None
        check(name, values[name])
    if getattr(args, "payload_mass", None) is not None:
        if "payload_mass" in values:
            raise ValueError("give the payload mass once (--payload-mass or --set payload_mass)")
        values["payload_mass"] = args.payload_mass
    plant = _plant_values(args)
    return {**plant, **values} if plant else values


def _run(args: argparse.Namespace) -> int:
    from twin.cli import output
    from twin.cli.progress import ProgressBar
    from twin.scenarios.registry import LONG_RUN_S, get_scenario
    from twin.scenarios.runs import run_scenario
    from twin.sim.contract import ControllerError

    start = time.perf_counter()
    scenario = get_scenario(args.scenario)
    past = scenario.past_validated(args.duration)
    if past is not None:
        print(f"twin run: warning: --duration {past}", file=sys.stderr)
    span = scenario.duration if args.duration is None else args.duration
    try:
        with ProgressBar(f"twin run {args.scenario}", "s") as bar:
            done = run_scenario(
                args.scenario,
                args.controller,
                duration=args.duration,
                ideal=True if args.ideal else None,
                seed=args.seed,
                values=_values(args),
                q_target=args.target_elbow,
                z_target=args.target_shoulder,
                progress=bar if span >= LONG_RUN_S else None,
                faults=args.fault,
            )
    except (ValueError, ControllerError) as err:
        return _fail_usage("run", str(err))
    output.write_run(done, args.json, args.npz, rrd_path=args.rrd, plant_file=_plant_record(args))
    if done.failure is not None:
        print(f"twin run: simulation failed: {done.failure.error}", file=sys.stderr)
        return 1
    print(output.format_metrics(done))
    for line in output.stop_hit_lines(done):
        print(f"twin run: {line}", file=sys.stderr)
    print(f"wall time {time.perf_counter() - start:.2f} s (this machine)", file=sys.stderr)
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from twin.cli import output
    from twin.cli.progress import ProgressBar
    from twin.scenarios.reproduce import format_claims, reproduce

    with ProgressBar("twin reproduce", "s") as bar:
        rep = reproduce(seed=args.seed, progress=bar)
    if rep.failure is not None:
        print(f"twin reproduce: simulation failed: {rep.failure.error}", file=sys.stderr)
        return 1
    output.write_reproduce(rep, args.out, args.json)
    print(format_claims(rep.body["claims"]))
    return 0


def _sweep_spec(args: argparse.Namespace) -> object:
    from twin.scenarios.parameters import parse_param
    from twin.sweeps.spec import SweepSpec, read_sweep_file

    plant = _plant_values(args) or {}
    if args.file is not None:
        if args.scenario or args.grid or args.range or args.samples or args.fault:
            raise ValueError(
                "give either --file or the scenario with --grid/--range/--samples/--fault"
            )
        spec = read_sweep_file(args.file)
        if plant and spec.plant:
            raise ValueError("the sweep file names a plant file and so does --plant: give one")
        return dataclasses.replace(spec, plant=plant) if plant else spec
    if args.scenario is None:
        raise ValueError("give a scenario (or --file)")
    grid: dict[str, tuple[float, ...]] = {}
    for item in args.grid:
        name, _, values = item.partition("=")
        name = name.strip()
        if name in grid:
            raise ValueError(f"--grid {name} is given twice")
        try:
            grid[name] = tuple(parse_param(name, v) for v in values.split(",") if v.strip())
        except ValueError:
            raise ValueError(f"--grid {item!r}: expected NAME=V1,V2,... with numbers") from None
    ranges: dict[str, tuple[float, float]] = {}
    for item in args.range:
        name, _, bounds = item.partition("=")
        low, sep, high = bounds.partition(":")
        if name.strip() in ranges:
            raise ValueError(f"--range {name.strip()} is given twice")
        try:
            ranges[name.strip()] = (float(low), float(high)) if sep else ()  # type: ignore
        except ValueError:
            raise ValueError(f"--range {item!r}: expected NAME=LOW:HIGH with numbers") from None
    return SweepSpec(
        scenario=args.scenario,
        controllers=tuple(args.controller or ()),
        grid=grid,
        samples=args.samples,
        ranges=ranges,
        seed=args.seed,
        duration=args.duration,
        ideal=True if args.ideal else None,
        chunk=args.chunk,
        faults=tuple(args.fault),
        plant=plant,
    )


def _sweep_engine(args: argparse.Namespace) -> object | None:
    """The sweep's engine: None (local) or a started/joined ``RayEngine``.

    Raises:
        ValueError: ``--address`` without ``--engine ray``, a malformed address, Ray not
            installed, or a cluster that cannot be reached or joined (one line each).
    """
    if args.engine != "ray":
        if args.address is not None:
            raise ValueError("--address needs --engine ray")
        return None
    from twin.sweeps.ray_engine import RayEngine, RayEngineError, parse_address

    if args.address is not None:
        parse_address(args.address)
    try:
        return RayEngine(args.address)
    except RayEngineError as err:
        raise ValueError(str(err)) from None


def _sweep(args: argparse.Namespace) -> int:
    from twin.cli.progress import ProgressBar
    from twin.fileio import OutputError
    from twin.scenarios.registry import get_scenario
    from twin.sim.contract import ControllerError
    from twin.sweeps.ray_engine import RayEngineError
    from twin.sweeps.run import SweepInterrupted, check_size, run_sweep

    try:
        spec = _sweep_spec(args)
        size = check_size(spec, force=args.force)
    except ValueError as err:
        return _fail_usage("sweep", str(err))
    if args.dry_run:
        _print_plan(size)
        return 0
    past = get_scenario(spec.scenario).past_validated(spec.duration)
    if past is not None:
        print(f"twin sweep: warning: duration {past}", file=sys.stderr)
    start = time.perf_counter()
    try:
        engine = _sweep_engine(args)
    except ValueError as err:  # bad --address, Ray missing or out of reach
        return _fail_usage("sweep", str(err))
    try:
        with ProgressBar(f"twin sweep {spec.scenario}", "variant") as bar:
            summary = run_sweep(
                spec,
                args.out,
                progress=bar,
                resume=args.resume,
                overwrite=args.overwrite,
                engine=engine,
            )
    except (ControllerError, ValueError) as err:  # refused folder, controller or model
        return _fail_usage("sweep", str(err))
    except OutputError as err:
        print(f"twin sweep: {err}", file=sys.stderr)
        return EXIT_OUTPUT
    except SweepInterrupted as stop:
        print(f"twin sweep: {stop}", file=sys.stderr)
        return 128 + stop.signum
    except RayEngineError as err:  # Ray lost a chunk for good (worker/node deaths)
        print(f"twin sweep: error: {err}", file=sys.stderr)
        return 1
    finally:
        if engine is not None:
            engine.close()
    _print_sweep(summary, args.out, time.perf_counter() - start)
    return 0


def _print_plan(size: dict) -> None:
    from twin.sweeps.run import BYTES_PER_ROW, WALL_PER_RUN_S

    print(
        f"{size['variants']:,} variants x {len(size['controllers'])} controllers "
        f"({', '.join(size['controllers'])}) = {size['runs']:,} runs "
        f"({size['variants']:,} per controller)"
    )
    print(
        f"estimated time {size['seconds']:.0f} s ({size['seconds'] / 3600:.2f} h) at "
        f"{WALL_PER_RUN_S} s per simulated second of a run (measured here, local engine); "
        f"estimated rows {size['bytes'] / 1e6:.1f} MB at {BYTES_PER_ROW} B per row; "
        f"one chunk's memory ~{size['chunk_bytes'] / 1e6:.0f} MB; nothing written"
    )


def _print_sweep(summary: dict, out: object, seconds: float) -> None:
    import json as _json

    for name, block in summary["controllers"].items():
        m = block["metrics"].get("rms_error_deg")
        text = (
            ""
            if m is None
            else (
                f" rms error deg: mean {m['mean']:.4f} median "
                f"{m['median']:.4f} p95 {m['p95']:.4f} max {m['max']:.4f}"
            )
        )
        print(f"{name}: {block['variants']} variants, {block['failed']} failed;{text}")
    pictures = summary["pictures"]
    files = ["variants.csv", "variants.jsonl", "summary.json", "summary.csv", "manifest.json"]
    files += [p.name for p in pictures or ()]
    print(f"wrote {out}/{', '.join(files)} ({seconds:.1f} s)")
    if pictures is None:
        print(
            "twin sweep: note: no PNGs, they need matplotlib: pip install -e '.[report]'",
            file=sys.stderr,
        )
    if summary["failures"]:
        print(_json.dumps(summary["failures"][:5]))


def _score(args: argparse.Namespace) -> int:
    from twin.cli.progress import ProgressBar
    from twin.scenarios.registry import get_scenario
    from twin.score.battery import success_rule
    from twin.score.card import markdown, write_card
    from twin.score.run import SCORE_CONTROLLERS, check_battery, run_battery
    from twin.sim.contract import ControllerError

    controllers = args.controller or list(SCORE_CONTROLLERS)
    kind = get_scenario(args.scenario).kind
    try:
        check_battery(controllers, args.scenario, args.tolerance)
        plant = _plant_values(args)
    except ValueError as err:
        return _fail_usage("score", str(err))
    print(f"success ({args.scenario}): {success_rule(kind, args.tolerance).text}", flush=True)
    start = time.perf_counter()
    try:
        with ProgressBar(f"twin score {args.scenario}", "run") as bar:
            card, rows = run_battery(
                controllers,
                args.scenario,
                quick=args.quick,
                seed=args.seed,
                tolerance=args.tolerance,
                progress=bar,
                plant=plant,
                plant_path=None if plant is None else str(args.plant),
            )
    except (ValueError, ControllerError) as err:
        return _fail_usage("score", str(err))
    paths = write_card(args.out, card, rows)
    print(markdown(card), end="")
    print(
        f"wrote {', '.join(p.name for p in paths)} in {args.out} "
        f"({len(rows)} runs, {time.perf_counter() - start:.1f} s)"
    )
    return 0


def _report(args: argparse.Namespace) -> int:
    try:
        from twin.viz.report import write_report
    except ImportError as err:
        return _fail_usage("report", str(err))
    from twin.cli.progress import ProgressBar
    from twin.scenarios.reproduce import reproduce

    with ProgressBar("twin report", "s") as bar:
        rep = reproduce(seed=args.seed, progress=bar)
    if rep.failure is not None:
        print(f"twin report: simulation failed: {rep.failure.error}", file=sys.stderr)
        return 1
    for path in write_report(rep.runs, args.out):
        print(path)
    return 0


def _export_log(args: argparse.Namespace) -> int:
    from twin.rig.logs import log_from_run, write_log
    from twin.scenarios.registry import get_scenario
    from twin.scenarios.runs import run_scenario
    from twin.sim.contract import ControllerError

    scenario = get_scenario(args.scenario)
    past = scenario.past_validated(args.duration)
    if past is not None:
        print(f"twin export-log: warning: --duration {past}", file=sys.stderr)
    controller = args.controller or scenario.controllers[0]
    args.payload_mass = None  # _values reads it (twin run's --payload-mass)
    try:
        done = run_scenario(
            args.scenario,
            [controller],
            duration=args.duration,
            seed=args.seed,
            values=_values(args),
        )
    except (ValueError, ControllerError) as err:
        return _fail_usage("export-log", str(err))
    failed = done.failure is not None
    result = done.failure.error.result if failed else next(iter(done.runs.values())).result
    log = log_from_run(result)
    meta = {"scenario": args.scenario, "controller": controller, "seed": str(args.seed)}
    if args.plant is not None:
        meta["plant"] = str(args.plant)
    write_log(args.log_out, dataclasses.replace(log, metadata=meta))
    if failed:
        print(f"twin export-log: simulation failed: {done.failure.error}", file=sys.stderr)
        return 1
    print(f"{args.log_out}: {len(log.t)} samples, {log.t[-1]:.6g} s")
    return 0


def _view(args: argparse.Namespace) -> int:
    import shutil
    import subprocess

    from twin.viz.recording import recording_problem

    problem = recording_problem(args.file)
    if problem is not None:
        return _fail_usage("view", f"{str(args.file)!r} {problem}")
    display = sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    viewer = shutil.which("rerun")
    if display and viewer:
        return subprocess.call([viewer, str(args.file)])
    print(
        f"no display here; serve the web viewer and open the URL it prints:\n"
        f"  rerun --serve-web {args.file}"
    )
    return 0


def _rig_handler(name: str) -> Callable[[argparse.Namespace], int]:
    """``twin replay`` / ``twin calibrate`` (twin.cli.rig), imported when called."""

    def handler(args: argparse.Namespace) -> int:
        from twin.cli import rig

        return rig._replay(args) if name == "replay" else rig._calibrate(args)

    return handler


HANDLERS = {
    "list": _list,
    "run": _run,
    "reproduce": _reproduce,
    "report": _report,
    "sweep": _sweep,
    "score": _score,
    "view": _view,
    "export-log": _export_log,
    "replay": _rig_handler("replay"),
    "calibrate": _rig_handler("calibrate"),
}


def _outputs(args: argparse.Namespace) -> tuple[list[tuple[str, Path]], list[Path]]:
    """The files a command writes, as (option, path), and the folders it writes into."""
    from twin.cli.output import reproduce_files

    files = [(f"--{o}", getattr(args, o)) for o in ("json", "npz", "rrd") if getattr(args, o, None)]
    for dest in ("log_out", "plant_out"):
        if getattr(args, dest, None):
            files.append(("--out", getattr(args, dest)))
    out = getattr(args, "out", None)
    folders = [] if out is None else [out]
    if out is not None and args.command == "reproduce":
        files += [("--out", p) for p in reproduce_files(out)]
    return files, folders


def _check_outputs(args: argparse.Namespace) -> None:
    """Before any work: no two outputs on one path, every output location writable.

    Raises:
        ValueError: Two options name the same file (bad usage, exit 2).
        twin.fileio.OutputError: A location cannot be written (exit 3).
    """
    files, folders = _outputs(args)
    seen: dict[str, str] = {}
    for option, path in files:
        key = os.path.realpath(path)
        if key in seen:
            raise ValueError(f"{seen[key]} and {option} would both write {str(path)!r}")
        seen[key] = option
    for folder in folders:
        check_writable(folder)
    for _, path in files:
        check_file(path)


#: The name of stdout in messages (``cannot write '<stdout>': No space left on device``).
STDOUT = "<stdout>"


class _NamedStdout:
    """sys.stdout whose operating-system errors name it (``filename`` ``<stdout>``)."""

    def __init__(self, stream: object) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        """Writes ``text`` to the stream; an OSError gets the filename ``<stdout>``."""
        try:
            return self.stream.write(text)
        except OSError as err:
            err.filename = err.filename or STDOUT
            raise

    def flush(self) -> None:
        """Flushes the stream; an OSError gets the filename ``<stdout>``."""
        try:
            self.stream.flush()
        except OSError as err:
            err.filename = err.filename or STDOUT
            raise

    def __getattr__(self, name: str) -> object:
        return getattr(self.stream, name)


def _silence_stdout() -> None:
    """Points stdout at /dev/null, so that Python's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout closed or not a file: nothing left to flush
        pass


class Terminated(BaseException):
    """SIGTERM outside a sweep (a sweep stops at its chunk boundary on its own)."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def _failed(prog: str, err: BaseException) -> int:
    """One line on stderr for an exception that ended ``prog`` (``twin run``); its status."""
    if isinstance(err, OSError) and err.filename == STDOUT:
        _silence_stdout()
        if isinstance(err, BrokenPipeError):
            return EXIT_OUTPUT  # a closed pipe (twin list | head -1): quietly, as cat does
        line, status = f"cannot write {STDOUT!r}: {err.strerror}", EXIT_OUTPUT
    elif isinstance(err, OutputError):
        line, status = str(err), EXIT_OUTPUT
    elif isinstance(err, OSError):
        where = "" if err.filename is None else f" {str(err.filename)!r}"
        line, status = f"operating-system error{where}: {err.strerror or err}", EXIT_OUTPUT
    elif isinstance(err, Terminated):
        line, status = "terminated (SIGTERM)", 143
    elif isinstance(err, KeyboardInterrupt):
        line, status = "interrupted", 130
    else:
        text = " ".join(str(err).split())
        line = f"internal error: {type(err).__name__}: {text} (please report)"
        status = EXIT_INTERNAL
    try:
        sys.stderr.write(f"{prog}: {line}\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    return status


def _prog(argv: Sequence[str] | None) -> str:
    """``twin CMD`` for the subcommand named in ``argv`` (known before the parser runs)."""
    words = sys.argv[1:] if argv is None else argv
    command = next((w for w in words if w in HANDLERS), None)
    return "twin" if command is None else f"twin {command}"


def _dispatch(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _check_outputs(args)
    except ValueError as err:
        return _fail_usage(args.command, str(err))
    return HANDLERS[args.command](args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``twin`` console script; its exit status (see the module).

    Every exception ends as one line on stderr (:func:`_failed`), and stdout is flushed
    here, so a full device or a closed pipe is reported before Python's exit.
    """
    prog, stdout = _prog(argv), sys.stdout
    sys.stdout = _NamedStdout(stdout)  # type: ignore[assignment]
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        try:
            status = _dispatch(argv)
        except SystemExit as stop:  # the parser: usage errors, --help
            status = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        sys.stdout.flush()
    except BaseException as err:  # the command line shows no traceback
        return _failed(prog, err)
    finally:
        sys.stdout = stdout
        signal.signal(signal.SIGTERM, previous)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
