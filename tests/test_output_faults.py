"""Every output against real faults: a full disk, a read-only folder, a long name, stdout.

The faults are real: a 200 KB tmpfs (full disk) or a tmpfs mounted read-only, each in a
private mount namespace (``unshare -m``, as root; ``chmod 555`` does not stop root), a
300-character file name, stdout on ``/dev/full`` and on a pipe whose reader is gone.
Each failure must be one line on stderr, no traceback, exit 3 (``EXIT_OUTPUT``), and leave
no partial file: no file, or the previous complete one.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import shlex
import shutil
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main as cli
from twin.cli.exits import EXIT_OUTPUT
from twin.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
CAN_MOUNT = os.geteuid() == 0 and shutil.which("unshare") is not None
needs_mount = pytest.mark.skipif(not CAN_MOUNT, reason="needs root and unshare (mount ns)")
TWIN = [sys.executable, "-m", "twin"]
LONG = "a" * 300  # over NAME_MAX (255 on ext4, tmpfs, ...)


def one_line(stderr: str) -> str:
    """The single line of ``stderr``; fails if there are more or a traceback."""
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def twin(*argv: str, cwd: Path = ROOT, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*TWIN, *argv], capture_output=True, text=True, cwd=cwd, **kw)


#: ``twin`` whose engine may not start: making a ``mujoco.batch.Batch`` ends the process
#: with :data:`SIMULATED` at once (uncatchable), so "refused before the work" is shown by
#: what ran, not by a wall-time bound that a loaded machine breaks.
NO_SIMULATION = [
    sys.executable,
    "-c",
    "import os, sys, mujoco.batch\n"
    "mujoco.batch.Batch = lambda *a, **k: os._exit(97)\n"
    "from twin.cli.main import main\n"
    "sys.exit(main(sys.argv[1:]))",
]
SIMULATED = 97


def in_tmpfs(
    tmp_path: Path, options: str, argv: list[str], before: str = "", *, simulate: bool = True
) -> tuple:
    """Runs ``twin ARGV`` with a tmpfs (``-o OPTIONS``) at MNT in a private mount namespace.

    ``MNT`` in ``argv`` and ``before`` (shell run first, inside) names the mount point;
    ``simulate=False`` runs :data:`NO_SIMULATION` instead of ``twin``.
    Returns (exit status, stdout, stderr, {name: bytes} left on the tmpfs).
    """
    mnt, keep = tmp_path / "mnt", tmp_path / "keep"
    mnt.mkdir()
    keep.mkdir()
    out, err, info = tmp_path / "stdout", tmp_path / "stderr", tmp_path / "info"
    cmd = shlex.join(
        [*(TWIN if simulate else NO_SIMULATION), *(a.replace("MNT", str(mnt)) for a in argv)]
    )
    script = (
        f"mount -t tmpfs -o {options} tmpfs {mnt} || exit 99\n"
        f"cd {ROOT}\n{before.replace('MNT', str(mnt))}\n"
        f"{cmd} >{out} 2>{err}; echo $? >{info}\ncp -a {mnt}/. {keep}/\n"
    )
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    rc = info.read_text().strip()
    files = {p.relative_to(keep).as_posix(): p.read_bytes() for p in keep.rglob("*") if p.is_file()}
    return int(rc), out.read_text(), err.read_text(), files


# -- a full disk: 200 KB of tmpfs --------------------------------------------------------


@needs_mount
@pytest.mark.parametrize("option", ["--npz", "--rrd"])
def test_full_disk_leaves_no_file(tmp_path, option):
    """A 1 s step log (~240 KB .npz, ~1.4 MB .rrd) does not fit: exit 3, nothing left."""
    name = f"MNT/m.{option[2:]}"
    rc, _, err, files = in_tmpfs(
        tmp_path, "size=200k", ["run", "step", "--duration", "1", option, name]
    )
    assert rc == EXIT_OUTPUT
    where = name.replace("MNT", str(tmp_path / "mnt"))
    assert one_line(err) == f"twin run: cannot write {where!r}: No space left on device"
    assert files == {}  # neither the file nor its temporary name


@needs_mount
def test_full_disk_keeps_the_small_outputs_and_the_previous_log(tmp_path):
    """JSON first (written), then the .npz: its previous complete version stays."""
    before = f"{shlex.join([*TWIN, 'run', 'step', '--duration', '0.2', '--npz', 'MNT/m.npz'])}"
    rc, _, err, files = in_tmpfs(
        tmp_path,
        "size=200k",
        ["run", "step", "--duration", "1", "--json", "MNT/m.json", "--npz", "MNT/m.npz"],
        before=before + " >/dev/null 2>&1",
    )
    assert rc == EXIT_OUTPUT
    assert "m.npz': No space left on device" in one_line(err)
    assert sorted(files) == ["m.json", "m.npz"]
    assert json.loads(files["m.json"])["results"]["smc"]["rms_error_deg"] is not None
    (tmp_path / "m.npz").write_bytes(files["m.npz"])
    with np.load(tmp_path / "m.npz") as old:  # the 0.2 s log, whole: every channel
        t = old["smc/t"]
        assert t[-1] == pytest.approx(0.2, abs=0.01)  # 0.2 s run: last sample within 10 ms
        assert all(old[k].shape[0] == t.shape[0] for k in old.files if not k.count("event"))


FILL = "head -c 300k /dev/zero > MNT/fill 2>/dev/null"  # fills the 200 KB: the write fails


@needs_mount
@pytest.mark.parametrize(
    "argv",
    [
        ["run", "step", "--duration", "0.2", "--json", "MNT/m.json"],
        ["reproduce", "--out", "MNT/r"],
        ["reproduce", "--json", "MNT/r.json"],
        ["report", "--out", "MNT/png"],
        ["score", "--quick", "--out", "MNT/card"],
    ],
)
def test_a_full_disk_is_refused_before_the_work(tmp_path, argv):
    """A disk already full: refused at once (reproduce alone simulates ~14 s)."""
    rc, out, err, files = in_tmpfs(tmp_path, "size=200k", argv, before=FILL, simulate=False)
    assert rc != SIMULATED, "a simulation started before the output was checked"
    assert rc == EXIT_OUTPUT
    assert "No space left on device" in one_line(err)
    assert set(files) <= {"fill"} and out == ""


@needs_mount
@pytest.mark.parametrize(
    "snippet",
    [
        "from twin.viz.report import _plt, _save; plt = _plt(); fig, ax = plt.subplots("
        "figsize=(6, 6)); ax.imshow(np.random.default_rng(0).random((300, 300)), label='x')\n"
        "_save(fig, ax, Path(sys.argv[1]), 'fig', title='x')",  # noise: a PNG > 20 KB
        "from twin.viz import sweep_png\n"
        "rows = [dict(variant=i, controller='smc', payload_mass=float(i), failed=False, "
        "reason='', rms_error_deg=float(i)) for i in range(3)]\n"
        "sweep_png.write_sweep_pngs(Path(sys.argv[1]), rows, {'payload_mass': (0., 1., 2.)},"
        " [])",
    ],
    ids=["report-png", "sweep-png"],
)
def test_pngs_on_a_full_disk(tmp_path, snippet):
    """The PNG writers (twin report's figures, a sweep's pictures) through twin.fileio."""
    assert full_disk_snippet(tmp_path, snippet) == {}  # no PNG, no temporary file


@needs_mount
def test_scorecard_files_on_a_full_disk(tmp_path):
    """twin score's files: those that fit are whole, the CSV that does not is absent."""
    snippet = (
        "from twin.score import card as c; c.figure = lambda *a, **k: None  # no PNGs\n"
        "crit = dict(ci=[0.1, 0.9], score=0.5, runs=2)\n"
        "card = dict(scenario='tracking', quick=True, success='|e| < 1 deg', controllers="
        "dict(smc=dict(criteria=dict(payload=crit), overall=0.5)))\n"
        "rows = [dict(run=i, controller='smc', rms_error_deg=i / 7) for i in range(5000)]\n"
        "c.write_card(Path(sys.argv[1]), card, rows)"
    )
    files = full_disk_snippet(tmp_path, snippet)
    assert sorted(files) == ["scorecard.json", "scorecard.md"]  # written before the CSV
    assert json.loads(files["scorecard.json"])["controllers"]["smc"]["overall"] == 0.5
    assert files["scorecard.md"].decode().endswith("| **overall** (mean) | **0.50** |\n")


def full_disk_snippet(tmp_path: Path, snippet: str) -> dict[str, bytes]:
    """Runs ``snippet`` (Python; ``sys.argv[1]`` = a full 20 KB tmpfs) in a mount namespace.

    It must end in an OutputError naming ENOSPC, no traceback.  Returns what is left.
    """
    code = (
        "import sys; from pathlib import Path; import numpy as np\n"
        "from twin.fileio import OutputError\ntry:\n"
        + "".join(f"    {line}\n" for line in snippet.splitlines())
        + "except OutputError as err:\n    print(err)\n"
    )
    mnt, keep = tmp_path / "mnt", tmp_path / "keep"
    mnt.mkdir()
    keep.mkdir()
    script = (
        f"mount -t tmpfs -o size=20k tmpfs {mnt} && cd {ROOT} && "
        f"{shlex.join([sys.executable, '-c', code, str(mnt)])}; cp -a {mnt}/. {keep}/"
    )
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "No space left on device" in proc.stdout, proc.stdout
    return {p.name: p.read_bytes() for p in keep.iterdir()}


# -- a read-only folder: refused before any simulation ------------------------------------


@needs_mount
@pytest.mark.parametrize(
    "argv",
    [
        ["run", "step", "--json", "MNT/m.json"],
        ["run", "step", "--npz", "MNT/m.npz"],
        ["run", "step", "--rrd", "MNT/m.rrd"],
        ["reproduce", "--out", "MNT"],
        ["reproduce", "--out", "MNT/new"],
        ["reproduce", "--json", "MNT/r.json"],
        ["report", "--out", "MNT"],
        ["score", "--quick", "--out", "MNT/card"],
        ["sweep", "step", "--grid", "payload_mass=0,1", "--duration", "0.2", "--out", "MNT/s"],
    ],
)
def test_a_read_only_folder_is_refused_at_once(tmp_path, argv):
    rc, out, err, files = in_tmpfs(tmp_path, "ro", argv, simulate=False)
    assert rc != SIMULATED, "a simulation started before the output was checked"
    assert rc == EXIT_OUTPUT
    line = one_line(err)
    assert line.startswith(f"twin {argv[0]}: cannot write") and "Read-only file system" in line
    assert files == {} and out == ""


# -- a name too long, stdout on a full device or a closed pipe ----------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "step", "--duration", "0.2", "--json", f"{LONG}.json"],
        ["run", "step", "--duration", "0.2", "--npz", f"{LONG}.npz"],
        ["run", "step", "--duration", "0.2", "--rrd", f"{LONG}.rrd"],
        ["reproduce", "--out", LONG],
        ["report", "--out", LONG],
    ],
)
def test_a_name_too_long_is_one_line_before_the_work(tmp_path, argv, monkeypatch, capsys):
    """Refused before simulating: the engine's ``mujoco.batch.Batch`` must never be made.

    (Checked by what runs, not by the wall time: a simulation started would end as an
    internal error, exit 1, not as the refusal, exit 3.)
    """
    import mujoco.batch

    def no_simulation(*_args, **_kwargs):
        raise AssertionError("a simulation started before the output was checked")

    monkeypatch.setattr(mujoco.batch, "Batch", no_simulation)
    monkeypatch.chdir(tmp_path)
    assert main(list(argv)) == EXIT_OUTPUT
    assert one_line(capsys.readouterr().err).endswith("File name too long")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["list"], ["run", "step", "--duration", "0.2"]])
def test_stdout_on_a_full_device(argv):
    with open("/dev/full", "w") as full:
        proc = subprocess.run([*TWIN, *argv], stdout=full, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == EXIT_OUTPUT
    assert one_line(proc.stderr).endswith("cannot write '<stdout>': No space left on device")


def test_stdout_on_a_closed_pipe_is_quiet():
    """The reader is gone before twin writes: EPIPE, no message, exit 3."""
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run([*TWIN, "list"], stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    assert proc.returncode == EXIT_OUTPUT
    assert proc.stderr == ""


def test_list_into_head_has_no_traceback():
    proc = subprocess.run(
        f"{shlex.join([*TWIN, 'list'])} | head -1", shell=True, capture_output=True, text=True
    )
    assert proc.stdout == "scenarios:\n"
    assert proc.stderr == ""


# -- refused usage: exit 2 before any work ------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "step", "--npz", "out.json"], "argument --npz: needs a .npz file name"),
        (["run", "step", "--json", "x.npz", "--npz", "x.npz"], "--json: needs a .json file"),
        (["run", "step", "--json", "a", "--rrd", "a"], "--json: needs a .json file name"),
        (["run", "step", "--rrd", "m.npz"], "--rrd: needs a .rrd file name"),
        (["run", "step", "--json", ".json"], "--json: needs a .json file name"),
        (["reproduce", "--out", ".", "--json", "reproduce.json"], "--json and --out would both"),
        (["reproduce", "--out", "d/..", "--json", "./reproduce.json"], "--json and --out would"),
    ],
)
def test_outputs_on_one_path_or_a_wrong_extension_are_refused(tmp_path, argv, message):
    (tmp_path / "d").mkdir()
    proc = twin(*argv, cwd=tmp_path)
    assert proc.returncode == 2
    assert message in one_line(proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # nothing written


def test_two_runs_into_one_json_last_writer_wins_whole(tmp_path):
    """Concurrent runs on one --json: the file is one run's complete body, never a mix."""
    path = tmp_path / "m.json"
    procs = [
        subprocess.Popen(
            [*TWIN, "run", "step", "--duration", "0.3", "--seed", str(s), "--json", str(path)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for s in (1, 2)
    ]
    assert [p.wait() for p in procs] == [0, 0]
    body = json.loads(path.read_text())
    alone, each = {}, tmp_path / "a.json"
    for s in (1, 2):
        main(["run", "step", "--duration", "0.3", "--seed", str(s), "--json", str(each)])
        alone[s] = json.loads(each.read_text())
        each.unlink()
    assert body in (alone[1], alone[2])
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]  # no temporary file left


# -- twin view verifies the recording -----------------------------------------------------


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "step.rrd"
    assert main(["run", "step", "--duration", "0.3", "--rrd", str(path)]) == 0
    return path


def test_view_accepts_a_valid_recording(recording):
    proc = twin("view", str(recording), env={**os.environ, "DISPLAY": ""})
    assert proc.returncode == 0, proc.stderr
    assert f"rerun --serve-web {recording}" in proc.stdout


@pytest.mark.parametrize(
    ("make", "problem"),
    [
        (lambda b: b[: len(b) // 2], "is truncated"),
        (lambda b: b[:-1], "is truncated"),
        (lambda b: np.random.default_rng(0).bytes(20_000), "is not a Rerun recording"),
        (lambda b: b[:300_000] + bytes(100_000) + b[400_000:], "cannot be decoded"),
        (lambda b: b"", "is empty"),
    ],
    ids=["half", "last-byte", "random", "zeroed-middle", "empty"],
)
def test_view_refuses_a_broken_recording(tmp_path, recording, make, problem):
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(make(recording.read_bytes()))
    proc = twin("view", str(bad))
    assert proc.returncode == 2
    assert problem in one_line(proc.stderr)


def test_view_refuses_an_npz(tmp_path):
    npz = tmp_path / "m.npz"
    assert main(["run", "step", "--duration", "0.2", "--npz", str(npz)]) == 0
    proc = twin("view", str(npz))
    assert proc.returncode == 2
    assert "a zip file: an .npz?" in one_line(proc.stderr)


# -- no traceback, whatever happens -------------------------------------------------------


def test_an_unexpected_exception_is_one_line_and_exit_1(monkeypatch, capsys):
    def broken(_):
        raise KeyError("boom\nsecond line")

    monkeypatch.setitem(cli.HANDLERS, "list", broken)
    assert main(["list"]) == 1
    line = one_line(capsys.readouterr().err)
    assert line == "twin list: internal error: KeyError: 'boom\\nsecond line' (please report)"


def test_sigterm_outside_a_sweep_is_one_line_143(tmp_path):
    """A long command (reproduce) stopped by SIGTERM: one line, exit 143, no traceback.

    The signal is sent once the simulation is seen running (its progress bar, drawn on a
    terminal at the first simulated second), not after a guessed sleep: on a loaded
    machine the start-up alone can take longer than any fixed wait.
    """
    primary, secondary = pty.openpty()  # stderr a terminal: the bar shows the run started
    fcntl.ioctl(secondary, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 0 cols: no bar
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin", "reproduce", "--json", str(tmp_path / "r.json")],
        stdout=subprocess.PIPE, stderr=secondary, text=True,
    )  # fmt: skip
    os.close(secondary)
    seen = _read_until(primary, proc, b"twin reproduce")
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)  # a hang guard, not a speed check
    seen += _read_until(primary, proc, None)
    os.close(primary)
    assert proc.returncode == 143
    text = seen.decode(errors="replace").replace("\r", "\n")
    assert "Traceback" not in text
    # the bar's last state, then the one line (the bar leaves no newline before it)
    assert text.rstrip().endswith("twin reproduce: terminated (SIGTERM)"), text
    assert text.count("terminated") == 1  # said once
    assert not (tmp_path / "r.json").exists()  # nothing half-written


def _read_until(fd: int, proc: subprocess.Popen, needle: bytes | None) -> bytes:
    """Reads the terminal ``fd`` until ``needle`` is seen (None: until it closes).

    A 300 s deadline guards against a hang only (reproduce takes ~11 s alone).
    """
    seen, end = b"", time.monotonic() + 300
    while needle is None or needle not in seen:
        assert time.monotonic() < end, seen
        if needle is not None:
            assert proc.poll() is None, seen  # the command must still be running
        ready, _, _ = select.select([fd], [], [], 1.0)
        if not ready:
            continue
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # EIO: the command closed its terminal
            break
        if not chunk:
            break
        seen += chunk
    return seen
