"""The ``twin`` command line: exit codes and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from twin.cli.main import main


def test_coupling_scenario_runs_open_loop_and_locks(tmp_path, capsys):
    import json

    js = tmp_path / "c.json"
    assert main(["run", "coupling", "--duration", "1.2", "--json", str(js)]) == 0
    assert "pulse" in capsys.readouterr().out
    metrics = json.loads(js.read_text())["results"]["pulse"]
    assert metrics["rms_error_deg"] is None  # no reference: no tracking error
    assert metrics["brake_events"] == 1  # the schedule's lock at 1.0 s


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "coupling", "--duration", "0"],
        ["run", "coupling", "--duration", "-1"],
        ["run", "coupling", "--duration", "nan"],
        ["run", "coupling", "--seed", "-2"],
        ["demo"],
        [],
    ],
)
def test_bad_usage_exits_2_with_one_line(argv):
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "stpe"], "invalid choice: 'stpe'"),
        (["run", "step", "--controller", "lqr"], "controller 'lqr': expected a built-in"),
        (["run", "payload", "--payload-mass", "-1"], "--payload-mass"),
        (["run", "payload", "--payload-mass", "nan"], "--payload-mass"),
        (["run", "step", "--duration", "0"], "--duration"),
        (["run", "position", "--target-elbow", "118"], "cannot be reached through the coupling"),
        (["run", "step", "--json", "/nonexistent-folder/x.json"], "does not exist"),
        (["reproduce", "--out", "/nonexistent-folder/sub"], "does not exist"),
        (["run", "tracking", "--controller", "pulse"], "built-ins that do: smc, ctc, pd, none"),
        (["run", "step", "--set", "mass=1"], "unknown parameter 'mass'"),
        (["run", "step", "--set", "payload_mass=-1"], "payload_mass must be in [0, 8.36] kg"),
        (["run", "step", "--set", "ctrl.lam=0"], "lambda must be finite and > 0"),
        (["run", "step", "--set", "ctrl.kq=3"], "no controller of the run takes keyword 'kq'"),
        (["run", "step", "--set", "seed"], "expected NAME=VALUE"),
        (["run", "step", "--set", "q0=abc"], "not a number"),
        (["run", "position", "--target-shoulder", "500"], "outside the shoulder's range"),
        (["run", "tracking", "--payload-mass", "500"], "must be in [0, 8.36] kg, got 500"),
        (["run", "tracking", "--set", "payload_mass=1e30"], "a mass in grams?"),
        (["run", "tracking", "--target-elbow", "3"], "scenario 'tracking' has no elbow target"),
        (["run", "step", "--target-shoulder", "3"], "scenario 'step' has no shoulder target"),
        (["run", "step", "--target", "shoulder=3"], "scenario 'step' has no shoulder target"),
        (["run", "step", "--target", "wrist=3"], "--target wrist: unknown joint; the arm 'paper'"),
        (["run", "step", "--target", "elbow=3", "--target-elbow", "4"], "elbow is given twice"),
        (["run", "step", "--target", "elbow=3", "--target", "elbow=4"], "elbow is given twice"),
        (["run", "step", "--target", "elbow"], "expected JOINT=DEG (e.g. elbow=30)"),
        (["run", "step", "--target", "elbow=x"], "must be an angle in degrees, got 'x'"),
    ],
)
def test_run_bad_usage(argv, needle):
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_target_joint_deg_equals_the_alias_flags(tmp_path):
    """``--target JOINT=DEG`` is the target flags' general form: the same run, bit for bit."""
    import json

    outs = [tmp_path / "general.json", tmp_path / "alias.json"]
    general = ["--target", "shoulder=-10", "--target", "elbow=30"]
    alias = ["--target-elbow", "30", "--target-shoulder", "-10"]
    for flags, out in zip((general, alias), outs, strict=True):
        argv = ["run", "position", "--duration", "0.3", *flags, "--json", str(out)]
        assert main(argv) == 0
    general_body, alias_body = (json.loads(p.read_text()) for p in outs)
    assert general_body == alias_body
    default = tmp_path / "default.json"
    assert main(["run", "position", "--duration", "0.3", "--json", str(default)]) == 0
    assert json.loads(default.read_text())["results"] != general_body["results"]  # it acted


def test_run_writes_json_and_npz(tmp_path, capsys):
    import json

    import numpy as np

    js, npz = tmp_path / "r.json", tmp_path / "r.npz"
    assert main(["run", "step", "--duration", "0.5", "--json", str(js), "--npz", str(npz)]) == 0
    body = json.loads(js.read_text())
    assert body["scenario"] == "step" and "smc" in body["results"]
    data = np.load(npz)
    assert len(data["smc/t"]) == 1450 and "smc/s" in data


def test_physics_failure_exits_1_and_keeps_data(tmp_path):
    """A user's controller that returns NaN at 0.2 s: exit 1, JSON and log of 0.2 s kept."""
    import json

    import numpy as np

    law = tmp_path / "breaks.py"
    law.write_text(
        "import numpy as np\n"
        "class Breaks:\n"
        "    def reset(self):\n"
        "        pass\n"
        "    def __call__(self, obs):\n"
        "        return np.where(obs.t >= 0.2, np.nan, 0.5)\n"
    )
    js, npz = tmp_path / "f.json", tmp_path / "f.npz"
    argv = ["run", "step", "--controller", f"{law}:Breaks", "--json", str(js), "--npz", str(npz)]
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "controller Breaks returned a non-finite torque" in proc.stderr
    body = json.loads(js.read_text())
    assert body["failed"]["controller"] == "Breaks"
    assert len(np.load(npz)["Breaks/t"]) == 580  # 0.2 s of samples kept


def test_list_one_line_each(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in (
        "paper-sim",
        "step",
        "tracking",
        "payload",
        "position",
        "smc",
        "ctc",
        "pd",
        "none",
        "coupling",
        "brake-catch",
        "pulse",
    ):
        assert sum(line.split()[0] == name for line in out.splitlines() if line.strip()) == 1


def test_view_without_display_prints_web_viewer_command(tmp_path, monkeypatch, capsys):
    rrd = tmp_path / "x.rrd"
    assert main(["run", "step", "--duration", "0.2", "--rrd", str(rrd)]) == 0  # a valid one
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["view", str(rrd)]) == 0
    assert f"rerun --serve-web {rrd}" in capsys.readouterr().out


def test_list_names_the_scenarios_each_controller_runs(capsys):
    assert main(["list"]) == 0
    lines = {
        line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line[:2] == "  "
    }
    assert lines["none"].endswith("[paper-sim, step, tracking, payload, brake-catch]")
    assert lines["pulse"].endswith("[coupling]")  # a scenario, not the kind "open-loop"
    assert lines["smc"].endswith("[paper-sim, step, tracking, payload, position]")


def _table(out: str) -> dict[str, str]:
    """``twin run``'s table: column -> the first run's cell."""
    header, first = out.splitlines()[1:3]
    return dict(zip(header.split()[1:], first.split()[1:], strict=True))


def test_the_run_table_shows_what_means_something(capsys):
    """No None columns, the catch's verdict, a reach time only where there is one to reach."""
    assert main(["run", "brake-catch"]) == 0
    catch = _table(capsys.readouterr().out)
    assert list(catch) == ["rms_torque_nm", "max_torque_nm", "stop_time_s", "slip_angle_deg",
                           "peak_brake_torque_nm", "holds"]  # fmt: skip
    assert catch["holds"] == "True"
    assert main(["run", "tracking", "--controller", "smc", "--duration", "0.5"]) == 0
    assert "reach_time_s" not in _table(capsys.readouterr().out)  # 0: starts in the layer
    assert main(["run", "tracking", "--controller", "smc", "--duration", "0.5", "--set",
                 "q0=0.3"]) == 0  # fmt: skip
    assert float(_table(capsys.readouterr().out)["reach_time_s"]) > 0.01  # off the surface
    assert main(["run", "step", "--duration", "0.5"]) == 0
    assert float(_table(capsys.readouterr().out)["reach_time_s"]) > 0.1


def test_export_log_prints_the_stop_hit_line_of_twin_run(tmp_path, capsys):
    argv = ["tracking", "--controller", "smc", "--duration", "6"]
    assert main(["run", *argv]) == 0
    ran = [x for x in capsys.readouterr().err.splitlines() if "stop once" in x]
    assert main(["export-log", *argv, "--out", str(tmp_path / "t.csv")]) == 0
    exported = [x for x in capsys.readouterr().err.splitlines() if "stop once" in x]
    assert len(ran) == 1 and ran[0].startswith("twin run: smc hit a shoulder stop once")
    assert exported == [ran[0].replace("twin run:", "twin export-log:")]


def test_reproduce_out_prints_its_wrote_line(tmp_path, capsys, monkeypatch, reproduced):
    import twin.scenarios.reproduce as rep

    monkeypatch.setattr(rep, "reproduce", lambda seed, progress: reproduced)
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out)]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("wrote reproduce.json, paper-sim.npz, ") and last.endswith(f" in {out}")
    names = last.removeprefix("wrote ").removesuffix(f" in {out}").split(", ")
    assert sorted(names) == sorted(p.name for p in out.iterdir())  # every file, each once
