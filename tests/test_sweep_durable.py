"""Durable sweeps: whole chunks on a full disk, the lock, --resume / --overwrite, signals.

Real subprocesses, real signals, a real 200 KB tmpfs (in a private mount namespace).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SWEEP = [sys.executable, "-m", "twin", "sweep"]
#: A sweep of 6 chunks of 2 variants, each chunk ~0.5 s here (room to signal between).
SLOW = ["tracking", "--controller", "smc", "--grid", "payload_mass=0,0.2,0.4,0.6,0.8,1.0"]
SLOW += ["--duration", "1.5", "--chunk", "1"]


def _sweep(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*SWEEP, *args], capture_output=True, text=True, cwd=ROOT, **kw)


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*SWEEP, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )


def _wait_chunks(out: Path, k: int, proc: subprocess.Popen, timeout: float = 60) -> None:
    """Waits until the manifest records ``k`` finished chunks (polls every 20 ms)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        try:
            if json.loads((out / "manifest.json").read_text())["chunks_finished"] >= k:
                return
        except (OSError, ValueError):
            pass  # not written yet (it is renamed into place whole)
        time.sleep(0.02)
    raise AssertionError("the sweep did not get there")


def _stop_then(proc: subprocess.Popen, sig: int) -> None:
    """Pauses the sweep (SIGSTOP), queues ``sig``, and lets it go on (SIGCONT).

    The signal is then handled before the sweep can finish another chunk after the one it
    is in, however fast or slow this machine is at the moment (no race with its speed).
    """
    proc.send_signal(signal.SIGSTOP)
    proc.send_signal(sig)
    proc.send_signal(signal.SIGCONT)


def _one_line(proc: subprocess.CompletedProcess | tuple, needle: str) -> None:
    err = proc[1] if isinstance(proc, tuple) else proc.stderr
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err


def _whole(out: Path) -> tuple[int, dict]:
    """Rows of the folder, checked: every line whole, the CSV matching, sizes as recorded."""
    manifest = json.loads((out / "manifest.json").read_text())
    jsonl, table = out / "variants.jsonl", out / "variants.csv"
    rows = [json.loads(line) for line in jsonl.read_text().splitlines()] if jsonl.exists() else []
    if table.exists():
        with table.open(newline="") as fh:
            assert len(list(csv.DictReader(fh))) == len(rows)
    for name, size in manifest["bytes"].items():
        assert ((out / name).stat().st_size if (out / name).exists() else 0) == size
    assert [r["variant"] for r in rows] == list(range(len(rows)))  # one controller
    assert len(rows) == manifest["variants_finished"]
    return len(rows), manifest


def test_sigint_between_chunks_then_resume_equals_a_clean_run(tmp_path):
    out, clean = tmp_path / "s", tmp_path / "clean"
    proc = _start(*SLOW, "--out", str(out))
    _wait_chunks(out, 2, proc)
    _stop_then(proc, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    _one_line((stdout, stderr), "twin sweep: interrupted: ")
    assert "of 6 variants written in" in stderr and "resume with --resume" in stderr
    n, manifest = _whole(out)
    assert 2 <= n < 6 and manifest["status"] == "interrupted" and manifest["signal"] == "SIGINT"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["variants_written"] == n
    assert summary["controllers"]["smc"]["variants"] == n
    assert not (out / ".lock").exists()
    again = _sweep(*SLOW, "--out", str(out), "--resume")
    assert again.returncode == 0, again.stderr
    assert _sweep(*SLOW, "--out", str(clean)).returncode == 0
    for name in ("variants.jsonl", "variants.csv"):
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and len(manifest["resumed"]) == 1
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"


def test_sigterm_exits_143_and_resume_cuts_a_torn_line(tmp_path):
    out = tmp_path / "s"
    proc = _start(*SLOW, "--out", str(out))
    _wait_chunks(out, 1, proc)
    _stop_then(proc, signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    _one_line(("", stderr), "interrupted")
    assert _whole(out)[0] >= 1
    with (out / "variants.jsonl").open("a") as fh:  # a torn line, as a crash mid-write leaves
        fh.write('{"variant": 99, "contr')
    assert _sweep(*SLOW, "--out", str(out), "--resume").returncode == 0
    rows, manifest = _whole(out)
    assert rows == 6 and manifest["status"] == "complete"


def test_interrupted_before_the_first_chunk_leaves_no_row_files(tmp_path):
    out = tmp_path / "s"
    proc = _start(*SLOW, "--out", str(out))
    end = time.monotonic() + 60
    while not (out / "manifest.json").exists():  # the folder is open, no chunk is done
        assert time.monotonic() < end and proc.poll() is None
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    manifest = json.loads((out / "manifest.json").read_text())
    if manifest["chunks_finished"] == 0:  # the usual case: the first chunk takes ~0.5 s
        assert not (out / "variants.jsonl").exists() and not (out / "variants.csv").exists()
    assert manifest["status"] == "interrupted"
    assert all(p.stat().st_size > 0 for p in out.iterdir())


def test_second_sweep_into_a_locked_folder_is_refused(tmp_path):
    out = tmp_path / "s"
    proc = _start(*SLOW, "--out", str(out))
    _wait_chunks(out, 1, proc)
    proc.send_signal(signal.SIGSTOP)  # it holds the lock, paused: it cannot finish meanwhile
    second = _sweep(*SLOW, "--out", str(out), "--resume")
    _one_line(second, f"is being written by another sweep (pid {proc.pid})")
    assert second.returncode == 2
    _stop_then(proc, signal.SIGINT)
    proc.communicate(timeout=60)


def test_non_empty_out_resume_overwrite(tmp_path):
    args = ["tracking", "--controller", "smc", "--grid", "payload_mass=0,0.5", "--duration"]
    args += ["0.2", "--chunk", "1"]
    out = tmp_path / "s"
    (out).mkdir()
    (out / "notes.txt").write_text("mine")
    refused = _sweep(*args, "--out", str(out))
    assert refused.returncode == 2
    _one_line(refused, "is not empty (notes.txt): give --resume")
    assert _sweep(*args, "--out", str(out), "--resume").returncode == 2  # no manifest
    shutil.rmtree(out)
    assert _sweep(*args, "--out", str(out)).returncode == 0
    first = (out / "variants.jsonl").read_bytes()
    other = _sweep(*args[:-3], "0.3", "--chunk", "1", "--out", str(out), "--resume")
    assert other.returncode == 2
    _one_line(other, "different spec: duration was 0.2, now 0.3")
    done = _sweep(*args, "--out", str(out), "--resume")  # complete: nothing to run
    assert done.returncode == 0 and (out / "variants.jsonl").read_bytes() == first
    (out / "sweep_old.png").write_bytes(b"x")
    new = _sweep(*args[:-3], "0.3", "--chunk", "1", "--out", str(out), "--overwrite")
    assert new.returncode == 0 and not (out / "sweep_old.png").exists()
    assert json.loads((out / "manifest.json").read_text())["spec"]["duration"] == 0.3


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare"), reason="needs root")
def test_full_disk_mid_sweep_exit_3_whole_rows(tmp_path):
    full, keep = tmp_path / "full", tmp_path / "kept"
    full.mkdir()
    seeds = ",".join(str(i) for i in range(400))  # 400 rows of ~0.8 KB: more than 200 KB
    cmd = [*SWEEP, "tracking", "--controller", "smc", "--grid", f"seed={seeds}"]
    cmd += ["--duration", "0.05", "--chunk", "50", "--out", f"{full}/s"]
    script = (
        f"mount -t tmpfs -o size=200k tmpfs {full} && "
        f"{' '.join(cmd)}; rc=$?; cp -r {full}/s {keep}; exit $rc"
    )
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, cwd=ROOT
    )
    assert proc.returncode == 3, proc.stderr
    _one_line(proc, "twin sweep: cannot write ")
    assert "No space left on device" in proc.stderr
    n, manifest = _whole(keep)
    assert manifest["status"] != "complete" and n % 50 == 0 and n < 400
    assert not list(keep.glob(".*.tmp"))


def test_first_chunk_failing_still_gives_metric_columns(tmp_path):
    """The header comes from the spec: a first chunk whose variants all fail has no metrics."""
    law = tmp_path / "nan_law.py"
    law.write_text(
        "import numpy as np\n"
        "from twin.controllers.passive import SlidingMode\n"
        "class NanLaw(SlidingMode):\n"
        "    def __call__(self, obs):\n"
        "        return np.full_like(super().__call__(obs), np.nan)\n"
    )
    out = tmp_path / "s"
    args = ["paper-sim", "--controller", f"{law}:NanLaw"]
    proc = _sweep(
        *args, "--grid", "q0=0,0.1", "--duration", "0.3", "--chunk", "1", "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    with (out / "variants.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["controller"] == "NanLaw" and rows[0]["failed"] == "True"
    assert all(r["failed"] == "True" and r["rms_error_deg"] == "" for r in rows)
    for column in ("rms_error_deg", "max_torque_nm", "shoulder_min_deg", "stop_hits"):
        assert column in rows[0]


def test_cap_and_dry_run(tmp_path):
    out = tmp_path / "never"
    huge = _sweep("tracking", "--samples", "1000000000", "--range", "q0=0:0.1", "--out", str(out))
    assert huge.returncode == 2
    _one_line(huge, "even with --force")
    big = ["tracking", "--samples", "600000", "--range", "q0=0:0.1", "--out", str(out)]
    capped = _sweep(*big)
    assert capped.returncode == 2
    _one_line(capped, "give --force")
    dry = _sweep(*big, "--force", "--dry-run")
    assert dry.returncode == 0, dry.stderr
    assert "600,000 variants x 2 controllers (smc, ctc) = 1,200,000 runs" in dry.stdout
    assert "estimated time" in dry.stdout and "MB" in dry.stdout
    assert not out.exists()
    # a chunk too large for memory: 20000 tracking variants x 11600 samples x 160 B = 37 GB
    wide = ["tracking", "--samples", "20000", "--chunk", "20000", "--range", "q0=0:0.1"]
    chunked = _sweep(*wide, "--out", str(out))
    assert chunked.returncode == 2
    _one_line(chunked, "lower --chunk")
    assert not out.exists()


def test_dry_run_estimate_is_within_a_factor_of_2_of_the_sweep(tmp_path):
    """--dry-run measures its estimate by probe runs (twin.sweeps.run.measure): on a small
    grid of two controllers, two chunks (the last one smaller), the estimate is within a
    factor of 2 of the real sweep's wall time on the same machine (its ``wrote`` line)."""
    import re

    grid = ["tracking", "--controller", "smc", "--controller", "pd", "--grid"]
    grid += ["payload_mass=0,0.5,1.0", "--duration", "1", "--chunk", "2"]
    out = tmp_path / "sweep"
    dry = _sweep(*grid, "--out", str(out), "--dry-run")
    assert dry.returncode == 0, dry.stderr
    assert not out.exists()
    line = next(x for x in dry.stdout.splitlines() if x.startswith("estimated time"))
    assert "probe runs of the first chunk (2 variants x 2 controllers)" in line
    assert "2 chunks of 1 s" in line
    estimate = float(re.search(r"estimated time ([0-9.]+) s", line).group(1))
    real = _sweep(*grid, "--out", str(out))
    assert real.returncode == 0, real.stderr
    wrote = next(x for x in real.stdout.splitlines() if x.startswith("wrote "))
    wall = float(re.search(r"\(([0-9.]+) s\)$", wrote).group(1))
    # A factor of 2: the estimate and the sweep are timed a few seconds apart, and the
    # 2-core machine's load may change between them (the suite runs on both cores); seen:
    # 18.2 s for 20.0 s at a load of 5, 5.4 s for 5.4 s at 2 (docs/sweeps.md).  A wrong
    # model (the old fixed rate: 2 s for 16 s) is off by far more.
    assert wall / 2 <= estimate <= wall * 2, (estimate, wall, line)
