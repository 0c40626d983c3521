"""Progress: the library's (done, total, note) callbacks and the bars they drive."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

import twin.cli.progress as progress_mod
import twin.scenarios.reproduce as reproduce_mod
from twin.cli.main import main
from twin.cli.progress import ProgressBar
from twin.scenarios.runs import RunFailure, ScenarioRuns, run_scenario, simulated_seconds
from twin.sweeps.run import run_sweep
from twin.sweeps.spec import SweepSpec


class Calls(list):
    def __call__(self, done, total, note=""):
        self.append((done, total, note))


def _climbs_to_its_total(calls):
    dones = [c[0] for c in calls]
    assert dones == sorted(dones)  # never back
    assert len({c[1] for c in calls}) == 1  # one total, known from the first call
    assert calls[-1][0] == calls[-1][1]  # ends exactly on it


def test_bar_advances_to_its_total(monkeypatch):
    """Whole units, never back, ends on the total: read from what the bar is given."""
    made = []

    class Recorder:  # stands in for the tqdm-backed Bar: what ProgressBar hands it
        def __init__(self, total, desc, unit, *, enabled=None, delay=0.0):
            self.total, self.updates, self.notes = total, [], []
            made.append(self)

        def update(self, done):
            self.updates.append(done)

        def note(self, text):
            self.notes.append(text)

        def close(self):
            self.closed = True

    monkeypatch.setattr(progress_mod, "Bar", Recorder)
    bar = ProgressBar("twin sweep tracking", "variant", enabled=True)
    for done in (0, 0.4, 3.7, 3.2, 9.99, 10):
        bar(done, 10.0, "1 failed")
    bar.close()
    (rec,) = made  # one bar, made at the first call
    assert rec.total == 10 and isinstance(rec.total, int)  # 10/10, not 10.0/10
    assert rec.updates == [3, 6, 1]  # 3.7 -> 3, 3.2 never back, 9.99 -> 9, 10 the total
    assert all(isinstance(u, int) for u in rec.updates)  # whole units only
    assert rec.notes == ["1 failed"] and rec.closed  # the note once, as it did not change


def _counters(err: str) -> list[str]:
    """The ``n/total`` counters of a rendered tqdm bar (its rate and times left out)."""
    return re.findall(r"(\S+)/10\b", err)


def test_the_rendered_bar_shows_whole_counts_and_the_note(capsys):
    bar = ProgressBar("twin sweep tracking", "variant", enabled=True)
    for done in (0, 0.4, 3.7, 3.2, 9.99, 10):
        bar(done, 10, "1 failed")
    bar.close()
    err = capsys.readouterr().err
    counters = _counters(err)  # only the counter field: rates and elapsed times vary
    assert counters and counters[-1] == "10" and "100%" in err and "1 failed" in err
    assert all(c.isdigit() for c in counters), counters  # whole units only


def test_bar_is_silent_when_stderr_is_not_a_terminal(capsys):
    with ProgressBar("twin run tracking", "s") as bar:  # capsys: stderr is not a terminal
        bar(2.0, 4.0, "tracking: smc")
        bar(4.0, 4.0, "tracking: smc")
    assert capsys.readouterr().err == ""


def test_run_scenario_reports_simulated_seconds():
    calls = Calls()
    run_scenario("tracking", duration=1.2, progress=calls)
    _climbs_to_its_total(calls)
    assert calls[-1][:2] == (2.4, 2.4)  # smc and ctc, 1.2 s each
    assert [c[0] for c in calls] == pytest.approx([1.0, 1.2, 2.2, 2.4])  # per second + ends
    assert [c[2] for c in calls] == ["tracking: smc"] * 2 + ["tracking: ctc"] * 2


def test_payload_progress_counts_its_batch_once():
    """The nominal twin runs in the payload run's batch, in lock step: no extra seconds."""
    calls = Calls()
    run_scenario("payload", ["smc"], duration=1.0, progress=calls)
    _climbs_to_its_total(calls)
    assert calls[-1][1] == simulated_seconds("payload", ["smc"], duration=1.0) == 1.0
    assert [c[:2] for c in calls] == [(1.0, 1.0), (1.0, 1.0)]  # the engine's second, the end


def test_reproduce_reports_every_scenario_on_one_total(monkeypatch):
    names = reproduce_mod.PAPER_SCENARIOS

    def fake(name, *, seed, progress):  # each scenario's runs report their own total
        total = simulated_seconds(name)
        progress(total / 2, total, f"{name}: smc")
        progress(total, total, f"{name}: smc")
        failure = RunFailure("smc", None) if name == names[-1] else None  # stop before claims
        return ScenarioRuns(name, {}, failure)

    monkeypatch.setattr(reproduce_mod, "run_scenario", fake)
    calls = Calls()
    reproduce_mod.reproduce(progress=calls)
    _climbs_to_its_total(calls)
    assert calls[-1][1] == sum(simulated_seconds(n) for n in names)
    assert [c[2] for c in calls[::2]] == [f"{n}: smc" for n in names]


def test_sweep_reports_variants_and_failures(tmp_path):
    calls = Calls()
    spec = SweepSpec(scenario="tracking", controllers=("smc", "ctc"),
                     grid={"payload_mass": (0.0, 0.5, 0.9)}, duration=1.1, chunk=2)  # fmt: skip
    run_sweep(spec, tmp_path, progress=calls, pictures=False)
    _climbs_to_its_total(calls)
    assert calls[-1] == (3, 3, "0 failed")
    dones = [c[0] for c in calls]
    assert 2 in dones and any(0 < d < 2 for d in dones)  # chunk ends, and inside a chunk


def test_sweep_command_draws_a_bar_on_a_terminal(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(progress_mod, "interactive", lambda: True)
    argv = ["sweep", "tracking", "--controller", "smc", "--grid", "payload_mass=0,0.5",
            "--duration", "0.1", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "twin sweep tracking" in err and "2/2" in err and "0 failed" in err


def test_commands_write_no_progress_when_stderr_is_not_a_terminal(tmp_path):
    run = subprocess.run(  # 5 s: a long run, which printed one line per simulated second
        [sys.executable, "-m", "twin", "run", "tracking", "--controller", "smc",
         "--duration", "5"], capture_output=True, text=True, check=True,
    )  # fmt: skip
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wall time"), run.stderr
    sweep = subprocess.run(
        [sys.executable, "-m", "twin", "sweep", "tracking", "--controller", "smc", "--grid",
         "payload_mass=0,0.5", "--duration", "0.2", "--out", str(tmp_path)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert sweep.stderr == ""
    assert "sweep_rms_error_deg.png" in sweep.stdout
