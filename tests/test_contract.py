"""Your own controller: the documented example on every path, and every way it can break."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.controllers.passive import ComputedTorque
from twin.controllers.references import CosineTracking
from twin.scenarios.runs import run_scenario
from twin.sim.contract import ControllerError
from twin.sim.goal import Goal

ROOT = Path(__file__).resolve().parents[1]


def doc_example() -> str:
    """The complete example controller of docs/controllers.md (the block defining it)."""
    blocks = re.findall(
        r"```python\n(.*?)```", (ROOT / "docs" / "controllers.md").read_text(), re.S
    )
    return next(b for b in blocks if "class CoupledPD" in b)


@pytest.fixture
def law_dir(tmp_path: Path) -> Path:
    """A folder outside the project holding the documented example as coupled_pd.py."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    (folder / "coupled_pd.py").write_text(doc_example())
    return folder


def twin_cli(*argv: str, cwd: Path | None = None, pythonpath: Path | None = None):
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    return subprocess.run(
        [sys.executable, "-m", "twin", *argv], capture_output=True, text=True, cwd=cwd, env=env
    )


def test_example_runs_on_every_path_with_identical_metrics(law_dir: Path, tmp_path: Path):
    """file.py:Class and module:Class in twin run, twin sweep (ctrl. grid), a TOML sweep and
    the Python API: the same controller and parameters give bit-identical metrics."""
    spec = f"{law_dir / 'coupled_pd.py'}:CoupledPD"
    seed = ["--set", "seed=1"]  # variant 1 of a sweep runs with seed 0 + 1
    run_json = tmp_path / "run.json"
    proc = twin_cli("run", "tracking", "--controller", spec, "--set", "ctrl.kp=400", *seed,
                    "--json", str(run_json), "--duration", "1")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    by_run = json.loads(run_json.read_text())["results"]["CoupledPD"]

    mod_json = tmp_path / "mod.json"
    proc = twin_cli("run", "tracking", "--controller", "coupled_pd:CoupledPD", "--set",
                    "ctrl.kp=400", *seed, "--json", str(mod_json), "--duration", "1",
                    cwd=tmp_path, pythonpath=law_dir)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    by_module = json.loads(mod_json.read_text())["results"]["CoupledPD"]

    out = tmp_path / "sweep"
    proc = twin_cli("sweep", "tracking", "--controller", spec, "--grid", "ctrl.kp=100,400",
                    "--duration", "1", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in (out / "variants.jsonl").read_text().splitlines()]
    by_sweep = next(r for r in rows if r["ctrl.kp"] == 400)
    assert by_sweep["controller"] == "CoupledPD" and by_sweep["variant"] == 1

    toml = tmp_path / "s.toml"
    toml.write_text(
        'scenario = "tracking"\nduration = 1.0\ncontrollers = ["coupled_pd:CoupledPD"]\n'
        "[grid]\nctrl.kp = [100, 400]\n"
    )
    proc = twin_cli("sweep", "--file", str(toml), "--out", str(tmp_path / "toml"),
                    cwd=tmp_path, pythonpath=law_dir)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = (tmp_path / "toml" / "variants.jsonl").read_text().splitlines()
    by_toml = next(r for r in map(json.loads, lines) if r["ctrl.kp"] == 400)

    api = run_scenario("tracking", [spec], duration=1.0, values={"ctrl.kp": 400, "seed": 1})
    by_api = json.loads(json.dumps(api.runs["CoupledPD"].metrics))  # as the files hold it

    assert by_run["rms_error_deg"] > 0
    for other in (by_module, by_api):
        assert other == by_run
    for row in (by_sweep, by_toml):
        assert {k: row[k] for k in by_run if k != "shoulder_range_deg"} == {
            k: v for k, v in by_run.items() if k != "shoulder_range_deg"
        }
        assert row["shoulder_range_deg"] == by_run["shoulder_range_deg"]


def test_example_equals_the_builtin_computed_torque(law_dir: Path):
    """The example is eq. (39) computed torque written out: the same log, bit for bit."""
    sys.path.insert(0, str(law_dir))
    try:
        from coupled_pd import CoupledPD
    finally:
        sys.path.remove(str(law_dir))
    kwargs = dict(duration=0.5, config=twin.PlantConfig(), goal=Goal(CosineTracking()), seed=3)
    mine = twin.simulate(controller=CoupledPD(kp=400.0), **kwargs)
    builtin = twin.simulate(controller=ComputedTorque(kp=400.0), **kwargs)
    for key in ("z", "q", "u_cmd", "u_applied", "q_ref", "qdd_ref"):
        np.testing.assert_array_equal(getattr(mine.log, key), getattr(builtin.log, key))
    np.testing.assert_array_equal(mine.log.e, mine.log.q_meas - mine.log.q_ref)


def test_the_engine_logs_the_reference_the_controller_saw():
    """No echo needed: q_ref etc. are logged by the engine, exactly eq. (45)."""

    class Hold:
        def reset(self):
            pass

        def __call__(self, obs):
            self.seen = obs.q_ref.copy()
            return np.zeros(obs.t.shape)

    law = Hold()
    r = twin.simulate(controller=law, duration=0.1, goal=Goal(CosineTracking()))
    q, qd, qdd = (np.zeros(r.log.length) for _ in range(3))
    CosineTracking()(r.log.t, q, qd, qdd)
    np.testing.assert_array_equal(r.log.q_ref, q)
    np.testing.assert_array_equal(r.log.qdd_ref, qdd)
    assert law.seen[0] == q[-1]


BROKEN = {
    "no_reset": ("class Law:\n    def __call__(self, obs):\n        return obs.t * 0\n",
                 "controller Law: has no reset() method"),
    "shape": ("class Law:\n    def reset(self): pass\n"
              "    def __call__(self, obs):\n        return np.zeros(3)\n",
              "controller Law: returned torque of shape (3,), expected (1,)"),
    "list": ("class Law:\n    def reset(self): pass\n"
             "    def __call__(self, obs):\n        return [0.0]\n",
             "controller Law: returned list as torque, expected a numpy array (1,)"),
    "int": ("class Law:\n    def reset(self): pass\n"
            "    def __call__(self, obs):\n        return np.zeros(1, dtype=int)\n",
            "expected float64"),
    "raises": ("class Law:\n    def reset(self): pass\n"
               "    def __call__(self, obs):\n        return 1 / 0\n",
               "controller Law: raised ZeroDivisionError: division by zero"),
    "telemetry": ("class Law:\n    telemetry_names = ('gain',)\n    telemetry = {}\n"
                  "    def reset(self): pass\n"
                  "    def __call__(self, obs):\n        return np.zeros(1)\n",
                  "controller Law: telemetry lacks the declared channel 'gain'"),
    "reserved": ("class Law:\n    telemetry_names = ('q_ref',)\n    def reset(self): pass\n"
                 "    def __call__(self, obs):\n        return np.zeros(1)\n",
                 "telemetry name 'q_ref' is not a new identifier"),
    "keyword": ("class Law:\n    def __init__(self, *, kp=1.0): pass\n"
                "    def reset(self): pass\n"
                "    def __call__(self, obs):\n        return np.zeros(1)\n",
                "parameter ctrl.gain: no controller of the run takes keyword 'gain'; "
                "signatures: Law(*, kp=1.0)"),
    "syntax": ("class Law(:\n", "does not import: SyntaxError"),
    "import": ("import not_a_module_anywhere\n", "does not import: ModuleNotFoundError"),
}  # fmt: skip


#: The cases whose exception passed through the user's file: its frames follow the line
#: (the line of the file that raised, as Python prints it; tests/test_controller_trace.py).
USER_FRAMES = {"raises": (5, "return 1 / 0"), "import": (2, "import not_a_module_anywhere")}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_controller_is_one_line_and_exit_2(tmp_path: Path, case: str):
    source, needle = BROKEN[case]
    law = tmp_path / "law.py"
    law.write_text("import numpy as np\n" + source)
    extra = ["--set", "ctrl.gain=2"] if case == "keyword" else []
    proc = twin_cli("run", "step", "--controller", f"{law}:Law", *extra, "--duration", "0.1")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert needle in lines[0], proc.stderr
    if case in USER_FRAMES:  # the one line, then the frames in the user's file only
        line, source_line = USER_FRAMES[case]
        assert lines[1].startswith("your code (most recent call last")
        assert lines[2:] == [f'  File "{law}", line {line}, in ' + lines[2].split(" in ")[-1],
                             f"    {source_line}"], proc.stderr  # fmt: skip
    else:
        assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("nowhere.py:Law", "controller file 'nowhere.py' does not exist"),
        ("twin.controllers.passive:Nope", "has no class 'Nope'"),
        ("no_such_package.mod:Law", "controller module 'no_such_package.mod' does not import"),
        ("smc:", "expected a built-in"),
    ],
)
def test_bad_specs_exit_2(spec: str, needle: str):
    proc = twin_cli("run", "step", "--controller", spec)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_failure_later_in_the_run_exits_1_with_the_log(tmp_path: Path):
    law = tmp_path / "late.py"
    law.write_text(
        "import numpy as np\n"
        "class Late:\n"
        "    def reset(self):\n        pass\n"
        "    def __call__(self, obs):\n"
        "        if obs.t[0] >= 0.1:\n            raise RuntimeError('sensor lost')\n"
        "        return np.zeros(obs.t.shape)\n"
    )
    npz = tmp_path / "late.npz"
    proc = twin_cli("run", "step", "--controller", f"{law}:Late", "--npz", str(npz))
    assert proc.returncode == 1
    assert "controller Late: raised RuntimeError: sensor lost" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(np.load(npz)["Late/t"]) == 290  # 0.1 s kept


def test_api_raises_controller_error_before_the_run():
    class Wrong:
        def reset(self):
            pass

        def __call__(self, obs):
            return np.zeros(2)

    with pytest.raises(ControllerError, match=r"controller Wrong: returned torque of shape"):
        twin.simulate(controller=Wrong(), duration=0.1)


def test_same_name_twice_is_refused():
    with pytest.raises(ValueError, match="controller 'smc' is given twice"):
        run_scenario("tracking", ["smc", "smc"], duration=0.1)


def test_builtin_gains_are_ctrl_parameters_in_run_and_sweep():
    """`--set ctrl.lam` reaches SlidingMode; ctc (no lam) keeps its defaults."""
    base = run_scenario("paper-sim", duration=0.5)
    tuned = run_scenario("paper-sim", duration=0.5, values={"ctrl.lam": 20.0})
    smc, ctc = "smc", "ctc"
    assert tuned.runs[smc].metrics != base.runs[smc].metrics
    assert tuned.runs[ctc].metrics == base.runs[ctc].metrics


def test_public_names_match_the_code_and_the_docs():
    """The observation fields and the log channels are listed once in code; the docs table
    names each of them (docs/controllers.md)."""
    import dataclasses

    from twin.controllers.base import OBSERVATION_FIELDS, Observation
    from twin.sim.log import CHANNELS, FLAGS

    assert [f.name for f in dataclasses.fields(Observation)] == list(OBSERVATION_FIELDS)
    doc = (ROOT / "docs" / "controllers.md").read_text()
    for name in (*OBSERVATION_FIELDS, *CHANNELS, *FLAGS):
        assert f"`{name}`" in doc, name


class _JointPD:
    """A PD on the shoulder with a kick on the elbow's rate, written on the named fields or
    on ``theta`` / ``thetad``; it checks, every sample, that both forms are one memory."""

    def __init__(self, vectors: bool):
        self.vectors, self.calls = vectors, 0

    def reset(self):
        self.calls = 0

    def __call__(self, obs):
        self.calls += 1
        assert obs.theta.shape == obs.thetad.shape == (obs.t.shape[0], 2)
        assert np.shares_memory(obs.theta, obs.z) and np.shares_memory(obs.theta, obs.q)
        assert np.shares_memory(obs.thetad, obs.zd) and np.shares_memory(obs.thetad, obs.qd)
        if self.vectors:
            z, q, zd, qd = obs.theta[:, 0], obs.theta[:, 1], obs.thetad[:, 0], obs.thetad[:, 1]
        else:
            z, q, zd, qd = obs.z, obs.q, obs.zd, obs.qd
        return 40.0 * (0.5 - z) - 4.0 * zd + 0.5 * q - 0.1 * qd


def test_theta_and_thetad_are_the_named_fields_as_vectors():
    """Issue 18: the observation's (B, n) arrays are views of the paper's named fields, so
    a law on either form gives the same run to the bit (every channel of the log)."""
    logs = []
    for vectors in (False, True):
        law = _JointPD(vectors)
        logs.append(twin.simulate(controller=law, duration=0.3, seed=2).log)
        assert law.calls == 870  # 0.3 s at 2.9 kHz: the checks above ran every sample
    named, vector = logs
    assert np.abs(named.z).max() > 0.01  # the arm moved: not a comparison of zeros
    for channel in ("z", "q", "zd_meas", "qd_meas", "u_cmd", "u_applied"):
        assert np.array_equal(getattr(named, channel), getattr(vector, channel)), channel


def test_writing_theta_names_the_field(tmp_path: Path):
    """A write into ``theta`` is refused like one into ``z`` (read-only views)."""
    law = tmp_path / "writes_theta.py"
    law.write_text(
        "import numpy as np\n"
        "class WritesTheta:\n"
        "    def reset(self):\n"
        "        pass\n"
        "    def __call__(self, obs):\n"
        "        obs.theta[:, 0] = 0.0\n"
        "        return np.zeros(obs.t.shape)\n"
    )
    proc = twin_cli("run", "step", "--controller", f"{law}:WritesTheta", "--duration", "0.1")
    assert proc.returncode == 2, proc.stderr
    assert "wrote into the observation's theta (read-only" in proc.stderr
