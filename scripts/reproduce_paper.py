"""Reproduce the paper: every scenario, the claims table, logs and recordings into a folder.

Usage: python scripts/reproduce_paper.py OUT_DIR [--seed N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from twin.cli.output import write_reproduce
from twin.scenarios.reproduce import format_claims, reproduce


def main() -> None:
    """Parses the arguments, runs the reproduction, writes it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="output folder (created)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args()
    rep = reproduce(seed=args.seed)
    write_reproduce(rep, args.out, args.out / "claims.json")
    print(format_claims(rep["json"]["claims"]))


if __name__ == "__main__":
    main()
