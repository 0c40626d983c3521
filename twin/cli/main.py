"""The ``twin`` command line.

Exit status: 0 done; 1 the simulation failed (what was computed is still written);
2 bad usage, with one line on stderr naming the argument and the allowed values.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

from twin.cli import args as args_t
from twin.cli.args import Parser


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with its subcommands."""
    from twin.scenarios.registry import SCENARIOS

    parser = Parser(prog="twin", description="Digital twin of the passive-jointed arm.")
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
    run.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    run.add_argument("--payload-mass", type=args_t.mass, help="same as --set payload_mass=KG")
    run.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    run.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    run.add_argument("--target-elbow", type=args_t.angle, help="step/position: elbow target [deg]")
    run.add_argument("--target-shoulder", type=args_t.angle, help="position: shoulder target [deg]")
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
    sweep.add_argument("--seed", type=args_t.seed, default=0, help="Monte Carlo / base seed")
    sweep.add_argument("--duration", type=args_t.duration, help="simulated seconds per run")
    sweep.add_argument("--chunk", type=args_t.count, default=64, help="variants per batch (64)")
    sweep.add_argument("--ideal", action="store_true", help="ideal sensors for every variant")
    sweep.add_argument(
        "--out",
        type=args_t.out_dir,
        required=True,
        help="folder for variants.csv/.jsonl, summary.json/.csv, sweep_METRIC.png",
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

    _score_parser(sub)

    report = sub.add_parser("report", help="PNG figures in the paper's layout (needs [report])")
    report.add_argument("--out", type=args_t.out_dir, required=True, help="folder for the PNGs")
    report.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")

    view = sub.add_parser("view", help="open a recording (native viewer, or how to serve it)")
    view.add_argument("file", type=args_t.rrd_file, help="a .rrd file")

    return parser


def _score_parser(sub: argparse._SubParsersAction) -> None:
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
    score.add_argument("--seed", type=args_t.seed, default=0, help="base seed (default 0)")
    score.add_argument(
        "--tolerance",
        type=args_t.tolerance,
        default=1.0,
        help="success tolerance of tracking and step [deg] (default 1)",
    )
    score.add_argument(
        "--out",
        type=args_t.out_dir,
        required=True,
        help="folder for scorecard.json/.md/.png and variants.csv/.jsonl",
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


def _values(args: argparse.Namespace) -> dict[str, object]:
    """``--set NAME=VALUE`` (and ``--payload-mass``) as parameter values."""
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
    if args.payload_mass is not None:
        if "payload_mass" in values:
            raise ValueError("give the payload mass once (--payload-mass or --set payload_mass)")
        values["payload_mass"] = args.payload_mass
    return values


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
    output.write_run(done, args.json, args.npz, rrd_path=args.rrd)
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

    if args.file is not None:
        if args.scenario or args.grid or args.range or args.samples or args.fault:
            raise ValueError(
                "give either --file or the scenario with --grid/--range/--samples/--fault"
            )
        return read_sweep_file(args.file)
    if args.scenario is None:
        raise ValueError("give a scenario (or --file)")
    grid: dict[str, tuple[float, ...]] = {}
    for item in args.grid:
        name, _, values = item.partition("=")
        name = name.strip()
        try:
            grid[name] = tuple(parse_param(name, v) for v in values.split(",") if v.strip())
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
        faults=tuple(args.fault),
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
    import json as _json

    from twin.cli.progress import ProgressBar
    from twin.scenarios.registry import get_scenario
    from twin.sim.contract import ControllerError
    from twin.sweeps.ray_engine import RayEngineError
    from twin.sweeps.run import run_sweep

    try:
        spec = _sweep_spec(args)
    except ValueError as err:
        return _fail_usage("sweep", str(err))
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
            summary = run_sweep(spec, args.out, progress=bar, engine=engine)
    except (ControllerError, ValueError) as err:  # a controller or a model refused at run time
        return _fail_usage("sweep", str(err))
    except RayEngineError as err:  # Ray lost a chunk for good (worker/node deaths)
        print(f"twin sweep: error: {err}", file=sys.stderr)
        return 1
    finally:
        if engine is not None:
            engine.close()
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
    files = ["variants.csv", "variants.jsonl", "summary.json", "summary.csv"]
    files += [p.name for p in pictures or ()]
    print(f"wrote {args.out}/{', '.join(files)} ({time.perf_counter() - start:.1f} s)")
    if pictures is None:
        print(
            "twin sweep: note: no PNGs, they need matplotlib: pip install -e '.[report]'",
            file=sys.stderr,
        )
    if summary["failures"]:
        print(_json.dumps(summary["failures"][:5]))
    return 0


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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    args = build_parser().parse_args(argv)
    handlers = {
        "list": _list,
        "run": _run,
        "reproduce": _reproduce,
        "report": _report,
        "sweep": _sweep,
        "score": _score,
        "view": _view,
    }
    return handlers[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
