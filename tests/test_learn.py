"""examples/learn: the trainer runs and writes a policy that twin run takes as a controller."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

LEARN = Path(__file__).resolve().parents[1] / "examples" / "learn"


def test_a_tiny_training_writes_a_policy_twin_run_accepts(tmp_path):
    out = tmp_path / "tiny.npz"
    train = [sys.executable, str(LEARN / "train.py"), "--out", str(out), "--envs", "4",
             "--elite", "2", "--iterations", "2", "--duration", "0.02", "--randomize"]  # fmt: skip
    proc = subprocess.run(train, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with np.load(out) as f:
        assert f["w"].shape == (8,) and f["curve"].shape == (2, 5)
        assert json.loads(str(f["settings"]))["randomize_ranges"]["payload_mass"] == [0.0, 1.5]
    controller = tmp_path / "tiny.py"
    controller.write_text(
        f"import sys\nsys.path.insert(0, {str(LEARN)!r})\nfrom policy import LinearPolicy\n\n"
        f"class Tiny(LinearPolicy):\n    def __init__(self):\n"
        f"        super().__init__({str(out)!r})\n"
    )
    run = [sys.executable, "-m", "twin", "run", "tracking", "--duration", "0.05",
           "--controller", f"{controller}:Tiny", "--json", str(tmp_path / "m.json")]  # fmt: skip
    proc = subprocess.run(run, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "m.json").read_text())["results"]["Tiny"]
    assert metrics["rms_error_deg"] >= 0 and metrics["max_torque_nm"] > 0


def test_the_shipped_policies_run_as_controllers(tmp_path):
    run = [sys.executable, "-m", "twin", "run", "tracking", "--duration", "0.1", "--json",
           str(tmp_path / "m.json"), "--controller", f"{LEARN / 'policy.py'}:Randomized",
           "--controller", f"{LEARN / 'policy.py'}:Nominal"]  # fmt: skip
    proc = subprocess.run(run, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    results = json.loads((tmp_path / "m.json").read_text())["results"]
    assert set(results) == {"Randomized", "Nominal"}
