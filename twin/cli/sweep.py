"""``twin sweep``: the spec from the options or a file, the engine, the printed summary."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from twin.cli.common import plant_values, set_values, warn_idle_faults
from twin.cli.exits import EXIT_OUTPUT, fail_usage, print_failed_runs, refuse


def sweep_spec(args: argparse.Namespace) -> object:
    """The sweep's spec from ``--file`` or the options, over the ``--plant`` and ``--set`` values.

    ``--set`` values are the spec's ``base`` (with ``--file`` too): every variant's, under
    its grid and range values.
    """
    from twin.scenarios.parameters import parse_param
    from twin.sweeps.spec import SweepSpec, read_sweep_file

    plant, base = plant_values(args) or {}, set_values(args)
    if args.file is not None:
        if args.scenario or args.grid or args.range or args.samples or args.fault:
            raise ValueError(
                "give either --file or the scenario with --grid/--range/--samples/--fault"
            )
        spec = read_sweep_file(args.file)
        if plant and spec.plant:
            raise ValueError("the sweep file names a plant file and so does --plant: give one")
        if args.arm is not None and spec.arm != "paper" and args.arm != spec.arm:
            raise ValueError("the sweep file names an arm and so does --arm: give one")
        if args.arm is not None:
            spec = dataclasses.replace(spec, arm=args.arm)
        if base:
            spec = dataclasses.replace(spec, base=base)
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
        arm=args.arm or "paper",
        base=base,
    )


def sweep_engine(args: argparse.Namespace) -> object | None:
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


def sweep_command(args: argparse.Namespace) -> int:
    """``twin sweep``: runs the sweep (or prints its size with ``--dry-run``)."""
    from twin.cli.progress import ProgressBar
    from twin.fileio import OutputError
    from twin.scenarios.registry import get_scenario
    from twin.sim.contract import ControllerError
    from twin.sweeps.ray_engine import RayEngineError
    from twin.sweeps.run import SweepInterrupted, check_size, run_sweep

    try:
        spec = sweep_spec(args)
        size = check_size(spec, force=args.force)
    except ValueError as err:
        return refuse("sweep", err, args.debug)
    if args.dry_run:
        return dry_run(spec, size, args.debug)
    past = get_scenario(spec.scenario).past_validated(spec.duration)
    if past is not None:
        print(f"twin sweep: warning: duration {past}", file=sys.stderr)
    warn_idle_faults("sweep", spec.scenario, spec.faults, spec.base, spec.duration)
    start = time.perf_counter()
    try:
        engine = sweep_engine(args)
    except ValueError as err:  # bad --address, Ray missing or out of reach
        return fail_usage("sweep", str(err))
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
        return refuse("sweep", err, args.debug)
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
    print_sweep(summary, args.out, time.perf_counter() - start)
    return 0


def dry_run(spec: Any, size: dict, debug: bool = False) -> int:
    """``--dry-run``: the size, then the time measured by probe runs (``measure``); 0."""
    from twin.sim.contract import ControllerError
    from twin.sweeps.run import measure

    print_plan(size)
    try:
        estimate = measure(spec)
    except (ControllerError, ValueError) as err:  # a controller refused in the probe
        return refuse("sweep", err, debug)
    print_estimate(estimate, len(size["controllers"]))
    return 0


def print_plan(size: dict) -> None:
    """``--dry-run``'s first lines: variants, runs, estimated size."""
    from twin.sweeps.run import BYTES_PER_ROW

    print(
        f"{size['variants']:,} variants x {len(size['controllers'])} controllers "
        f"({', '.join(size['controllers'])}) = {size['runs']:,} runs "
        f"({size['variants']:,} per controller)"
    )
    print(
        f"estimated rows {size['bytes'] / 1e6:.1f} MB at {BYTES_PER_ROW} B per row; "
        f"one chunk's memory ~{size['chunk_bytes'] / 1e6:.0f} MB; nothing written",
        flush=True,
    )


def print_estimate(m: dict, controllers: int) -> None:
    """``--dry-run``'s time line: the estimate and what it was measured from."""
    seconds = m["seconds"]
    probes = " and ".join(f"{d:g}" for d in m["probe_s"])
    chunks = f"{m['chunks']} chunk" + ("s" if m["chunks"] != 1 else "")
    laws = f"{controllers} controller" + ("s" if controllers != 1 else "")
    print(
        f"estimated time {seconds:.1f} s ({seconds / 3600:.2f} h) on this machine, local "
        f"engine: probe runs of the first chunk ({m['chunk_variants']} variants x "
        f"{laws}) at {probes} s simulated gave {m['fixed_s']:.2f} s + "
        f"{m['per_second_s']:.2f} s per simulated second a chunk; {chunks} of "
        f"{m['duration']:g} s, + {m['names_s']:.1f} s start (metric names, first "
        f"dispatch) + {m['pictures_s']:.1f} s PNGs (measured in {m['wall_s']:.1f} s)"
    )


def print_sweep(summary: dict, out: Path, seconds: float) -> None:
    """Each controller's summary line and the files written."""
    import json as _json

    from twin.cli.output import print_wrote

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
    print_wrote(files, out, f"{seconds:.1f} s")
    if pictures is None:
        from twin.viz.sweep_png import HINT

        print(
            f"twin sweep: note: no PNGs, they need matplotlib: {HINT}",
            file=sys.stderr,
        )
    if summary["failures"]:
        print(_json.dumps(summary["failures"][:5]))
    runs = sum(block["variants"] for block in summary["controllers"].values())
    print_failed_runs("sweep", summary["failures"], runs, summary["traced"])
