"""twin replay and twin calibrate on logs whose truth is known (tests/calibration_logs.py)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.calibration_logs import DURATION, TRUE, brake_log, free_log
from twin.calibration.fit import fit, fit_length
from twin.calibration.fittable import FITTABLE
from twin.calibration.replay import replay, replay_setup
from twin.cli.main import main
from twin.controllers.base import NoControl
from twin.plant.config import PlantConfig
from twin.rig.compare import COMPARED
from twin.rig.logs import read_log, write_log
from twin.scenarios.plant_file import read_plant
from twin.scenarios.runs import run_scenario
from twin.sim.export import log_from_run
from twin.sim.simulate import simulate


def _twin(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "twin", *argv], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """The two 6 s logs of the perturbed plant, as CSV files."""
    folder = tmp_path_factory.mktemp("rig")
    out = {}
    for name, make in (("free", free_log), ("brake", brake_log)):
        out[name] = folder / f"{name}.csv"
        write_log(out[name], make())
    return out


def test_replay_of_the_twins_own_log_is_exact(tmp_path):
    """Same plant, same seed: the open-loop replay gives the closed-loop run back bit for bit."""
    done = run_scenario("position", ["smc"], duration=1.5, seed=4, values={"payload_mass": 0.2})
    log = log_from_run(next(iter(done.runs.values())).result)
    again = replay("x", log, replay_setup(log, {"payload_mass": 0.2, "seed": 4}))
    assert again.failure is None
    for channel in ("dac", *COMPARED, "brake"):
        assert np.array_equal(getattr(log, channel), getattr(again.twin, channel)), channel


def test_replay_json_contract_and_exit_codes(logs, tmp_path):
    out = tmp_path / "replay.json"
    rrd = tmp_path / "replay.rrd"
    assert main(["replay", str(logs["free"]), str(logs["brake"]), "--json", str(out),
                 "--rrd", str(rrd)]) == 0  # fmt: skip
    body = json.loads(out.read_text())
    assert [g["name"] for g in body["logs"]] == ["free", "brake"]
    assert set(body["channels"]) == set(COMPARED)
    for channel in COMPARED:
        assert set(body["channels"][channel]) == {"nrmse", "max_abs"}
        # the nominal plant is not the rig's: every channel parts from it
        assert body["channels"][channel]["nrmse"] > 0.01
    assert rrd.stat().st_size > 0
    # --set the truth: the encoders agree to about a count (the twin's own tach noise differs)
    assert main(["replay", str(logs["brake"]), "--json", str(out),
                 *[f"--set={k}={v}" for k, v in TRUE.items()]]) == 0  # fmt: skip
    close = json.loads(out.read_text())["channels"]
    assert close["enc_active"]["max_abs"] <= 1 and close["enc_passive"]["max_abs"] <= 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", "ctrl.k=1"], "no controller"),
        (["--set", "payload_mass=-1"], "payload_mass"),
    ],
)
def test_replay_bad_usage_is_one_line_exit_2(logs, argv, message):
    proc = _twin("replay", str(logs["brake"]), *argv)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and message in proc.stderr


def test_a_malformed_log_is_refused_naming_row_and_column(logs, tmp_path):
    bad = tmp_path / "bad.csv"
    lines = logs["brake"].read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("t,"))
    cells = lines[header + 3].split(",")
    cells[1] = "5000"  # a D/A code out of range in data row 3
    lines[header + 3] = ",".join(cells)
    bad.write_text("\n".join(lines) + "\n")
    for command in (["replay"], ["calibrate", "--fit", "payload_mass"]):
        proc = _twin(command[0], str(bad), *command[1:])
        assert proc.returncode == 2
        assert "row 3, column 'dac_shoulder'" in proc.stderr and proc.stderr.count("\n") == 1


def test_a_log_without_start_angles_warns_and_starts_at_zero(tmp_path):
    done = run_scenario("step", ["smc"], duration=0.3)
    log = log_from_run(next(iter(done.runs.values())).result)
    log = dataclasses.replace(log, start={"shoulder": log.start["shoulder"]})  # no q0
    path = tmp_path / "bare.csv"
    write_log(path, log)
    proc = _twin("replay", str(path))
    assert proc.returncode == 0
    assert "no start_elbow_rad metadata" in proc.stderr and "--set q0=RAD" in proc.stderr


def test_calibrate_finds_the_rigs_parameters(logs, tmp_path):
    """The issue's figures: payload within 5 %, Coulomb 10 %, viscous 20 %; we ask tighter.

    The logs' only errors are sensor noise and quantization (the "rig" is a twin), so the
    fit finds the truth to well under 1 %; the latencies to one control period (0.34 ms,
    the brake acts at whole samples) plus one for the lock's detection.
    """
    out, plant = tmp_path / "cal.json", tmp_path / "plant.toml"
    names = ",".join(TRUE)
    code = main(["calibrate", str(logs["free"]), str(logs["brake"]), "--fit", names,
                 "--json", str(out), "--out", str(plant)])  # fmt: skip
    assert code == 0
    body = json.loads(out.read_text())
    got = {k: v["value"] for k, v in body["parameters"].items()}
    assert got["payload_mass"] == pytest.approx(TRUE["payload_mass"], rel=0.05)
    assert got["friction_coulomb"] == pytest.approx(TRUE["friction_coulomb"], rel=0.10)
    assert got["friction_viscous"] == pytest.approx(TRUE["friction_viscous"], rel=0.20)
    for k in ("payload_mass", "friction_coulomb", "friction_viscous", "tach_scale"):
        assert got[k] == pytest.approx(TRUE[k], rel=0.01), k  # measured: < 0.1 %
    assert got["tach_bias"] == pytest.approx(TRUE["tach_bias"], abs=0.2e-3)  # 0.4 count
    for k in ("brake_engage_latency", "brake_release_latency"):
        assert got[k] == pytest.approx(TRUE[k], abs=2 / 2900), k
    assert all(body["parameters"][k]["std"] > 0 for k in TRUE)
    corr = np.array(body["correlation"], dtype=float)
    assert corr.shape == (len(TRUE), len(TRUE)) and np.allclose(np.diag(corr), 1.0)
    for key in ("after", "validation"):  # well below: a tenth of the error before, or less
        for channel in COMPARED:
            before = body["before" if key == "after" else "validation_before"][channel]["nrmse"]
            assert body[key][channel]["nrmse"] < 0.1 * before, (key, channel)
    assert body["warnings"] == []
    # the calibrated plant feeds the other commands: replay --plant gives "after" again
    assert read_plant(plant) == pytest.approx(got)
    again = tmp_path / "again.json"
    assert main(["replay", str(logs["free"]), str(logs["brake"]), "--plant", str(plant),
                 "--json", str(again)]) == 0  # fmt: skip
    assert json.loads(again.read_text())["channels"] == body["after"]


def test_no_information_is_warned_and_the_parameter_kept(tmp_path):
    """A log where the shoulder never moves says nothing about its friction."""
    result = simulate(controller=NoControl(), duration=1.0, brake_engaged=True, seed=1)
    log = log_from_run(result)
    assert not log.enc_active.any()  # the shoulder stood still
    run = replay_setup(log, {})
    found = fit([log], PlantConfig(), [run.initial_state], ["friction_coulomb", "tach_bias"])
    words = " ".join(found.warnings)
    assert "friction_coulomb: the logs carry no information" in words
    assert found.value[0] == found.start[0]  # kept at its start value
    assert np.isnan(found.std[0])


def test_the_fit_sees_only_the_first_part_of_each_log(logs):
    assert fit_length(17400, 0.25) == 13050
    assert fit_length(3, 0.9) == 2  # at least two samples
    assert set(TRUE) <= set(FITTABLE)
    for path in logs.values():  # the 6 s logs, at the rig's rate
        log = read_log(path)
        assert len(log.t) == round(DURATION * log.sample_rate_hz) == 17400


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--fit", "seed"], "not a fitted parameter"),
        (["--fit", "payload_mass,payload_mass"], "twice"),
        (["--fit", "payload_mass", "--holdout", "1"], "[0, 1)"),
        (["--fit", "payload_mass", "--out", "x.json"], ".toml"),
    ],
)
def test_calibrate_bad_usage_is_one_line_exit_2(logs, argv, message):
    proc = _twin("calibrate", str(logs["brake"]), *argv)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and proc.stderr.count("\n") == 1


def test_a_fit_that_makes_the_replay_worse_says_so(tmp_path):
    """The nominal twin's own log already replays to the count; the fit's smooth residual
    (true angle against the middle of a count) still moves the friction a little and the
    count error rises from 0: one warning per channel, not silence."""
    done = run_scenario("coupling", None, duration=2.0)
    path, out = tmp_path / "coupling.csv", tmp_path / "cal.json"
    write_log(path, log_from_run(next(iter(done.runs.values())).result))
    code = main(["calibrate", str(path), "--fit", "friction_coulomb", "--json", str(out)])
    assert code == 0
    body = json.loads(out.read_text())
    assert body["before"]["enc_active"]["nrmse"] == 0.0
    rose = [w for w in body["warnings"] if "the replay error rose" in w]
    assert rose and all(body["after"][w.split(":")[0]]["nrmse"] > 0 for w in rose)


def test_the_jacobian_reuses_the_residual_at_x_with_the_same_bits(logs):
    """After residual(x), jacobian(x) takes the plant at x from it: one replay fewer per log.

    0.3 s of both logs: payload and viscous friction (dynamics) and the tachometer's gain
    (whose exact column needs the rate at x).
    """
    from twin.calibration.fit import Problem, target
    from twin.calibration.replay import start_state

    names = ["payload_mass", "friction_viscous", "tach_scale"]
    rigs = [read_log(logs[k]) for k in ("free", "brake")]
    targets = [target(g, PlantConfig(), start_state(g, {}), 870) for g in rigs]
    x = np.array([0.2, 0.1, 1.01])
    warm = Problem(targets, names)
    r = warm.residual(x)
    jac_warm = warm.jacobian(x, r)
    cold = Problem(targets, names)  # no residual at x: it simulates the plant at x itself
    jac_cold = cold.jacobian(x, r)
    assert np.array_equal(jac_warm, jac_cold)  # bit for bit
    assert cold.evaluations == 2 * 3  # per log: x and the two dynamic steps
    assert warm.evaluations == 2 * 1 + 2 * 2  # per log: the residual's x, then the steps
    assert np.abs(jac_warm[:, 2]).max() > 0  # the tachometer column is not empty
