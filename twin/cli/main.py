"""The ``twin`` command line.

Exit status: 0 done; 1 the simulation failed (what was computed is still written);
2 bad usage, with one line on stderr naming the argument and the allowed values.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from twin.cli import args as args_t
from twin.cli.args import Parser
from twin.plant.config import PlantConfig, ideal_config
from twin.sim.log import PhysicsError


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with its subcommands."""
    from twin.scenarios.registry import CONTROLLERS, SCENARIOS

    parser = Parser(prog="twin", description="Digital twin of the passive-jointed arm.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    sub.add_parser("list", help="scenarios and controllers, one line each")

    run = sub.add_parser("run", help="run one scenario and print its metrics")
    run.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    run.add_argument(
        "--controller",
        choices=list(CONTROLLERS),
        help="controller (default: the scenario's comparison set)",
    )
    run.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    run.add_argument("--payload-mass", type=args_t.mass, help="payload at link 2's tip [kg]")
    run.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    run.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    run.add_argument("--target-passive", type=args_t.angle, help="position: elbow target [deg]")
    run.add_argument("--target-active", type=args_t.angle, help="position: shoulder target [deg]")
    run.add_argument("--json", type=args_t.out_file, help="write the metrics as JSON")
    run.add_argument("--npz", type=args_t.out_file, help="write the full log as .npz")
    run.add_argument("--rrd", type=args_t.out_file, help="write a Rerun recording (.rrd)")

    rep = sub.add_parser("reproduce", help="run every paper scenario and judge the claims")
    rep.add_argument(
        "--out", type=args_t.out_dir, help="folder for logs (.npz), recordings (.rrd), claims"
    )
    rep.add_argument("--json", type=args_t.out_file, help="write scenarios and claims as JSON")
    rep.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")

    sweep = sub.add_parser("sweep", help="grid / Monte Carlo robustness sweep (batched)")
    sweep.add_argument(
        "scenario", nargs="?", choices=list(SCENARIOS), help="scenario (or give --file)"
    )
    sweep.add_argument("--file", type=args_t.toml_file, help="sweep description (TOML)")
    sweep.add_argument(
        "--controller",
        action="append",
        choices=list(CONTROLLERS),
        help="controller (repeat for several; default: the scenario's set)",
    )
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
    sweep.add_argument("--seed", type=args_t.seed, default=0, help="Monte Carlo / base seed")
    sweep.add_argument("--duration", type=args_t.duration, help="simulated seconds per run")
    sweep.add_argument("--chunk", type=args_t.count, default=64, help="variants per batch (64)")
    sweep.add_argument("--ideal", action="store_true", help="ideal sensors for every variant")
    sweep.add_argument(
        "--out",
        type=args_t.out_dir,
        required=True,
        help="folder for variants.csv/.jsonl, summary.json, summary.rrd",
    )

    report = sub.add_parser("report", help="PNG figures in the paper's layout (needs [report])")
    report.add_argument("--out", type=args_t.out_dir, required=True, help="folder for the PNGs")
    report.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")

    view = sub.add_parser("view", help="open a recording (native viewer, or how to serve it)")
    view.add_argument("file", type=args_t.rrd_file, help="a .rrd file")

    demo = sub.add_parser("demo", help="steer the free elbow open loop, lock it; print a summary")
    demo.add_argument("--duration", type=args_t.duration, default=2.0, help="seconds (default 2)")
    demo.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    demo.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    return parser


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _fail_usage(command: str, message: str) -> int:
    sys.stderr.write(f"twin {command}: error: {message}\n")
    return 2


def _list(_: argparse.Namespace) -> int:
    from twin.scenarios.registry import CONTROLLERS, SCENARIOS

    print("scenarios:")
    for s in SCENARIOS.values():
        print(f"  {s.name:10s} {s.summary} ({s.paper}; default: {', '.join(s.controllers)})")
    print("controllers:")
    for name, text in CONTROLLERS.items():
        print(f"  {name:10s} {text}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from twin.cli import output
    from twin.scenarios.runs import run_scenario

    start = time.perf_counter()
    try:
        runs = run_scenario(
            args.scenario,
            args.controller,
            duration=args.duration,
            payload_mass=args.payload_mass,
            ideal=True if args.ideal else None,
            seed=args.seed,
            q_target=args.target_passive,
            z_target=args.target_active,
            progress=_progress,
        )
    except ValueError as err:
        return _fail_usage("run", str(err))
    except PhysicsError as err:
        output.write_run(
            args.scenario,
            getattr(err, "runs", {}),
            args.json,
            args.npz,
            failure=err,
            rrd_path=args.rrd,
        )
        print(f"twin run: simulation failed: {err}", file=sys.stderr)
        return 1
    output.write_run(args.scenario, runs, args.json, args.npz, rrd_path=args.rrd)
    print(output.format_metrics(args.scenario, runs))
    print(f"wall time {time.perf_counter() - start:.2f} s (this machine)", file=sys.stderr)
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from twin.cli import output
    from twin.scenarios.reproduce import format_claims, reproduce

    try:
        rep = reproduce(seed=args.seed, progress=_progress)
    except PhysicsError as err:
        print(f"twin reproduce: simulation failed: {err}", file=sys.stderr)
        return 1
    output.write_reproduce(rep, args.out, args.json)
    print(format_claims(rep["json"]["claims"]))
    return 0


def _sweep_spec(args: argparse.Namespace) -> object:
    from twin.sweeps.spec import SweepSpec, load_spec

    if args.file is not None:
        if args.scenario or args.grid or args.range or args.samples:
            raise ValueError("give either --file or the scenario with --grid/--range/--samples")
        return load_spec(args.file)
    if args.scenario is None:
        raise ValueError("give a scenario (or --file)")
    grid: dict[str, tuple[float, ...]] = {}
    for item in args.grid:
        name, _, values = item.partition("=")
        try:
            grid[name.strip()] = tuple(float(v) for v in values.split(",") if v.strip())
        except ValueError:
            raise ValueError(f"--grid {item!r}: expected NAME=V1,V2,... with numbers") from None
    ranges: dict[str, tuple[float, float]] = {}
    for item in args.range:
        name, _, bounds = item.partition("=")
        low, sep, high = bounds.partition(":")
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
    )


def _sweep(args: argparse.Namespace) -> int:
    import json as _json

    from twin.sweeps.run import run_sweep

    try:
        spec = _sweep_spec(args)
    except ValueError as err:
        return _fail_usage("sweep", str(err))
    start = time.perf_counter()
    summary = run_sweep(spec, args.out, progress=_progress)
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
    print(
        f"wrote {args.out}/variants.csv, variants.jsonl, summary.json, summary.rrd "
        f"({time.perf_counter() - start:.1f} s)"
    )
    if summary["failures"]:
        print(_json.dumps(summary["failures"][:5]))
    return 0


def _report(args: argparse.Namespace) -> int:
    try:
        from twin.viz.report import write_report
    except ImportError as err:
        return _fail_usage("report", str(err))
    from twin.scenarios.reproduce import reproduce

    try:
        rep = reproduce(seed=args.seed, progress=_progress)
    except PhysicsError as err:
        print(f"twin report: simulation failed: {err}", file=sys.stderr)
        return 1
    try:
        paths = write_report(rep["runs"], args.out)
    except ImportError as err:
        return _fail_usage("report", str(err))
    for path in paths:
        print(path)
    return 0


def _view(args: argparse.Namespace) -> int:
    import os
    import shutil
    import subprocess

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


def _demo(args: argparse.Namespace) -> int:
    from twin.demo import coupling_demo, summary

    config = ideal_config() if args.ideal else PlantConfig()
    start = time.perf_counter()
    try:
        result = coupling_demo(duration=args.duration, seed=args.seed, config=config)
    except PhysicsError as err:
        print(summary(err.result))
        print(f"twin demo: simulation failed: {err}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - start
    print(summary(result))
    print(f"wall time {wall:.2f} s, real-time factor {args.duration / wall:.1f}x (this machine)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    args = build_parser().parse_args(argv)
    handlers = {
        "list": _list,
        "run": _run,
        "reproduce": _reproduce,
        "report": _report,
        "sweep": _sweep,
        "view": _view,
        "demo": _demo,
    }
    return handlers[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
