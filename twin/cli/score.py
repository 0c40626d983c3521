"""``twin score``: the robustness scorecard of controllers (docs/score.md)."""

from __future__ import annotations

import argparse
import time

from twin.cli.common import plant_values, set_values
from twin.cli.exits import print_failed_runs, refuse


def score_command(args: argparse.Namespace) -> int:
    """``twin score``: runs the battery, prints and writes the scorecard."""
    from twin.cli.output import print_wrote
    from twin.cli.progress import ProgressBar
    from twin.plant.arm import load_arm
    from twin.scenarios.registry import get_scenario
    from twin.score.battery import success_rule
    from twin.score.card import markdown, write_card
    from twin.score.run import SCORE_CONTROLLERS, check_battery, run_battery
    from twin.sim.contract import ControllerError
    from twin.sweeps.run import first_traced

    controllers = args.controller or list(SCORE_CONTROLLERS)
    kind = get_scenario(args.scenario).kind
    try:
        plant, values = plant_values(args), set_values(args)
        arm = load_arm(args.arm)
        check_battery(controllers, args.scenario, args.tolerance, values, arm)
    except ValueError as err:
        return refuse("score", err, args.debug)
    rule = success_rule(kind, args.tolerance, arm)
    print(f"success ({args.scenario}): {rule.text}", flush=True)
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
                arm=args.arm,
                values=values,
            )
    except (ValueError, ControllerError) as err:
        return refuse("score", err, args.debug)
    paths = write_card(args.out, card, rows)
    print(markdown(card), end="")
    note = f"{len(rows)} runs, {time.perf_counter() - start:.1f} s"
    print_wrote([p.name for p in paths], args.out, note)
    failures = [r for r in rows if r["failed"]]
    print_failed_runs("score", failures, len(rows), first_traced(rows))
    return 0
