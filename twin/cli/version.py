"""``twin --version``: the package's version and those of MuJoCo and numpy, one line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import metadata
from typing import Any

#: The distribution that installs ``twin`` (``[project] name`` in pyproject.toml).
DISTRIBUTION = "passive-arm-twin"


def installed(distribution: str) -> str:
    """The installed version of ``distribution``, or ``not installed``."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"


def version_line() -> str:
    """E.g. ``twin 0.1.0 (mujoco 4.1.0, numpy 2.4.6)``, read from the installed metadata."""
    deps = ", ".join(f"{name} {installed(name)}" for name in ("mujoco", "numpy"))
    return f"twin {installed(DISTRIBUTION)} ({deps})"


class VersionAction(argparse.Action):
    """``--version``: prints :func:`version_line` on stdout and exits 0.

    Unlike argparse's ``version`` action the line is read only when asked for, and never
    wrapped to the terminal's width.
    """

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS) -> None:
        super().__init__(
            option_strings,
            dest=dest,
            default=argparse.SUPPRESS,
            nargs=0,
            help="print the versions of twin, MuJoCo and numpy, and exit",
        )

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        """Prints the line and exits 0 (``SystemExit``, as ``--help`` does)."""
        sys.stdout.write(version_line() + "\n")
        parser.exit(0)
