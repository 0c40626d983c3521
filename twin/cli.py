"""The ``twin`` command line.  Bad usage exits 2 with one line naming the argument."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from twin.config import PlantConfig, ideal_config
from twin.log import PhysicsError


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Prints ``prog: error: message`` and exits 2."""
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` parser with its subcommands."""
    parser = _Parser(prog="twin", description="Digital twin of the passive-jointed arm.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    demo = sub.add_parser("demo", help="steer the free elbow open loop, lock it; print a summary")
    demo.add_argument("--duration", type=_positive_float, default=2.0, help="seconds (default 2)")
    demo.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    demo.add_argument(
        "--ideal", action="store_true", help="ideal sensors, exact torque, no friction"
    )
    return parser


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
    handlers = {"demo": _demo}
    return handlers[args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
