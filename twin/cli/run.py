"""``twin run`` and ``twin export-log``: one scenario, its metrics or its rig log."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from twin.cli.common import plant_record, run_targets, run_values, warn_idle_faults
from twin.cli.exits import print_trace, refuse

if TYPE_CHECKING:
    from twin.rig.logs import RigLog
    from twin.sim.log import SimResult


def run_command(args: argparse.Namespace) -> int:
    """``twin run SCENARIO``: runs it, prints the metrics, writes the outputs."""
    from twin.cli import output
    from twin.cli.progress import LONG_WALL_S, ProgressBar
    from twin.plant.arm import load_arm
    from twin.scenarios.registry import LONG_RUN_S, get_scenario
    from twin.scenarios.runs import run_scenario
    from twin.sim.contract import ControllerError

    start = time.perf_counter()
    scenario = get_scenario(args.scenario)
    span = scenario.duration if args.duration is None else args.duration
    try:
        arm = load_arm(args.arm)
        past = scenario.past_validated(args.duration, arm)
        if past is not None:
            print(f"twin run: warning: --duration {past}", file=sys.stderr)
        values = run_values(args)
        targets = run_targets(args, arm)
        warn_idle_faults("run", args.scenario, args.fault, values, args.duration)
        delay = 0.0 if span >= LONG_RUN_S else LONG_WALL_S  # a slow controller: by wall time
        with ProgressBar(f"twin run {args.scenario}", "s", delay=delay) as bar:
            done = run_scenario(
                args.scenario,
                args.controller,
                duration=args.duration,
                ideal=True if args.ideal else None,
                seed=args.seed,
                values=values,
                targets=targets,
                progress=bar,
                faults=args.fault,
                controller_timeout=args.controller_timeout,
                heartbeat=True,
                arm=arm,
            )
    except (ValueError, ControllerError) as err:
        return refuse("run", err, args.debug)
    output.write_run(done, args.json, args.npz, rrd_path=args.rrd, plant_file=plant_record(args))
    if done.failure is not None:
        print(f"twin run: simulation failed: {done.failure.error}", file=sys.stderr)
        print_trace(done.failure.error, args.debug)
        return 1
    print(output.format_metrics(done))
    output.print_run_notes("run", done)
    print(f"wall time {time.perf_counter() - start:.2f} s (this machine)", file=sys.stderr)
    return 0


def write_rig_log(path: Path, result: SimResult, metadata: dict[str, str]) -> RigLog:
    """Writes a run's log as a rig log (v2, ``twin.sim.export``) with its metadata.

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
    """
    from twin.rig.logs import write_log
    from twin.sim.export import log_from_run

    log = dataclasses.replace(log_from_run(result), metadata=metadata)
    write_log(path, log)
    return log


def export_log_command(args: argparse.Namespace) -> int:
    """``twin export-log SCENARIO --out FILE``: one run as a rig log (v2).

    The run's warnings and stop hits are printed as ``twin run`` prints them
    (``twin.cli.output.print_run_notes``): a log past a stop is not the motion it seems.
    """
    from twin.cli.output import print_run_notes
    from twin.plant.arm import load_arm
    from twin.scenarios.registry import get_scenario
    from twin.scenarios.runs import run_scenario
    from twin.sim.contract import ControllerError

    scenario = get_scenario(args.scenario)
    controller = args.controller or scenario.controllers[0]
    try:
        arm = load_arm(args.arm)
        past = scenario.past_validated(args.duration, arm)
        if past is not None:
            print(f"twin export-log: warning: --duration {past}", file=sys.stderr)
        values = run_values(args)
        warn_idle_faults("export-log", args.scenario, (), values, args.duration)
        done = run_scenario(
            args.scenario,
            [controller],
            duration=args.duration,
            seed=args.seed,
            values=values,
            arm=arm,
        )
    except (ValueError, ControllerError) as err:
        return refuse("export-log", err, args.debug)
    failed = done.failure is not None
    result = done.failure.error.result if failed else next(iter(done.runs.values())).result
    meta = {"scenario": args.scenario, "controller": controller, "seed": str(args.seed)}
    if args.plant is not None:
        meta["plant"] = str(args.plant)
    if args.set:  # the values the log was made with, as given (NAME=VALUE, space-separated)
        meta["set"] = " ".join(item.strip() for item in args.set)
    log = write_rig_log(args.log_out, result, meta)
    if failed:
        print(f"twin export-log: simulation failed: {done.failure.error}", file=sys.stderr)
        print_trace(done.failure.error, args.debug)
        return 1
    print(f"{args.log_out}: {len(log.t)} samples, {log.t[-1]:.6g} s")
    print_run_notes("export-log", done)
    return 0
