"""``twin --version``: one line, the package's, MuJoCo's and numpy's versions (issue 17)."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata

import mujoco
import numpy as np

from twin.cli.version import installed, version_line


def test_version_line_names_the_running_mujoco_and_numpy():
    line = version_line()
    deps = f"mujoco {mujoco.__version__}, numpy {np.__version__}"
    assert line == f"twin {metadata.version('passive-arm-twin')} ({deps})"
    assert "\n" not in line


def test_twin_version_prints_the_line_and_exits_0():
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "--version"], capture_output=True, text=True, check=False
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, version_line() + "\n", "")


def test_a_distribution_not_installed_is_named_so():
    assert installed("no-such-distribution-of-twin") == "not installed"
