"""Bad input, round three (issue 22): one test per class, real files, real folders.

User code that misbehaves (a real controller file), numbers out of range, rig logs from
the wild, outputs through symbolic links.  Every case: one line, the documented exit
status, no traceback, no numpy warning.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import twin.rig.logs as logs_mod
from twin.plant.config import PlantConfig
from twin.rig.logs import read_log
from twin.sim.engine import run_batch

LAWS = """
import time
import numpy as np

class Quit:
    def reset(self): pass
    def __call__(self, obs):
        if obs.t[0] >= 0.1:
            raise SystemExit(0)
        return np.zeros(obs.t.shape)

class Writer:
    def reset(self): pass
    def __call__(self, obs):
        if obs.t[0] >= 0.1:
            obs.q_ref[:] = 0.0
        return np.zeros(obs.t.shape)

class Alias:
    def reset(self): pass
    def __call__(self, obs):
        rate = obs.qd_ref
        if obs.t[0] >= 0.1:
            rate *= 2.0
        return np.zeros(obs.t.shape)

class Slow:
    def reset(self): pass
    def __call__(self, obs):
        if obs.t[0] >= 0.1:
            time.sleep(60)  # ended by --controller-timeout long before
        return np.zeros(obs.t.shape)

class Huge:
    def reset(self): pass
    def __call__(self, obs):
        # overflows to inf in the user's own numpy (a RuntimeWarning without the twin's
        # errstate), then clipped to a finite, absurd torque
        return np.minimum(np.full(obs.t.shape, 1e308) * 10.0, 1.7e308)
"""


@pytest.fixture
def laws(tmp_path: Path) -> Path:
    path = tmp_path / "laws.py"
    path.write_text(LAWS)
    return path


def twin_cli(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "twin", *argv], capture_output=True, text=True, cwd=cwd
    )


def one_line(proc: subprocess.CompletedProcess) -> str:
    """The one line; a user controller's failure may have its frames under it (only those:
    lines of Python's traceback format from the user's file, tests/test_controller_trace.py)."""
    lines = proc.stderr.strip().splitlines()
    if len(lines) > 1 and lines[1].startswith("your code (most recent call last"):
        frames = lines[2:]
        assert frames and all(x.startswith(("  File ", "    ")) for x in frames), proc.stderr
        assert "/twin/" not in proc.stderr, proc.stderr
        lines = lines[:1]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr
    return lines[0]


# --- user code that misbehaves -------------------------------------------------------


@pytest.mark.parametrize(
    ("law", "needle"),
    [
        ("Quit", "controller Quit: raised SystemExit: 0 (sample 290)"),
        ("Writer", "controller Writer: wrote into the observation's q_ref (read-only"),
        ("Alias", "controller Alias: wrote into the observation's qd_ref (read-only"),
    ],
)
def test_controller_failure_mid_run_is_exit_1_with_partial_results(laws, tmp_path, law, needle):
    out = tmp_path / "run.json"
    npz = tmp_path / "run.npz"
    proc = twin_cli("run", "tracking", "--controller", f"{laws}:{law}", "--duration", "0.3",
                    "--json", str(out), "--npz", str(npz))  # fmt: skip
    assert proc.returncode == 1
    line = one_line(proc)
    assert line.startswith("twin run: simulation failed: ") and needle in line, line
    failed = json.loads(out.read_text())["failed"]  # the JSON records the failure
    assert (failed["controller"], failed["t"]) == (law, 0.1) and needle in failed["error"]
    log = np.load(npz)
    assert len(log[f"{law}/t"]) == 290  # the samples before the failing call are kept
    ref = log[f"{law}/q_ref"]
    assert np.all(np.isfinite(ref)) and np.count_nonzero(ref[1:]) == len(ref) - 1


def test_controller_timeout_ends_the_run_as_its_failure(laws):
    proc = twin_cli("run", "tracking", "--controller", f"{laws}:Slow", "--duration", "0.3",
                    "--controller-timeout", "0.5")  # fmt: skip
    assert proc.returncode == 1
    assert "controller Slow: a call took longer than --controller-timeout 0.5 s" in one_line(proc)
    proc = twin_cli("run", "tracking", "--controller", f"{laws}:Slow", "--controller-timeout", "0")
    assert proc.returncode == 2
    assert one_line(proc) == (
        "twin run: error: argument --controller-timeout: must be a finite number of seconds "
        "> 0, got '0'"
    )


def test_a_slow_controller_shows_progress_by_wall_time():
    """The heartbeat reports the sample time between the loop's per-second calls: the
    controller waits at 0.1 s until the heartbeat, from its own thread, has reported 0.1 s.

    Only a beat of 0.1 s releases it (the loop is held there, so one comes within a
    heartbeat period); a beat before it (a slow start, e.g. numba compiling its kernels
    from a cold cache, takes over the 1 s period) may report an earlier sample time, 0
    included, and must not release the wait.
    """
    seen = threading.Event()
    calls = []

    def progress(done, total, note=""):
        calls.append((done, total, threading.current_thread() is threading.main_thread()))
        if threading.current_thread() is not threading.main_thread() and done == 0.1:
            seen.set()

    class Waits:
        def reset(self):
            pass

        def __call__(self, obs):
            if obs.t[0] == 0.1:
                assert seen.wait(60), "no heartbeat"
            return np.zeros(obs.t.shape)

    run_batch(controller=Waits(), configs=[PlantConfig()], duration=0.2,
              initial_states=np.zeros((1, 4)), brake_engaged=np.zeros(1, bool), seeds=[0],
              progress=progress, heartbeat=progress)  # fmt: skip
    beats = [c for c in calls if not c[2]]
    assert any(c[0] == 0.1 for c in beats)  # the beat during the controller's wait
    assert all(0 <= c[0] < 0.2 and c[1] == 0.2 for c in beats)


# --- numbers out of range --------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "payload_distance=1e6"],
         "parameter payload_distance must be in [0, 0.61] m, got 1000000.0"),
        (["--set", "friction_viscous=1e300"],
         "parameter friction_viscous must be in [0, 100] N m s/rad, got 1e+300"),
        (["--fault", "brake_slip=-1@1"], "fault brake_slip: VALUE must be in [0, 1] x, got -1"),
        (["--fault", "encoder_glitch:elbow=1e300@1"],
         "fault encoder_glitch: VALUE must be in [-16777216, 16777216] counts, got 1e+300"),
        (["--set", "fault_start=1e9", "--fault", "motor_loss@1"],
         "parameter fault_start must be in [0, 86400], got 1000000000.0"),
    ],
)  # fmt: skip
def test_values_out_of_range_are_refused(argv, needle):
    """The whole line: what is out of range, the range and the value given."""
    proc = twin_cli("run", "step", *argv)
    assert proc.returncode == 2 and one_line(proc) == f"twin run: error: {needle}"


def test_plant_file_out_of_range_is_refused(tmp_path):
    plant = tmp_path / "p.toml"
    plant.write_text('format = "twin plant v1"\n[plant]\ntach_scale = 1e9\n')
    proc = twin_cli("run", "step", "--plant", str(plant))
    assert proc.returncode == 2
    assert one_line(proc) == (
        f"twin run: error: {plant}: [plant] tach_scale: must be in [0, 10], got 1000000000.0"
    )


def test_a_fault_that_never_acts_is_a_warning():
    proc = twin_cli("run", "step", "--fault", "motor_loss@100", "--duration", "0.2")
    assert proc.returncode == 0
    assert (
        "twin run: warning: fault motor_loss@100 starts at 100 s, after the run ends at 0.2 s: "
        "it never acts" in proc.stderr.splitlines()
    )


def test_no_numpy_warning_reaches_the_terminal(laws):
    """Huge's own numpy overflows (inf, then clipped): no RuntimeWarning line; the absurd
    torque it commands is the twin's one warning line."""
    proc = twin_cli("run", "tracking", "--controller", f"{laws}:Huge", "--duration", "0.1")
    assert proc.returncode == 0
    assert "RuntimeWarning" not in proc.stderr and ".py:" not in proc.stderr
    assert "controller Huge commanded torques up to 1.7e+308 N m" in proc.stderr


# --- rig logs from the wild -------------------------------------------------------------


@pytest.fixture
def log_lines(tmp_path: Path) -> list[str]:
    path = tmp_path / "ok.csv"
    assert twin_cli("export-log", "step", "--duration", "0.05", "--out", str(path)).returncode == 0
    return path.read_text().splitlines()


def _header(lines: list[str]) -> int:
    return next(i for i, line in enumerate(lines) if line.startswith("t,"))


def test_logs_from_the_wild(tmp_path, log_lines):
    h = _header(log_lines)
    big = list(log_lines)
    cells = big[h + 3].split(",")
    cells[2] = "1e20"
    big[h + 3] = ",".join(cells)
    (tmp_path / "big.csv").write_text("\n".join(big) + "\n")
    dup = [*log_lines[:h], log_lines[h] + ",tach_shoulder"] + [x + ",0" for x in log_lines[h + 1 :]]
    (tmp_path / "dup.csv").write_text("\n".join(dup) + "\n")
    (tmp_path / "bom.csv").write_text("\n".join(log_lines) + "\n", encoding="utf-8-sig")
    (tmp_path / "fake.npz").write_text("\n".join(log_lines) + "\n")
    cases = {
        "big.csv": "row 3, column 'enc_shoulder': count 1e+20 outside -2147483647..2147483647",
        "dup.csv": "header, column 'tach_shoulder': the column is named twice",
        "fake.npz": "is not a readable .npz log: not a zip archive of .npy arrays",
    }
    for name, needle in cases.items():
        proc = twin_cli("replay", str(tmp_path / name))
        assert proc.returncode == 2 and needle in one_line(proc), name
    proc = twin_cli("replay", str(tmp_path / "bom.csv"))
    assert proc.returncode == 0, proc.stderr
    assert read_log(tmp_path / "bom.csv").equals(read_log(tmp_path / "ok.csv"))


def test_a_log_past_the_size_limit_is_refused(tmp_path, log_lines, monkeypatch):
    path = tmp_path / "ok.csv"
    monkeypatch.setattr(logs_mod, "MAX_LOG_BYTES", path.stat().st_size - 1)
    with pytest.raises(ValueError, match="past the largest log read"):
        read_log(path)
    monkeypatch.setattr(logs_mod, "MAX_LOG_BYTES", path.stat().st_size)
    assert len(read_log(path).t) > 0  # a log of exactly the limit is read


# --- outputs ---------------------------------------------------------------------------


def test_outputs_through_symbolic_links(tmp_path):
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    proc = twin_cli("run", "step", "--duration", "0.05", "--json", str(link))
    assert proc.returncode == 0, proc.stderr
    assert link.is_symlink() and json.loads(target.read_text())["scenario"] == "step"
    device = tmp_path / "dev.json"
    device.symlink_to(os.devnull)
    proc = twin_cli("run", "step", "--duration", "0.05", "--json", str(device))
    assert proc.returncode == 3 and "not a regular file" in one_line(proc)
    assert device.is_symlink() and os.path.exists(os.devnull)


# --- folders that already hold results -------------------------------------------------


class StartedError(Exception):
    """Raised where a command's work would begin: its checks let the folder pass."""


def _start(*_args, **_kw):
    raise StartedError


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_folders_of_another_kind_are_refused(tmp_path, monkeypatch, capsys):
    """score / reproduce / report refuse a non-empty --out of another kind (exit 2, one
    line naming what is there, nothing touched); their own kind and --overwrite pass."""
    import twin.scenarios.reproduce as reproduce_mod
    import twin.score.run as score_mod
    from twin.cli.main import dispatch, main
    from twin.fileio import FOLDER_MARKERS

    def line() -> str:
        return one_line(SimpleNamespace(stderr=capsys.readouterr().err))

    sweep = tmp_path / "sweep"
    assert main(["sweep", "step", "--grid", "payload_mass=0", "--duration", "0.05",
                 "--out", str(sweep)]) == 0  # fmt: skip
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "notes.txt").write_text("mine")
    before = _tree(sweep), _tree(notes)
    capsys.readouterr()
    cases = [
        (["score", "--quick", "--out", str(sweep)], "holds no scorecard (a sweep: manifest.json"),
        (["reproduce", "--out", str(sweep)], "holds no reproduction (a sweep: manifest.json"),
        (["report", "--out", str(notes)], "holds no report (notes.txt)"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        text = line()
        assert text.startswith(f"twin {argv[0]}: error: --out ") and needle in text, text
        assert "give --overwrite" in text
    assert (_tree(sweep), _tree(notes)) == before  # refused before anything was written
    card = tmp_path / "card"
    card.mkdir()
    (card / "scorecard.json").write_text("{}")
    assert main(["sweep", "step", "--grid", "payload_mass=0", "--out", str(card)]) == 2
    assert "is not empty (a scorecard: scorecard.json)" in line()
    monkeypatch.setattr(score_mod, "run_battery", _start)
    monkeypatch.setattr(reproduce_mod, "reproduce", _start)
    own = {"reproduction": tmp_path / "rep", "report": tmp_path / "figs"}
    for kind, folder in own.items():
        folder.mkdir()
        (folder / FOLDER_MARKERS[kind]).write_text("")
    for argv in (
        ["score", "--quick", "--out", str(card)],  # its own kind
        ["reproduce", "--out", str(own["reproduction"])],
        ["report", "--out", str(own["report"])],
        ["score", "--quick", "--out", str(sweep), "--overwrite"],
        ["reproduce", "--out", str(notes), "--overwrite"],
        ["report", "--out", str(sweep), "--overwrite"],  # report runs reproduce first
    ):
        with pytest.raises(StartedError):
            dispatch(argv)
        assert capsys.readouterr().err == "", argv


def _frames(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, kind, length) of each message of an .rrd: after the 12-byte stream header
    (FourCC, version, options) each message is a u64 kind and a u64 length, then its
    payload (rerun 0.41's framing; kind 0 ends the stream, the footer follows)."""
    out, at = [], 12
    while at + 16 <= len(data):
        kind, length = struct.unpack_from("<QQ", data, at)
        out.append((at, kind, length))
        if kind == 0:
            break
        at += 16 + length
    return out


def test_view_refuses_a_recording_damaged_in_the_middle(tmp_path, capfd, monkeypatch):
    """Header, footer and every indexed chunk intact, one message's frame zeroed in the
    middle: rerun's stream stops there (and logs it); the footer's index still reads."""
    from twin.cli.main import main
    from twin.viz.recording import RRD_FOOTER, RRD_HEADER

    good = tmp_path / "good.rrd"
    assert main(["run", "step", "--duration", "0.3", "--rrd", str(good)]) == 0
    data = good.read_bytes()
    frames = _frames(data)
    assert frames[-1][1] == 0 and len(frames) > 20  # the framing is as described
    at, kind, _ = frames[len(frames) // 2]
    assert kind == 2  # an Arrow message (a chunk)
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(data[:at] + bytes(16) + data[at + 16 :])
    assert bad.read_bytes()[:4] == RRD_HEADER and RRD_FOOTER in bad.read_bytes()[-16:]
    capfd.readouterr()
    assert main(["view", str(bad)]) == 2
    err = capfd.readouterr().err
    line = one_line(SimpleNamespace(stderr=err))  # rerun's own log lines stay off stderr
    assert "cannot be read whole: its stream breaks after" in line, line
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(good)]) == 0  # no display: prints how to serve it


def test_long_logs_show_progress_while_read_and_replayed(tmp_path, log_lines, monkeypatch):
    """twin replay: a bar over the files' MiB (redrawn by the wall-time heartbeat while a
    log is parsed) and one over the simulated seconds of the replays, both to the end.
    The read waits until the heartbeat has redrawn its bar from its own thread."""
    import twin.cli.progress as progress_mod
    from twin.cli.main import main

    path = tmp_path / "ok.csv"
    bars, beat = [], threading.Event()

    class Recorder:  # stands in for the tqdm-backed Bar
        def __init__(self, total, desc, unit, *, enabled=None, delay=0.0):
            self.total, self.desc, self.unit, self.delay = total, desc, unit, delay
            self.n, self.notes = 0, []
            bars.append(self)

        def update(self, done):
            self.n += done

        def note(self, text):
            self.notes.append(text)
            if threading.current_thread() is not threading.main_thread():
                beat.set()

        def close(self):
            pass

    def slow_read(p, arm=None):
        assert beat.wait(60), "no heartbeat while the log was read"
        return read_log(p, arm)

    monkeypatch.setattr(progress_mod, "Bar", Recorder)
    monkeypatch.setattr(logs_mod, "read_log", slow_read)
    assert main(["replay", str(path)]) == 0
    reading, replaying = bars
    assert (reading.desc, reading.unit) == ("twin replay: reading", "MiB")
    assert reading.total == 0.1 == reading.n  # the log's size, rounded up to 0.1 MiB
    assert any(n.startswith(f"{path} (") for n in reading.notes)  # the heartbeat's note
    assert (replaying.desc, replaying.unit) == ("twin replay: replaying", "s")
    log = read_log(path)
    assert replaying.total == len(log.t) / log.sample_rate_hz == replaying.n
    assert reading.delay == replaying.delay == progress_mod.LONG_WALL_S
