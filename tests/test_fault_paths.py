"""Faults and delays on every path: ``twin run``, JSON, logs, recordings, sweeps, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from rerun.chunk import RrdReader

from twin.cli.main import main
from twin.rig.faults import FAULTS, SYNTAX
from twin.scenarios.runs import run_scenario
from twin.sweeps.run import run_chunk, run_sweep
from twin.sweeps.spec import SweepSpec, read_sweep_file


def test_run_writes_faults_into_json_log_and_recording(tmp_path, capsys):
    js, npz, rrd = tmp_path / "f.json", tmp_path / "f.npz", tmp_path / "f.rrd"
    argv = ["run", "step", "--duration", "0.3", "--fault", "motor_loss@0.1",
            "--fault", "tach_dropout@0.05+0.1", "--json", str(js), "--npz", str(npz),
            "--rrd", str(rrd)]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads(js.read_text())["results"]["smc"]
    assert metrics["faults"] == [
        {"fault": "motor_loss@0.1", "start_s": 0.1, "end_s": None},
        {"fault": "tach_dropout@0.05+0.1", "start_s": 0.05, "end_s": 0.15},
    ]
    assert "missed_samples" not in metrics  # no overruns in this run
    data = np.load(npz)
    kinds = list(data["smc/event_kind"])
    assert kinds.count("fault_start") == 2 and kinds.count("fault_end") == 1
    assert np.all(data["smc/u_applied"][data["smc/t"] >= 0.1 - 1e-12] == 0.0)
    texts = []
    for chunk in RrdReader(rrd).store().stream():
        if chunk.entity_path == "/smc/events" and not chunk.is_static:
            texts += [t[0] for t in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert "smc: fault_start motor_loss@0.1" in texts
    assert "smc: fault_start tach_dropout@0.05+0.1" in texts
    assert "smc: fault_end tach_dropout@0.05+0.1" in texts


def test_run_without_faults_has_no_fault_keys(tmp_path):
    js = tmp_path / "c.json"
    assert main(["run", "step", "--duration", "0.2", "--json", str(js)]) == 0
    metrics = json.loads(js.read_text())["results"]["smc"]
    assert "faults" not in metrics and "missed_samples" not in metrics  # paper JSON unchanged


def test_overruns_and_loop_overrun_report_missed_samples(tmp_path):
    done = run_scenario("step", duration=0.2, values={"overrun_probability": 0.1})
    assert done.runs["smc"].metrics["missed_samples"] > 0
    done = run_scenario("step", duration=0.2, faults=["loop_overrun@0.1+0.01"])
    assert done.runs["smc"].metrics["missed_samples"] == 15  # 29 samples, every other


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "step", "--fault", "motorloss@1"], "unknown fault 'motorloss'"),
        (["run", "step", "--fault", "motor_loss"], f"expected {SYNTAX}"),
        (["run", "step", "--fault", "motor_loss@1.0+abc"], f"expected {SYNTAX}"),
        (["run", "step", "--fault", "motor_loss@-1"], "START must be a finite time >= 0 s"),
        (["run", "step", "--fault", "encoder_stuck@1"], "needs a joint"),
        (["run", "step", "--fault", "tach_bias@1+1", "--fault", "tach_bias@1.5"], "overlap"),
        (["run", "step", "--set", "fault_start=1"], "no fault to start"),
        (["run", "step", "--set", "fault=motor_loss"], "parameter fault: fault 'motor_loss'"),
        (["run", "step", "--set", "compute_delay=1.5"], "compute_delay must be a whole number"),
        (["run", "step", "--set", "tach_delay=-1"], "tach_delay must be in [0, 1000]"),
        (["run", "step", "--set", "overrun_probability=2"], "overrun_probability must be in"),
        (["sweep", "step", "--range", "compute_delay=0:3", "--samples", "2"], "whole numbers"),
        (["sweep", "step", "--range", "fault=0:3", "--samples", "2"], "fault texts"),
        (["sweep", "step", "--grid", "fault=oops@1"], "unknown fault 'oops'"),
        (["sweep", "step", "--fault", "motor_loss@-2", "--grid", "seed=0,1"], "START must"),
        (["sweep", "step", "--grid", "fault_start=0.1,0.2"], "no fault to start"),
    ],
)
def test_bad_faults_and_delays_exit_2_with_one_line(argv, needle, tmp_path):
    if argv[0] == "sweep":
        argv = [*argv, "--out", str(tmp_path / "o")]
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_faults_in_a_sweep_file_exit_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("scenario = 'step'\nfaults = 'motor_loss@1'\n[grid]\nseed = [0]\n")
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "sweep", "--file", str(path), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "sweep faults must be a list of fault texts" in proc.stderr.strip()


def test_list_names_every_fault_and_the_syntax(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert SYNTAX in out
    for name in FAULTS:
        assert sum(line.split()[0] == name for line in out.splitlines() if line.strip()) == 1


def _same_as_twin_run(rows, scenario, faults, duration):
    for row in rows:
        values = {k: row[k] for k in ("fault", "fault_start", "compute_delay") if k in row}
        single = run_scenario(
            scenario,
            [row["controller"]],
            duration=duration,
            values={**values, "seed": row["variant"]},
            faults=faults,
        )
        metrics = single.runs[row["controller"]].metrics
        assert metrics.get("faults") or not faults
        for key, value in metrics.items():
            assert row[key] == value, key  # bit-identical: same engine, B = 1 vs B = n


def test_sweep_with_faults_equals_twin_run_with_the_same_faults():
    faults = ("motor_loss@0.2",)
    spec = SweepSpec(
        scenario="tracking",
        controllers=("smc",),
        faults=faults,
        grid={"fault": ("none", "tach_dropout@0.05+0.1", "encoder_stuck:elbow@0.1")},
        duration=0.3,
    )
    rows = run_chunk(spec, 0, 3)
    assert [len(r["faults"]) for r in rows] == [1, 2, 2]
    assert rows[0]["rms_error_deg"] != rows[2]["rms_error_deg"]  # the elbow fault acted
    _same_as_twin_run(rows, "tracking", faults, 0.3)


def test_monte_carlo_fault_start_and_payload_twin_equal_twin_run():
    faults = ("motor_loss@0",)
    spec = SweepSpec(
        scenario="payload",
        controllers=("smc",),
        faults=faults,
        samples=2,
        ranges={"fault_start": (0.1, 0.25)},
        duration=0.3,
    )
    rows = run_chunk(spec, 0, 2)
    starts = [r["faults"][0]["start_s"] for r in rows]
    for row, start in zip(rows, starts, strict=True):
        assert start == pytest.approx(row["fault_start"], abs=1 / 2900)  # the next sample
    _same_as_twin_run(rows, "payload", faults, 0.3)


def test_delay_grid_equals_twin_run():
    spec = SweepSpec(
        scenario="step", controllers=("smc",), grid={"compute_delay": (0, 5)}, duration=0.3
    )
    rows = run_chunk(spec, 0, 2)
    assert rows[0]["rms_error_deg"] != rows[1]["rms_error_deg"]
    _same_as_twin_run(rows, "step", (), 0.3)


def test_sweep_file_with_faults_writes_every_file(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text(
        'scenario = "tracking"\ncontrollers = ["smc"]\nduration = 0.2\n'
        'faults = ["motor_loss@0.15"]\n[grid]\nfault = ["none", "tach_bias=0.1@0.05"]\n'
        "fault_start = [0.05, 0.1]\n"
    )
    spec = read_sweep_file(path)
    assert spec.faults == ("motor_loss@0.15",)
    summary = run_sweep(spec, tmp_path / "out")
    assert summary["variants"] == 4
    csv = (tmp_path / "out" / "variants.csv").read_text()
    assert "motor_loss@0.05 tach_bias=0.1@0.05" in csv  # both moved to fault_start = 0.05
    # a text parameter (the fault) is a heatmap axis of its own, in the grid's order
    assert (tmp_path / "out" / "sweep_rms_error_deg.png").stat().st_size > 0


def test_sweep_command_with_fault(tmp_path, capsys):
    argv = ["sweep", "tracking", "--controller", "smc", "--fault", "motor_loss@0.1", "--grid",
            "fault_start=0.05,0.1", "--duration", "0.2", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    rows = [json.loads(line) for line in (tmp_path / "variants.jsonl").read_text().splitlines()]
    assert [r["faults"][0]["fault"] for r in rows] == ["motor_loss@0.05", "motor_loss@0.1"]
