"""The ``twin`` command line: exit codes and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from twin.cli import main


def test_demo_runs_and_prints_summary(capsys):
    assert main(["demo", "--duration", "1.2"]) == 0
    out = capsys.readouterr().out
    assert "samples: 3480 at 2900 Hz" in out
    assert "brake_engage" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--duration", "0"],
        ["demo", "--duration", "-1"],
        ["demo", "--duration", "nan"],
        ["demo", "--seed", "-2"],
        ["dmeo"],
        [],
    ],
)
def test_bad_usage_exits_2_with_one_line(argv):
    proc = subprocess.run([sys.executable, "-m", "twin.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
