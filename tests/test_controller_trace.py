"""A user's controller that fails: its one line, then the frames in the user's own file.

Without ``--debug`` the command prints only the frames inside the user's file (never the
twin's, never a traceback); with ``--debug`` (on the command or on ``twin``) the whole
traceback; JSON keeps the one line.  The frames travel with the failure (``trace``).
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

import twin
from twin.sim.contract import ControllerError
from twin.sim.log import PhysicsError
from twin.sim.trace import HEADER, ROW_HEADER

LAW = """\
import numpy as np


def check(t, start):
    if t >= start:
        raise RuntimeError("oops")  # RAISE


class MyLaw:
    def __init__(self, start=0.1, bad_init=False):
        if bad_init:
            raise ValueError("no such gain")  # INIT
        self.start = start

    def reset(self):
        pass

    def helper(self, obs):
        check(obs.t[0], self.start)  # HELPER
        return np.zeros(obs.t.shape)

    def __call__(self, obs):
        return self.helper(obs)  # CALL


class WrongShape:
    def reset(self):
        pass

    def __call__(self, obs):
        return np.zeros(3)
"""


def line_of(tag: str) -> int:
    return next(i for i, text in enumerate(LAW.splitlines(), 1) if f"# {tag}" in text)


def twin_cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="200")
    return subprocess.run(
        [sys.executable, "-m", "twin", *argv], capture_output=True, text=True, cwd=cwd, env=env
    )


@pytest.fixture
def law(tmp_path: Path) -> Path:
    path = tmp_path / "my_law.py"
    path.write_text(LAW)
    return path


def frames(stderr: str) -> list[tuple[str, int]]:
    """(file, line) of each ``File "...", line N`` in the output."""
    out = []
    for text in stderr.splitlines():
        text = text.strip()
        if text.startswith('File "'):
            file, rest = text[6:].split('", line ', 1)
            out.append((file, int(rest.split(",")[0])))
    return out


def test_a_failure_later_in_the_run_shows_the_users_frames_only(law: Path, tmp_path: Path):
    out = tmp_path / "m.json"
    proc = twin_cli(
        "run", "step", "--controller", f"{law}:MyLaw", "--duration", "0.3", "--json", str(out),
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    first = next(i for i, text in enumerate(lines) if "simulation failed" in text)
    assert "controller MyLaw: raised RuntimeError: oops (sample 290)" in lines[first]
    assert lines[first + 1] + "\n" == HEADER
    assert frames(proc.stderr) == [
        (str(law), line_of("CALL")),
        (str(law), line_of("HELPER")),
        (str(law), line_of("RAISE")),
    ]
    assert 'raise RuntimeError("oops")  # RAISE' in proc.stderr  # the source line
    assert "Traceback" not in proc.stderr and "twin/sim" not in proc.stderr
    text = out.read_text()  # JSON: the one line only
    assert "oops" in text and "my_law.py" not in text and HEADER.strip() not in text
    json.loads(text)


@pytest.mark.parametrize("where", ["command", "global"])
def test_debug_shows_the_whole_traceback(law: Path, tmp_path: Path, where: str):
    argv = ["run", "step", "--controller", f"{law}:MyLaw", "--duration", "0.3"]
    argv = [*argv, "--debug"] if where == "command" else ["--debug", *argv]
    proc = twin_cli(*argv, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback (most recent call last):" in proc.stderr
    found = frames(proc.stderr)
    twin_dir = str(Path(twin.__file__).resolve().parent)
    assert any(f.startswith(twin_dir) and f.endswith("engine.py") for f, _ in found)
    assert any(f.endswith("control.py") for f, _ in found)
    assert (str(law), line_of("RAISE")) in found
    assert proc.stderr.rstrip().endswith("RuntimeError: oops")
    assert HEADER.strip() not in proc.stderr


def test_a_raise_at_the_first_sample_exits_2_with_the_frames(law: Path, tmp_path: Path):
    spec = f"{law}:MyLaw"
    proc = twin_cli("run", "step", "--controller", spec, "--set", "ctrl.start=0", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert "raised RuntimeError: oops (at the first sample)" in lines[0]
    assert lines[1] + "\n" == HEADER
    assert frames(proc.stderr) == [
        (str(law), line_of("CALL")),
        (str(law), line_of("HELPER")),
        (str(law), line_of("RAISE")),
    ]


def test_a_raising_constructor_shows_its_frame(law: Path, tmp_path: Path):
    spec = f"{law}:MyLaw"
    argv = ["run", "step", "--controller", spec, "--set", "ctrl.bad_init=true"]
    proc = twin_cli(*argv, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "controller MyLaw: ValueError: no such gain" in proc.stderr.splitlines()[0]
    assert frames(proc.stderr) == [(str(law), line_of("INIT"))]


def test_a_contract_break_has_no_frame_of_the_user_so_one_line(law: Path, tmp_path: Path):
    proc = twin_cli("run", "step", "--controller", f"{law}:WrongShape", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "returned torque of shape" in lines[0], proc.stderr
    debug = twin_cli("run", "step", "--controller", f"{law}:WrongShape", "--debug", cwd=tmp_path)
    assert "Traceback (most recent call last):" in debug.stderr
    assert debug.stderr.splitlines()[0] == lines[0]


def test_the_trace_travels_with_the_failure_in_the_api(law: Path):
    from twin.scenarios.controllers import parse_controller

    cls = parse_controller(f"{law}:MyLaw").target
    with pytest.raises(PhysicsError) as caught:
        twin.simulate(controller=cls(), duration=0.3)
    trace = caught.value.trace
    assert [(f, n, fn) for f, n, fn, _ in trace.frames] == [
        (str(law), line_of("CALL"), "__call__"),
        (str(law), line_of("HELPER"), "helper"),
        (str(law), line_of("RAISE"), "check"),
    ]
    assert "Traceback (most recent call last):" in trace.full
    assert pickle.loads(pickle.dumps(trace)) == trace  # a sweep on Ray pickles it
    with pytest.raises(ControllerError) as first:
        twin.simulate(controller=cls(start=0.0), duration=0.1)
    assert [n for _, n, _, _ in first.value.trace.frames][-1] == line_of("RAISE")


def test_a_builtin_controller_failure_has_no_user_frames():
    """A twin controller that raises inside its own code: the trace's whole traceback
    holds its frames, none of them counts as the user's."""
    from twin.controllers.passive import SlidingMode
    from twin.plant.nominal import nominal_params
    from twin.sim.trace import capture

    law = SlidingMode(nominal_params())
    try:
        law(None)  # no observation: raises inside controllers/passive.py
    except AttributeError as err:
        trace = capture(err, law)
    assert "passive.py" in trace.full  # the frame is there, in the twin's own code
    assert trace.frames == () and trace.user_text() == ""


def test_a_sweep_variant_that_fails_midway_shows_the_users_frames(law: Path, tmp_path: Path):
    """Variant 1 raises at 0.1 s: the sweep ends (exit 0), names it and shows its frames;
    variants.jsonl keeps them as the row's ``trace``, variants.csv does not."""
    argv = ["sweep", "step", "--controller", f"{law}:MyLaw", "--duration", "0.3"]
    argv += ["--grid", "ctrl.start=1,0.1", "--out", str(tmp_path / "s")]
    proc = twin_cli(*argv, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    head = next(i for i, text in enumerate(lines) if "runs failed" in text)
    assert lines[head].startswith("twin sweep: 1 of 2 runs failed; the first: variant 1 (MyLaw)")
    assert "raised RuntimeError: oops (sample 290)" in lines[head]
    assert lines[head + 1] + "\n" == ROW_HEADER
    law_frames = [(str(law), line_of(t)) for t in ("CALL", "HELPER", "RAISE")]
    assert frames(proc.stderr) == law_frames
    assert "Traceback" not in proc.stderr and "twin/sim" not in proc.stderr
    rows = [json.loads(x) for x in (tmp_path / "s" / "variants.jsonl").read_text().splitlines()]
    assert "trace" not in rows[0] and rows[1]["failed"]
    assert [(f, n) for f, n, _, _ in rows[1]["trace"]] == law_frames
    assert "my_law.py" not in (tmp_path / "s" / "variants.csv").read_text()
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert "my_law.py" not in json.dumps(summary)  # the summary keeps the one line


def test_a_scorecard_whose_runs_fail_says_so_with_the_frames(law: Path, tmp_path: Path):
    """Every run raises at 0.1 s: the card is written (all scores 0), and stderr names
    the failed runs, the first one and where in the user's file."""
    argv = ["score", "--scenario", "step", "--controller", f"{law}:MyLaw", "--quick"]
    proc = twin_cli(*argv, "--out", str(tmp_path / "card"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    head = next(i for i, text in enumerate(lines) if "runs failed" in text)
    runs = len((tmp_path / "card" / "variants.jsonl").read_text().splitlines())
    first = f"twin score: {runs} of {runs} runs failed; the first: variant 0 (MyLaw, model "
    assert lines[head].startswith(first)
    assert frames(proc.stderr) == [(str(law), line_of(t)) for t in ("CALL", "HELPER", "RAISE")]
    assert "trace" not in (tmp_path / "card" / "variants.csv").read_text().splitlines()[0]


def test_debug_shows_the_traceback_of_any_refused_input_too(tmp_path: Path):
    """``--debug`` on an error that is not a controller's (an unknown sweep parameter):
    the one line, then the whole traceback ending with the error; without it the line only."""
    argv = ["sweep", "tracking", "--grid", "nope=1", "--out", str(tmp_path / "s")]
    plain, debug = twin_cli(*argv, cwd=tmp_path), twin_cli(*argv, "--debug", cwd=tmp_path)
    assert plain.returncode == debug.returncode == 2
    line = plain.stderr.strip()
    assert line.startswith("twin sweep: error: unknown parameter 'nope'") and "\n" not in line
    assert debug.stderr.startswith(line + "\n" + "Traceback (most recent call last):")
    assert debug.stderr.rstrip().endswith(line.removeprefix("twin sweep: error: "))
