"""The ``twin`` command line: exit codes and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from twin.cli.main import main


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
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "stpe"], "invalid choice: 'stpe'"),
        (["run", "step", "--controller", "lqr"], "invalid choice: 'lqr'"),
        (["run", "payload", "--payload-mass", "-1"], "--payload-mass"),
        (["run", "payload", "--payload-mass", "nan"], "--payload-mass"),
        (["run", "step", "--duration", "0"], "--duration"),
        (["run", "position", "--target-elbow", "118"], "cannot be reached through the coupling"),
        (["run", "step", "--json", "/nonexistent-folder/x.json"], "does not exist"),
        (["reproduce", "--out", "/nonexistent-folder/sub"], "does not exist"),
        (["run", "tracking", "--controller", "pd"], "allowed: smc, ctc, none"),
    ],
)
def test_run_bad_usage(argv, needle):
    proc = subprocess.run([sys.executable, "-m", "twin", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_run_writes_json_and_npz(tmp_path, capsys):
    import json

    import numpy as np

    js, npz = tmp_path / "r.json", tmp_path / "r.npz"
    assert main(["run", "step", "--duration", "0.5", "--json", str(js), "--npz", str(npz)]) == 0
    body = json.loads(js.read_text())
    assert body["scenario"] == "step" and "smc" in body["results"]
    data = np.load(npz)
    assert len(data["smc/t"]) == 1450 and "smc/s" in data


def test_physics_failure_exits_1_and_keeps_data(tmp_path, monkeypatch):
    import json

    import numpy as np

    import twin.scenarios.runs as sc

    real = sc.simulate

    def failing(*, controller, **kw):
        inner = controller

        class Breaks:
            telemetry = getattr(inner, "telemetry", {})

            def reset(self):
                inner.reset()

            def __call__(self, obs):
                u = inner(obs)
                self.telemetry = inner.telemetry
                return u * np.nan if obs.t[0] >= 0.2 else u

        return real(controller=Breaks(), **kw)

    monkeypatch.setattr(sc, "simulate", failing)
    js, npz = tmp_path / "f.json", tmp_path / "f.npz"
    assert main(["run", "step", "--json", str(js), "--npz", str(npz)]) == 1
    body = json.loads(js.read_text())
    assert body["failed"]["controller"] == "smc"
    assert len(np.load(npz)["smc/t"]) == 580  # 0.2 s of samples kept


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
    ):
        assert sum(line.split()[0] == name for line in out.splitlines() if line.strip()) == 1


def test_view_without_display_prints_web_viewer_command(tmp_path, monkeypatch, capsys):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["view", str(rrd)]) == 0
    assert f"rerun --serve-web {rrd}" in capsys.readouterr().out
