"""Run one scenario and write its Rerun recording.

Usage: python scripts/record_scenario.py SCENARIO OUT.rrd [--controller smc|ctc|pd|none]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from twin.cli.output import write_rrd
from twin.scenarios.registry import SCENARIOS
from twin.scenarios.runs import run_scenario


def main() -> None:
    """Parses the arguments, runs the scenario, writes the recording."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", choices=list(SCENARIOS))
    parser.add_argument("out", type=Path, help="the .rrd file to write")
    parser.add_argument("--controller", help="controller (default: the scenario's set)")
    args = parser.parse_args()
    write_rrd(args.out, args.scenario, run_scenario(args.scenario, args.controller))


if __name__ == "__main__":
    main()
