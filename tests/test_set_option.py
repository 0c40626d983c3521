"""``--set NAME=VALUE`` on every command that runs the twin: one option, one parser.

``twin score`` and ``twin sweep`` take it as the base of their runs (under the criteria's
and the grid's values) and record it in their outputs; errors name the subcommand.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from twin.cli.main import main
from twin.cli.parser import build_parser
from twin.plant.nominal import NOMINAL
from twin.score.run import jobs


def _twin(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)


def _rows(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.parametrize("command", ["run", "export-log", "sweep", "score", "replay", "calibrate"])
def test_every_running_command_has_the_one_set_option(command):
    """The same option (``twin.cli.parser.set_option``) on each: its help says how it combines."""
    sub = build_parser().command_parser(argparse.Namespace(command=command))
    action = sub._option_string_actions["--set"]
    assert action.metavar == "NAME=VALUE" and action.default == []
    assert "ctrl.NAME" in action.help and "--plant" in action.help
    assert "--set" in sub._option_string_actions["--plant"].help  # under --set: now true


def test_unknown_arguments_are_refused_by_the_subcommand(capsys):
    assert main(["score", "--quick", "--bogus", "1", "--out", "o"]) == 2
    assert capsys.readouterr().err == "twin score: error: unrecognized arguments: --bogus 1\n"


def test_sweep_set_is_the_base_under_the_grid_and_recorded(tmp_path):
    grid = ["sweep", "tracking", "--controller", "smc", "--duration", "0.3"]
    plain = _twin(*grid, "--grid", "payload_mass=0,0.9", "--out", str(tmp_path / "plain"))
    assert plain.returncode == 0, plain.stderr
    based = _twin(*grid, "--grid", "payload_mass=0,0.9", "--set", "ctrl.lam=20",
                  "--set", "payload_mass=0.5", "--out", str(tmp_path / "set"))  # fmt: skip
    assert based.returncode == 0, based.stderr
    before, after = _rows(tmp_path / "plain/variants.jsonl"), _rows(tmp_path / "set/variants.jsonl")
    assert [r["payload_mass"] for r in after] == [0, 0.9]  # the grid's value wins over --set's
    assert all(r["ctrl.lam"] == 20 for r in after)  # the base, in every row
    for a, b in zip(before, after, strict=True):
        assert a["rms_error_deg"] != b["rms_error_deg"]  # lambda 20, not the default 10
    header = (tmp_path / "set/variants.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["variant", "controller", "ctrl.lam", "payload_mass"]
    spec = json.loads((tmp_path / "set/manifest.json").read_text())["spec"]
    assert spec["base"] == {"ctrl.lam": 20, "payload_mass": 0.5}
    assert "base" not in json.loads((tmp_path / "plain/manifest.json").read_text())["spec"]


def test_score_set_is_the_base_under_the_criteria_and_recorded(tmp_path, small_battery):
    small_battery()  # every criterion and part at its first level: 16 runs a card, not 48
    argv = ["score", "--quick", "--controller", "smc", "--scenario", "step"]
    assert main([*argv, "--out", str(tmp_path / "plain")]) == 0
    assert main([*argv, "--set", "ctrl.lam=20", "--out", str(tmp_path / "set")]) == 0
    card = json.loads((tmp_path / "set/scorecard.json").read_text())
    assert card["base"] == {"ctrl.lam": 20}
    assert "base" not in json.loads((tmp_path / "plain/scorecard.json").read_text())
    assert "`--set` values: ctrl.lam = 20" in (tmp_path / "set/scorecard.md").read_text()
    before, after = _rows(tmp_path / "plain/variants.jsonl"), _rows(tmp_path / "set/variants.jsonl")
    assert len(after) == 16 and all(r["ctrl.lam"] == 20 for r in after)
    assert "ctrl.lam" not in before[0]
    assert "ctrl.lam" in (tmp_path / "set/variants.csv").read_text().splitlines()[0]
    for a, b in zip(before, after, strict=True):
        assert a["hold_error_deg"] != b["hold_error_deg"]  # every run: another with lambda 20


def test_a_criterion_value_wins_over_the_set_base():
    base = {"payload_mass": 0.3, "ctrl.lam": 20}
    todo = jobs("tracking", quick=True, seed=0, values=base, plant={"payload_mass": 0.1})
    for j in todo:
        assert j.values["ctrl.lam"] == 20
        want = j.level * NOMINAL.m2 if j.criterion == "payload" else 0.3  # over the plant's
        assert j.values["payload_mass"] == pytest.approx(want)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["score", "--set", "ctrl.nosuch=1"], "no controller of the run takes keyword 'nosuch'"),
        (["score", "--set", "ctrl.lam=0"], "lambda must be finite and > 0"),
        (["score", "--set", "seed=3"], "give --seed"),
        (["score", "--set", "payload_mass"], "expected NAME=VALUE"),
        (["sweep", "tracking", "--grid", "q0=0", "--set", "seed=3"], "give --seed"),
        (["sweep", "tracking", "--grid", "q0=0", "--set", "ctrl.nosuch=1"], "'nosuch'"),
        (["sweep", "tracking", "--grid", "q0=0", "--set", "mass=1"], "unknown parameter 'mass'"),
    ],
)
def test_a_bad_set_is_one_line_naming_the_subcommand(tmp_path, argv, needle):
    proc = _twin(*argv, "--out", str(tmp_path / "o"))
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"twin {argv[0]}: error: ") and needle in line, line
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_export_log_records_its_set_values_in_the_log(tmp_path):
    """A rig log says what plant made it: the --set values, as given, in its metadata."""
    from twin.rig.logs import read_log

    out = tmp_path / "rig.csv"
    argv = ["export-log", "tracking", "--set", "payload_mass=0.3", "--set",
            "friction_coulomb=0.6", "--duration", "0.05", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert read_log(out).metadata["set"] == "payload_mass=0.3 friction_coulomb=0.6"
    assert main(["export-log", "tracking", "--duration", "0.05", "--out", str(out)]) == 0
    assert "set" not in read_log(out).metadata  # none given: no line
