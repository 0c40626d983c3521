"""Rig log format v1 (docs/rig-logs.md): export-log, read_log's refusals, .csv = .npz."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.cli.main import main
from twin.plant.config import PlantConfig
from twin.rig.logs import COLUMNS_V1 as COLUMNS
from twin.rig.logs import RigLog, format_constants, read_log, write_log
from twin.scenarios.runs import run_scenario

ROOT = Path(__file__).resolve().parents[1]
RES = 2.0 * math.pi / 1000  # the format's encoder resolution [rad per count]


def _export(tmp_path: Path, name: str, *argv: str) -> RigLog:
    path = tmp_path / name
    assert main(["export-log", *argv, "--out", str(path)]) == 0
    return read_log(path)


def _twin(scenario: str, controller: str, duration: float, **values: float):
    done = run_scenario(scenario, [controller], duration=duration, values=values)
    return done.runs[controller].result


def test_format_numbers_come_from_the_twin():
    c = format_constants()
    assert c["full_scale_torque"] == pytest.approx(229.585, abs=5e-4)  # 64 x 3.58727 N m
    assert c["torque_per_code"] == c["full_scale_torque"] / 2048
    assert (c["code_min"], c["code_max"], c["tach_resolution"]) == (-2048, 2047, 0.0005411)
    assert c["encoder_resolution"] == RES and c["sample_rate_hz"] == 2900.0


def test_the_doc_states_the_codes_numbers_and_its_example_is_an_export(tmp_path):
    doc = (ROOT / "docs" / "rig-logs.md").read_text()
    c = format_constants()
    for number in (
        f"{c['full_scale_torque']:.3f} / 2048",
        f"{c['torque_per_code']:.4f}",
        f"{c['tach_resolution']:g} rad/s",
        f"(2 pi / {round(2 * math.pi / c['encoder_resolution'])})",
        f"{c['code_min']:.0f}..{c['code_max']:.0f}",
        f"+-{c['code_max'] * c['tach_resolution']:.3f} rad/s",
        f"engage {PlantConfig().engage_latency():g} s, release "
        f"{PlantConfig().release_latency():g} s",
        f"{round(PlantConfig().engage_latency() * 2900)} for engage, "
        f"{round(PlantConfig().release_latency() * 2900)} for release",
    ):
        assert number in doc, number
    example = doc.split("```\n")[-2]
    log = _export(tmp_path, "c.csv", "coupling")
    head = (tmp_path / "c.csv").read_text().splitlines(keepends=True)[: len(example.splitlines())]
    assert example == "".join(head) and log.metadata["controller"] == "pulse"


def test_export_log_counts_equal_the_twins_own_readings(tmp_path):
    """A run from z = q = 0: the log's counts are the twin's encoder, D/A and A/D counts."""
    log = _export(tmp_path, "step.csv", "step", "--duration", "0.4")
    r = _twin("step", "smc", 0.4)
    meas = r.log
    assert len(log.t) == len(meas.t) == 1160 and log.sample_rate_hz == 2900.0
    assert np.array_equal(log.t, meas.t)  # repr-written times: bit for bit
    # The twin's encoder reads floor(angle / res) * res of the absolute angle; for z0 = 0
    # the log's floor((angle - z0) / res) is the same count: equal exactly.
    assert np.array_equal(log.enc_active, np.rint(meas.z_meas / RES))
    assert np.array_equal(log.enc_passive, np.rint(meas.q_meas / RES))
    assert np.abs(log.enc_passive).max() > 100  # the 60 deg step moved the elbow
    assert np.array_equal(log.tach, np.rint(meas.zd_meas / 0.0005411))
    tpc = format_constants()["torque_per_code"]
    # u_applied is code * torque_per_code (default plant: the D/A quantizes, response 1).
    assert np.array_equal(log.dac * tpc, meas.u_applied)
    assert np.abs(log.dac).max() > 0 and not log.brake.any()


def test_encoders_are_relative_to_the_start_angle(tmp_path):
    """z0 != 0: floor(a - b) is floor(a) - floor(b) or one less (a = z / res, b = z0 / res)."""
    z0 = 0.3  # rad, 47.7 counts: not a whole count
    log = _export(tmp_path, "z.npz", "step", "--duration", "0.3", "--set", f"z0={z0}")
    r = _twin("step", "smc", 0.3, z0=z0)
    twin_counts = np.rint(r.log.z_meas / RES).astype(np.int64)
    shift = twin_counts - math.floor(z0 / RES) - log.enc_active
    assert log.enc_active[0] == 0 and log.z0 == z0
    assert set(np.unique(shift)) <= {0, 1} and np.array_equal(
        log.enc_active, np.floor((r.log.z - z0) / RES)
    )


def test_brake_column_holds_the_command_not_the_latched_state(tmp_path):
    """coupling: the brake is commanded at 1.0 s and locks 20 ms (58 samples) later."""
    log = _export(tmp_path, "c.csv", "coupling")
    r = _twin("coupling", "pulse", 2.0)
    (cmd,) = np.flatnonzero(np.diff(log.brake.astype(int))) + 1
    (applied,) = np.flatnonzero(np.diff(r.log.brake.astype(int))) + 1
    assert cmd == 2900 and applied == cmd + 58  # 0.02 s engage latency x 2900 Hz


def test_csv_and_npz_give_the_same_log(tmp_path):
    a = _export(tmp_path, "a.csv", "coupling", "--duration", "1.2", "--seed", "3")
    b = _export(tmp_path, "b.npz", "coupling", "--duration", "1.2", "--seed", "3")
    assert a.equals(b) and a.metadata == b.metadata
    assert a.metadata["scenario"] == "coupling" and a.metadata["seed"] == "3"
    write_log(tmp_path / "c.csv", b)  # and back again
    assert read_log(tmp_path / "c.csv").equals(a)


GOOD = "# sample_rate_hz: 2900\nt,dac,enc_active,enc_passive,tach,brake\n" + "".join(
    f"{k / 2900!r},{k},0,0,{-k},{int(k > 3)}\n" for k in range(8)
)


def _edit(row: int, column: str, value: str) -> str:
    """GOOD with one cell (1-based data row) replaced."""
    lines = GOOD.splitlines()
    cells = lines[1 + row].split(",")
    cells[COLUMNS.index(column)] = value
    lines[1 + row] = ",".join(cells)
    return "\n".join(lines) + "\n"


def test_a_good_log_reads():
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"good-{os.getpid()}.csv"
    path.write_text(GOOD)
    try:
        log = read_log(path)
    finally:
        path.unlink()
    assert np.array_equal(log.dac, np.arange(8)) and log.brake.sum() == 4
    assert log.z0 is None and log.sample_rate_hz == 2900.0


@pytest.mark.parametrize(
    ("text", "where", "column"),
    [
        (GOOD.replace(",tach,", ",tacho,"), "header", "tach"),
        (_edit(5, "t", repr(3 / 2900)), "row 5", "t"),  # goes back in time
        (_edit(4, "t", repr(3.05 / 2900)), "row 4", "t"),  # 5 % of a period early
        (_edit(6, "dac", "2048"), "row 6", "dac"),
        (_edit(2, "tach", "-2049"), "row 2", "tach"),
        (_edit(3, "enc_passive", "1.5"), "row 3", "enc_passive"),
        (_edit(7, "enc_active", "x"), "row 7", "enc_active"),
        (_edit(1, "enc_active", "2"), "row 1", "enc_active"),  # not zero at the start
        (_edit(8, "brake", "2"), "row 8", "brake"),
        (_edit(2, "t", "nan"), "row 2", "t"),
    ],
)
def test_malformed_logs_are_refused_naming_row_and_column(tmp_path, text, where, column):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        read_log(path)
    assert str(err.value).startswith(f"{where}, column {column!r}:"), err.value


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD.split("t,dac")[0] + "t,dac,enc_active,enc_passive,tach,brake\n", "no data rows"),
        (GOOD.replace("# sample_rate_hz: 2900\n", ""), "'sample_rate_hz' is missing"),
        ("# format: rig-log v3\n" + GOOD, "this reader reads 'rig-log v2' and 'rig-log v1'"),
        ("# format: rig-log v2\n" + GOOD, "metadata 'arm' is missing"),
        (GOOD.replace("# sample_rate_hz: 2900", "# sample rate 2900"), "line 1: metadata"),
    ],
)
def test_empty_or_unlabelled_logs_are_refused(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_log(path)


def test_npz_refusals_name_row_and_column(tmp_path):
    path = tmp_path / "bad.npz"
    cols = {k: np.zeros(5) for k in COLUMNS}
    cols["t"] = np.arange(5) / 2900
    cols["tach"][3] = 0.5
    np.savez(path, sample_rate_hz=2900.0, **cols)
    with pytest.raises(ValueError, match=r"^row 4, column 'tach': expected an integer"):
        read_log(path)
    del cols["brake"]
    np.savez(path, sample_rate_hz=2900.0, **cols)
    with pytest.raises(ValueError, match=r"^header, column 'brake': missing column"):
        read_log(path)
    path.write_text("t,dac\n")
    with pytest.raises(ValueError, match=r"is not a readable \.npz log"):
        read_log(path)


def test_a_failed_run_exits_1_and_still_writes_its_log(tmp_path):
    law = tmp_path / "nan_law.py"
    law.write_text(
        "import numpy as np\n"
        "from twin.controllers.passive import SlidingMode\n"
        "class NanLaw(SlidingMode):\n"
        "    def __call__(self, obs):\n"
        "        out = super().__call__(obs)\n"
        "        return np.full_like(out, np.nan) if obs.t[0] > 0.1 else out\n"
    )
    out = tmp_path / "n.csv"
    argv = ["-m", "twin", "export-log", "step", "--controller", f"{law}:NanLaw"]
    proc = subprocess.run(
        [sys.executable, *argv, "--duration", "0.3", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith("twin export-log: simulation failed: controller NanLaw")
    log = read_log(out)
    assert len(log.t) == 291 and log.t[-1] == 0.1  # the samples up to the failure at 0.1003 s


@pytest.mark.parametrize(
    "argv",
    [
        ["export-log", "step", "--out", "x.txt"],
        ["export-log", "step"],
        ["export-log", "step", "--controller", "nope", "--out", "x.csv"],
        ["export-log", "step", "--set", "payload_mass=-1", "--out", "x.csv"],
    ],
)
def test_export_log_bad_usage_exits_2_with_one_line(tmp_path, argv):
    proc = subprocess.run(
        [sys.executable, "-m", "twin", *argv], capture_output=True, text=True, cwd=tmp_path
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin export-log: error:"), proc.stderr
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare"), reason="needs root")
def test_export_log_on_a_read_only_folder_exits_3(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    cmd = f"{sys.executable} -m twin export-log step --duration 0.2 --out {folder}/s.csv"
    script = f"mount -t tmpfs -o ro,size=200k tmpfs {folder} && {cmd}"
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, cwd=ROOT
    )
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"twin export-log: cannot write into '{folder}': Read-only file system"
    ]


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare"), reason="needs root")
def test_export_log_on_a_full_disk_exits_3_and_leaves_no_file(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    # 3 s = 8700 rows of ~40 bytes (~350 KB): more than the 200 KB tmpfs holds.
    cmd = f"{sys.executable} -m twin export-log step --out {full}/s.csv"
    script = f"mount -t tmpfs -o size=200k tmpfs {full} && {cmd}; rc=$?; ls -a {full}; exit $rc"
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, cwd=ROOT
    )
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"twin export-log: cannot write '{full}/s.csv': No space left on device"
    ]
    assert proc.stdout.split() == [".", ".."]  # the temporary file was removed


def test_a_v1_log_reads_as_the_papers_arm_and_is_written_back_as_v2(tmp_path):
    old = tmp_path / "old.csv"
    old.write_text("# format: rig-log v1\n# z0_rad: 0.25\n" + GOOD)
    log = read_log(old)
    assert log.arm.name == "paper" and log.z0 == 0.25 and log.start == {"shoulder": 0.25}
    assert list(log.counts) == ["dac_shoulder", "enc_shoulder", "enc_elbow", "tach_shoulder",
                                "brake_elbow"]  # fmt: skip
    assert np.array_equal(log.counts["dac_shoulder"], np.arange(8))
    new = tmp_path / "new.csv"
    write_log(new, log)
    text = new.read_text()
    assert text.startswith("# format: rig-log v2\n# arm: paper\n")
    assert "t,dac_shoulder,enc_shoulder,enc_elbow,tach_shoulder,brake_elbow\n" in text
    assert read_log(new).equals(log)


def test_any_arm_round_trips_with_a_column_per_joint(tmp_path):
    from twin.plant.arm import load_arm
    from twin.rig.logs import columns_of

    arm = load_arm("planar-4r")
    log = _export(tmp_path, "4r.npz", "coupling", "--arm", "planar-4r", "--duration", "0.5")
    assert log.arm.name == "planar-4r" and list(log.columns()) == list(columns_of(arm))
    assert [c for c in columns_of(arm) if c.startswith("brake_")] == ["brake_elbow", "brake_hand"]
    assert set(log.start) == set(arm.names)
    write_log(tmp_path / "4r.csv", log)
    assert read_log(tmp_path / "4r.csv").equals(log)


def test_a_log_of_an_edited_or_unknown_arm_is_refused(tmp_path):
    from twin.plant.arm import MODELS_DIR

    log = _export(tmp_path, "3r.csv", "coupling", "--arm", "planar-3r", "--duration", "0.2")
    own = tmp_path / "mine.toml"
    own.write_text((MODELS_DIR / "planar-3r.toml").read_text() + "\n# edited\n")
    with pytest.raises(ValueError, match="metadata 'arm_sha256': the log's description"):
        read_log(tmp_path / "3r.csv", arm=__import__("twin").plant.arm.load_arm(own))
    text = (tmp_path / "3r.csv").read_text().replace("# arm: planar-3r", "# arm: mine")
    (tmp_path / "mine.csv").write_text(text)
    with pytest.raises(ValueError, match="not a shipped arm: give its description"):
        read_log(tmp_path / "mine.csv")
    assert log.arm.name == "planar-3r"


def test_replay_of_an_exported_log_of_another_arm_reproduces_it(tmp_path):
    import json

    path = tmp_path / "3r.csv"
    assert main(["export-log", "coupling", "--arm", "planar-3r", "--out", str(path)]) == 0
    out = tmp_path / "r.json"
    assert main(["replay", str(path), "--json", str(out)]) == 0
    body = json.loads(out.read_text())
    # the same arm, plant and seed: the twin's replay of its own log is the log, count for
    # count, on every joint's encoder and every tachometer
    assert set(body["channels"]) == {"enc_shoulder", "enc_elbow", "enc_wrist", "tach_shoulder",
                                     "tach_elbow"}  # fmt: skip
    assert all(c["max_abs"] == 0.0 for c in body["channels"].values())
    assert body["logs"][0]["arm"]["name"] == "planar-3r"
