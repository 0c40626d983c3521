"""``twin reproduce`` and ``twin report``: every paper scenario, judged or drawn."""

from __future__ import annotations

import argparse
import sys

from twin.cli.exits import fail_usage


def reproduce_command(args: argparse.Namespace) -> int:
    """``twin reproduce``: every paper scenario, then the claims table."""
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
    if args.out is not None:
        output.print_wrote([p.name for p in output.reproduce_files(args.out)], args.out)
    return 0


def report_command(args: argparse.Namespace) -> int:
    """``twin report --out DIR``: the paper's figures as PNGs."""
    try:
        from twin.viz.report import require_matplotlib, write_report

        require_matplotlib()  # before the simulation, not after it
    except ImportError as err:
        return fail_usage("report", str(err))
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
