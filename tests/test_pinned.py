"""The twin's outputs are pinned to the bit (scripts/pin.py, tests/pins/digests.json).

The commands of ``scripts/pin.py`` run once for the module (about 40 s on the 2-core
machine of docs/pinning.md: reproduce beside a quick scorecard) and every file they write is
compared with its pinned digest: a change names the file and the array, CSV column or JSON
key path that moved.  A deliberate change is re-pinned as docs/pinning.md says.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from packaging.requirements import Requirement

from tests.repo_files import ROOT, load_module

pin = load_module("scripts/pin.py")
PINNED = json.loads(pin.PINS.read_text())


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    """Every pinned file's digest, recomputed here (one run of every command)."""
    problem = pin.version_problem(PINNED["checked_on"])
    if problem is not None:
        pytest.fail(problem)
    here = pin.checked_on()["platform"]
    if here != PINNED["checked_on"]["platform"]:
        # Last bits are the platform's (its libm, SIMD paths, the compiler's fused
        # multiply-adds): the digests hold on the platform they were checked on, which CI runs.
        pytest.skip(f"digests checked on {PINNED['checked_on']['platform']}, this is {here}")
    return pin.digests(tmp_path_factory.mktemp("pins"))


@pytest.mark.parametrize("name", list(PINNED["files"]))
def test_output_is_as_pinned(computed, name):
    diffs = pin.compare(name, PINNED["files"][name], computed.get(name))
    numpy_then, numpy_now = PINNED["checked_on"]["numpy"], np.__version__
    if diffs and numpy_then != numpy_now:
        diffs.append(f"(pinned with numpy {numpy_then}, this is numpy {numpy_now})")
    assert not diffs, "\n".join(diffs)


def test_every_output_is_pinned(computed):
    assert set(computed) == set(PINNED["files"]), pin.check(PINNED["files"], computed)


def test_the_package_admits_only_the_checked_mujoco():
    """pyproject's mujoco range = the versions the digests were checked on (no other)."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (mujoco,) = [Requirement(d) for d in deps if Requirement(d).name == "mujoco"]
    checked = PINNED["checked_on"]["mujoco"]
    assert all(mujoco.specifier.contains(v) for v in checked), (str(mujoco), checked)
    major, minor, patch = (int(x) for x in checked[-1].split("."))
    unchecked = [f"{major}.{minor}.{patch + 1}", f"{major}.{minor + 1}.0", f"{major + 1}.0.0"]
    assert not any(mujoco.specifier.contains(v) for v in unchecked), str(mujoco)


def test_pins_record_versions_and_commands():
    assert PINNED["format"] == pin.FORMAT
    assert set(PINNED["checked_on"]) == {"mujoco", "numpy", "python", "platform"}
    assert [list(map(list, c)) for c in pin.CHAINS] == PINNED["commands"]


# The check can fail: one last-bit change in each kind of file is named.


def test_a_changed_array_is_named(tmp_path):
    q = np.linspace(0.0, 1.0, 50)
    np.savez(tmp_path / "a.npz", **{"smc/q": q, "smc/t": q})
    before = pin.digest_file(tmp_path / "a.npz")
    q[17] = np.nextafter(q[17], 2.0)  # one ulp
    np.savez(tmp_path / "a.npz", **{"smc/q": q, "smc/t": np.linspace(0.0, 1.0, 50)})
    (line,) = pin.compare("reproduce/x.npz", before, pin.digest_file(tmp_path / "a.npz"))
    assert line.startswith("reproduce/x.npz: smc/q changed (sha256 ")
    np.savez(tmp_path / "a.npz", **{"smc/q": q.astype(np.float32), "smc/t": q[:-1]})
    lines = pin.compare("x.npz", before, pin.digest_file(tmp_path / "a.npz"))
    assert "x.npz: smc/q changed dtype (<f8 -> <f4)" in lines
    assert "x.npz: smc/t changed shape ([50] -> [49])" in lines


def test_a_changed_csv_cell_is_named():
    text = "# seed: 0\nt,dac,tach\n0.0,1,2\n0.5,3,4\n"
    before = {"csv": pin.csv_digest(text.encode())}

    def diff(old, new):
        return pin.compare(
            "rig.csv", before, {"csv": pin.csv_digest(text.replace(old, new).encode())}
        )

    (line,) = diff("3,4", "3,5")
    assert line.startswith("rig.csv: column tach changed (sha256 ")
    assert diff("seed: 0", "seed: 1") == ["rig.csv: metadata 'seed' changed ('0' -> '1')"]
    assert diff("t,dac,tach", "t,tach,dac")[0].startswith("rig.csv: columns changed")
    (line,) = diff("\n", "\r\n")
    assert line.startswith("rig.csv: file bytes changed, the cells did not")


def test_a_changed_json_value_is_named(tmp_path):
    body = {"parameters": {"m": {"value": 0.3, "std": None}}, "x": [0.0, 1.0], "seconds": 2.0}
    (tmp_path / "c.json").write_text(json.dumps(body))
    before = pin.digest_file(tmp_path / "c.json", ["seconds"])
    body["seconds"] = 9.0  # excluded: no difference
    body["parameters"]["m"]["value"] = 0.30000000000000004
    body["x"][0] = -0.0  # equal as numbers, not as bits
    (tmp_path / "c.json").write_text(json.dumps(body))
    lines = pin.compare("c.json", before, pin.digest_file(tmp_path / "c.json", ["seconds"]))
    assert lines == [
        "c.json: parameters/m/value changed (0.3 -> 0.30000000000000004)",
        "c.json: x/0 changed (0.0 -> -0.0)",
    ]


def test_a_missing_or_new_output_is_named():
    assert pin.check({"a.csv": {"csv": {}}}, {"b.csv": {"csv": {}}}) == [
        "a.csv: not written",
        "b.csv: new, not pinned",
    ]


def test_another_mujoco_fails_naming_it():
    problem = pin.version_problem({**PINNED["checked_on"], "mujoco": ["0.0.1"]})
    assert problem is not None and "checked on mujoco 0.0.1" in problem


def test_repinning_keeps_the_mujoco_versions_only_of_equal_digests(tmp_path):
    files = {"a.csv": {"csv": pin.csv_digest(b"t\n0.0\n")}}
    old = tmp_path / "digests.json"
    old.write_text(json.dumps({"checked_on": {"mujoco": ["4.0.0"]}, "files": files}))
    here = pin.checked_on()["mujoco"]
    assert pin._checked_on(old, files)["mujoco"] == ["4.0.0", *here]
    moved = {"a.csv": {"csv": pin.csv_digest(b"t\n0.5\n")}}
    assert pin._checked_on(old, moved)["mujoco"] == here
    assert pin._checked_on(tmp_path / "none.json", files)["mujoco"] == here
