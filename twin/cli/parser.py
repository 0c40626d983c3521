"""The ``twin`` parser: every subcommand's arguments (the handlers are ``twin.cli.main``'s).

Argument types (each rejects bad input with one line) are in ``twin.cli.args``; the options
several commands share are :func:`controller_option`, :func:`set_option`,
:func:`fault_option` and :func:`plant_option`.
"""

from __future__ import annotations

import argparse

from twin.cli import args as args_t
from twin.cli.args import Parser
from twin.cli.version import VersionAction

#: The fraction of each log's end that ``twin calibrate`` leaves out of the fit by default.
HOLDOUT = 0.25


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with its subcommands."""
    parser = Parser(prog="twin", description="Digital twin of the passive-jointed arm.")
    parser.add_argument("--version", action=VersionAction)
    debug_option(parser)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    sub.add_parser("list", help="scenarios and controllers, one line each")

    _run_parser(sub)
    _reproduce_parser(sub)
    _sweep_parser(sub)
    _score_parser(sub)
    _export_log_parser(sub)
    _replay_parser(sub)
    _calibrate_parser(sub)
    _report_parser(sub)
    _arm_parser(sub)
    from twin.cli.sil import add_parsers

    add_parsers(sub)
    view = sub.add_parser("view", help="open a recording (native viewer, or how to serve it)")
    view.add_argument("file", type=args_t.rrd_file, help="a .rrd file")
    return parser


def debug_option(parser: argparse.ArgumentParser, command: bool = False) -> None:
    """``--debug``: the whole traceback of a failure (``twin --debug CMD`` or ``CMD --debug``).

    Without it a controller's failure shows its one line and the frames in the user's own
    files only (``twin.sim.trace``), and any other error its one line.  On a subcommand
    (``command``) the option has no default, so it does not undo ``twin --debug CMD``.
    """
    parser.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS if command else False,
        help="on a failure, print the whole traceback (the twin's frames too); without it a "
        "controller's failure shows the frames in your own files only",
    )


def arm_option(
    parser: argparse.ArgumentParser,
    default: str | None = "paper",
    what: str = "default: the arm each log's metadata names",
) -> None:
    """``--arm NAME|FILE``: a shipped arm (twin list) or a description file (docs/arms.md)."""
    what = "default paper" if default else what
    parser.add_argument(
        "--arm",
        default=default,
        metavar="NAME|FILE",
        help=f"the arm: a shipped one (twin list) or a description file (docs/arms.md); {what}",
    )


def _run_parser(sub: argparse._SubParsersAction) -> None:
    from twin.scenarios.registry import SCENARIOS

    run = sub.add_parser("run", help="run one scenario and print its metrics")
    run.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    controller_option(run)
    set_option(run, "over the --plant file's values")
    fault_option(run)
    plant_option(run, "--set overrides them")
    arm_option(run)
    run.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    run.add_argument("--payload-mass", type=args_t.mass, help="same as --set payload_mass=KG")
    run.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    run.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    run.add_argument(
        "--controller-timeout",
        type=args_t.duration,
        metavar="S",
        help="end the run as a controller failure when one call takes longer than S seconds "
        "(default: no limit)",
    )
    run.add_argument(
        "--target",
        type=args_t.target,
        action="append",
        default=[],
        metavar="JOINT=DEG",
        help="step/position: a joint's final target [deg], repeatable (the paper's arm: "
        "elbow for step and position, shoulder for position)",
    )
    run.add_argument("--target-elbow", type=args_t.angle, help="same as --target elbow=DEG")
    run.add_argument("--target-shoulder", type=args_t.angle, help="same as --target shoulder=DEG")
    run.add_argument("--json", type=args_t.json_out, help="write the metrics as JSON")
    run.add_argument("--npz", type=args_t.npz_out, help="write the full log as .npz")
    run.add_argument("--rrd", type=args_t.rrd_out, help="write a Rerun recording (.rrd)")
    debug_option(run, command=True)


def overwrite_option(parser: argparse.ArgumentParser, kind: str) -> None:
    """``--overwrite``: write into an ``--out`` folder that holds results of another kind."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help=f"write into an --out folder that is not empty and holds no {kind} "
        "(its other files are kept; a folder of its own kind is always rewritten)",
    )


def _reproduce_parser(sub: argparse._SubParsersAction) -> None:
    rep = sub.add_parser("reproduce", help="run every paper scenario and judge the claims")
    rep.add_argument(
        "--out", type=args_t.out_dir, help="folder for logs (.npz), recordings (.rrd), claims"
    )
    rep.add_argument("--json", type=args_t.json_out, help="write scenarios and claims as JSON")
    rep.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    overwrite_option(rep, "reproduction")


def _arm_parser(sub: argparse._SubParsersAction) -> None:
    arm = sub.add_parser(
        "arm", help="check an arm description, print it, write its MJCF (docs/arms.md)"
    )
    arm.add_argument("arm", metavar="NAME|FILE", help="a shipped arm (see twin list) or a .toml")
    arm.add_argument(
        "--mjcf", type=args_t.xml_out, help="write the generated model (robot + scene) as MJCF"
    )
    arm.add_argument("--json", type=args_t.json_out, help="write the summary as JSON")


def _report_parser(sub: argparse._SubParsersAction) -> None:
    report = sub.add_parser("report", help="PNG figures in the paper's layout (needs [report])")
    report.add_argument("--out", type=args_t.out_dir, required=True, help="folder for the PNGs")
    report.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    overwrite_option(report, "report")


def _sweep_parser(sub: argparse._SubParsersAction) -> None:
    from twin.scenarios.registry import SCENARIOS

    sweep = sub.add_parser("sweep", help="grid / Monte Carlo robustness sweep (batched)")
    sweep.add_argument(
        "scenario", nargs="?", choices=list(SCENARIOS), help="scenario (or give --file)"
    )
    sweep.add_argument("--file", type=args_t.toml_file, help="sweep description (TOML)")
    controller_option(sweep)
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
    set_option(
        sweep,
        "the base of every variant, over the --plant file's: a --grid or --range value of "
        "the same name wins; seed: give --seed",
    )
    fault_option(sweep)
    plant_option(sweep, "--set, then grid and range values override them")
    arm_option(sweep, default=None, what="default: the sweep file's, else paper")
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
    debug_option(sweep, command=True)


def _score_parser(sub: argparse._SubParsersAction) -> None:
    from twin.score.battery import TOLERANCE_DEG

    score = sub.add_parser("score", help="robustness scorecard of controllers (batched)")
    controller_option(score, default="smc, ctc, pd")
    score.add_argument(
        "--scenario",
        choices=["tracking", "step", "position"],
        default="tracking",
        help="the scenario judged (default tracking)",
    )
    score.add_argument(
        "--quick", action="store_true", help="fewer levels and repeats, same criteria (CI)"
    )
    set_option(
        score,
        "the base of every run, over the --plant file's: a criterion's own value of the "
        "same name wins (e.g. payload_mass under the payload criterion); seed: give --seed",
    )
    plant_option(score, "--set, then a criterion's own values override them")
    arm_option(score)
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
    overwrite_option(score, "scorecard")
    debug_option(score, command=True)


def _export_log_parser(sub: argparse._SubParsersAction) -> None:
    from twin.scenarios.registry import SCENARIOS

    exp = sub.add_parser("export-log", help="run a scenario once, write its rig log (v2)")
    exp.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    exp.add_argument(
        "--controller", metavar="SPEC", help="one controller (default: the scenario's first)"
    )
    set_option(exp, "over the --plant file's values")
    plant_option(exp, "--set overrides them")
    arm_option(exp)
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
    debug_option(exp, command=True)


def controller_option(parser: argparse.ArgumentParser, default: str = "the scenario's set") -> None:
    """``--controller SPEC`` (repeatable); ``default`` words the help's default."""
    parser.add_argument(
        "--controller",
        action="append",
        metavar="SPEC",
        help="a built-in name (smc, ctc, pd, none, pulse), package.module:Class or "
        f"path/to/file.py:Class (repeat for several; default: {default})",
    )


def fault_option(parser: argparse.ArgumentParser) -> None:
    """``--fault NAME@START[+DURATION]`` (repeatable), a scheduled fault of every run."""
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME@START[+DURATION]",
        help="a scheduled fault, NAME[:JOINT][=VALUE]@START[+DURATION] in seconds, e.g. "
        "motor_loss@2.0, tach_dropout@1.0+0.5, encoder_stuck:elbow@1 (repeat; see twin list)",
    )


def set_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--set NAME=VALUE`` (repeatable): a run parameter or a controller keyword ``ctrl.NAME``.

    The one ``--set`` of every command that runs the twin; its values are parsed and
    checked by :func:`twin.cli.common.set_values`, the same for every command.

    Args:
        parser: The subcommand's parser.
        what: How the values combine on this command, for the help.
    """
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter, as in sweeps (payload_mass, friction_coulomb, q0, seed, "
        f"ctrl.NAME, ...; repeat): {what}",
    )


def plant_option(
    parser: argparse.ArgumentParser, over: str = "--set and swept values override them"
) -> None:
    """``--plant FILE``: a plant file (docs/plant-file.md), the base of every run's values.

    Args:
        parser: The subcommand's parser.
        over: What overrides the file's values on this command, for the help.
    """
    parser.add_argument(
        "--plant",
        type=args_t.plant_file,
        metavar="FILE",
        help="a plant file (twin calibrate --out; docs/plant-file.md): its values are the "
        f"base of every run, {over}",
    )


def _logs_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "logs", nargs="+", type=args_t.log_file, metavar="LOG", help="rig logs (.csv or .npz)"
    )


def _log_command_options(parser: argparse.ArgumentParser) -> None:
    """The options ``twin replay`` and ``twin calibrate`` share."""
    set_option(
        parser,
        "over the --plant file's values; here plant values, z0 q0 zd0 qd0 and seed only "
        "(the replay is open loop: no ctrl.NAME, no fault)",
    )
    plant_option(parser, "--set overrides them")
    parser.add_argument(
        "--seed", type=args_t.seed, default=0, help="seed of the twin's sensor noise (0)"
    )
    parser.add_argument("--json", type=args_t.json_out, help="write the comparison as JSON")
    parser.add_argument(
        "--rrd", type=args_t.rrd_out, help="write a Rerun recording: rig and twin overlaid"
    )


def _replay_parser(sub: argparse._SubParsersAction) -> None:
    """``twin replay LOG ... [--set] [--plant] [--seed] [--json] [--rrd]``."""
    rep = sub.add_parser(
        "replay", help="drive the twin open loop with rig logs, compare its sensors with the rig's"
    )
    _logs_argument(rep)
    _log_command_options(rep)
    arm_option(rep, default=None)


def _calibrate_parser(sub: argparse._SubParsersAction) -> None:
    """``twin calibrate LOG ... --fit NAME[,NAME] [--holdout F] [--out plant.toml] ...``."""
    from twin.calibration.fittable import FITTABLE

    cal = sub.add_parser("calibrate", help="fit plant parameters to rig logs (simulation error)")
    _logs_argument(cal)
    arm_option(cal, default=None)
    cal.add_argument(
        "--fit",
        required=True,
        metavar="NAME[,NAME...]",
        help=f"parameters to fit: {', '.join(FITTABLE)}, and any arm's link<i>.mass_scale, "
        "link<i>.inertia_scale, link<i>.com_scale, <joint>.friction_coulomb, "
        "<joint>.friction_viscous",
    )
    cal.add_argument(
        "--holdout",
        type=args_t.fraction,
        default=HOLDOUT,
        help=f"fraction of each log's end kept out of the fit for validation ({HOLDOUT:g})",
    )
    _log_command_options(cal)
    cal.add_argument(
        "--out",
        dest="plant_out",
        type=args_t.plant_out,
        metavar="FILE",
        help="write the calibrated plant (.toml) for --plant",
    )
