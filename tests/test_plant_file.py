"""The plant file (``--plant``, docs/plant-file.md): round trip, refusals, and every command.

A plant file's values are the base of every run: ``twin run --plant F`` equals ``twin run
--set`` with the same values bit for bit, ``--set`` overrides the file, a sweep with a
plant equals the sweep with the same values as one-value grids, and a resume with another
plant is refused.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import tomllib
from pathlib import Path

import numpy as np
import pytest

from twin.cli.common import run_values
from twin.cli.main import main
from twin.cli.parser import build_parser
from twin.cli.sweep import sweep_spec
from twin.rig.logs import read_log
from twin.scenarios.parameters import INTEGER, PARAMETERS
from twin.scenarios.plant_file import (
    FORMAT,
    NOT_IDENTIFIABLE,
    plant_names,
    plant_text,
    read_plant,
    read_plant_file,
    write_plant,
)
from twin.score import run as score_run
from twin.sweeps.manifest import spec_hash
from twin.sweeps.spec import SweepSpec, canonical, read_sweep_file, variants

#: A plant of three parameters, values whose shortest repr has 16-17 digits.
VALUES = {
    "payload_mass": math.pi / 10,
    "friction_coulomb": math.sqrt(0.5),
    "encoder_counts": 2000,
}
SET = [f"--set={k}={v!r}" for k, v in VALUES.items()]  # the same values by --set
SHORT = ["--duration", "0.3", "--seed", "4"]  # 0.3 s: 870 samples, enough to differ


def _bits(x: float | int) -> tuple[type, bytes]:
    """A value's type and exact bits (-0.0 != 0.0 here; equal floats are equal bits)."""
    return type(x), struct.pack("<d", x) if isinstance(x, float) else str(x).encode()


def _plant(tmp_path: Path, values=VALUES, name: str = "plant.toml") -> Path:
    path = tmp_path / name
    write_plant(path, values, comment_lines=["test plant"])
    return path


def _domain_value(name: str, rng: np.random.Generator) -> float | int:
    """A random value inside a parameter's domain, over many orders of magnitude."""
    _, low, high, _ = PARAMETERS[name]
    if name in INTEGER:
        return int(rng.integers(max(int(low), 1), int(min(high or 4096, 4096)) + 1))
    # u 10^e <= 1 is inside every plant domain (and PlantConfig's rules: b-bound < 1, ...)
    return float(rng.uniform(0.0, 1.0) * 10.0 ** rng.integers(-300, 1))


def test_round_trip_is_bit_for_bit(tmp_path):
    rng = np.random.default_rng(12)
    specials = [0.1 + 0.2, 1 / 3, 5e-324, 2.2250738585072014e-308, 1 - 2**-53, -0.0, 0.0]
    names = plant_names()
    for trial in range(20):
        values = {n: _domain_value(n, rng) for n in names}
        values["payload_mass"] = specials[trial % len(specials)]  # -0.0 passes >= 0
        path = tmp_path / f"p{trial}.toml"
        write_plant(
            path, values, calibration={n: {"std": 1e-3 * (i + 1)} for i, n in enumerate(names[:3])}
        )
        back, calibration = read_plant_file(path)
        assert list(back) == names  # written and read in PARAMETERS order
        assert {n: _bits(v) for n, v in back.items()} == {n: _bits(v) for n, v in values.items()}
        assert calibration == {n: {"std": 1e-3 * (i + 1)} for i, n in enumerate(names[:3])}


def test_written_text_is_toml_with_format_comments_and_calibration(tmp_path):
    values = {"friction_coulomb": 0.5, "payload_mass": np.float64(0.25), "tach_delay": np.int64(2)}
    calibration = {"payload_mass": {"std": 0.004}, "friction_coulomb": {"std": None}}
    path = tmp_path / "p.toml"
    write_plant(path, values, comment_lines=["logs: a.csv\nb.csv"], calibration=calibration)
    text = path.read_text()
    lines = text.splitlines()
    assert lines[1:3] == ["# logs: a.csv", "# b.csv"] and lines[3] == f'format = "{FORMAT}"'
    assert "payload_mass = 0.25  # payload at the payload body [kg]" in lines
    assert (
        lines.index("[plant]")
        < lines.index("payload_mass = 0.25  # payload at the payload body [kg]")
        < lines.index("friction_coulomb = 0.5  # shoulder Coulomb friction [N m]")
    )  # PARAMETERS order, not the mapping's
    data = tomllib.loads(text)
    assert data["plant"] == values and type(data["plant"]["tach_delay"]) is int
    assert data["calibration"] == {
        "payload_mass": {"std": 0.004},
        "friction_coulomb": {"std": NOT_IDENTIFIABLE},
    }
    assert read_plant_file(path)[1]["friction_coulomb"] == {"std": None}
    # a std that is not finite (a singular Jacobian) is written "not identifiable" too
    inf = plant_text(values, calibration={"payload_mass": {"std": math.inf}})
    assert f'std = "{NOT_IDENTIFIABLE}"' in inf


def test_write_refuses_bad_values_and_writes_nothing(tmp_path):
    path = tmp_path / "p.toml"
    for values, calibration, words in (
        ({"q0": 0.1}, None, "plant value q0: an initial state, not a plant parameter"),
        (
            {"friction_coulomb": -1.0},
            None,
            r"plant value friction_coulomb: must be in \[0, 229.585\] N m",
        ),
        ({"encoder_counts": 1000.0}, None, "encoder_counts: must be an integer"),
        ({"payload_mass": True}, None, "payload_mass: must be a number, got True"),
        ({"payload_mass": "0.1"}, None, "payload_mass: must be a number, got '0.1'"),
        ({"payload_mass": 0.1}, {"friction_coulomb": {"std": 1.0}}, "not a value of the plant"),
        ({"payload_mass": 0.1}, {"payload_mass": {"std": -1.0}}, "std must be >= 0"),
        ({"payload_mass": 0.1}, {"payload_mass": {"sd": 1.0}}, "unknown key 'sd'"),
    ):
        with pytest.raises(ValueError, match=words):
            write_plant(path, values, calibration=calibration)
        assert not path.exists()


# (file text, the message after "FILE: ") - every refusal names the file and the key
BAD = {
    "no format": ("[plant]\npayload_mass = 0.1\n", 'no format = "twin plant v1" line'),
    "other format": ('format = "twin plant v2"\n[plant]\n', "format 'twin plant v2': this "),
    "not toml": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = \n',
        "not TOML: Invalid value (at line 3, column 16)",
    ),
    "no plant": (f'format = "{FORMAT}"\n', "no [plant] table"),
    "unknown table": (
        f'format = "{FORMAT}"\n[plant]\n[source]\nlog = "a.csv"\n',
        "unknown table 'source'; allowed: format, plant, calibration",
    ),
    "unknown key": (f'format = "{FORMAT}"\nlogs = 2\n[plant]\n', "unknown key 'logs'"),
    "unknown name": (
        f'format = "{FORMAT}"\n[plant]\npayload = 0.1\n',
        "[plant] payload: unknown plant parameter; allowed: payload_mass, ",
    ),
    "state": (f'format = "{FORMAT}"\n[plant]\nq0 = 0.1\n', "[plant] q0: an initial state, "),
    "seed": (f'format = "{FORMAT}"\n[plant]\nseed = 3\n', "[plant] seed: the seed, not a plant"),
    "fault": (
        f'format = "{FORMAT}"\n[plant]\nfault = "motor_loss@1"\n',
        "[plant] fault: a fault parameter, not a plant parameter",
    ),
    "ctrl dotted": (
        f'format = "{FORMAT}"\n[plant]\nctrl.kp = 1.0\n',
        "[plant] ctrl.kp: a controller keyword, not a plant parameter",
    ),
    "ctrl quoted": (f'format = "{FORMAT}"\n[plant]\n"ctrl.kp" = 1.0\n', "[plant] ctrl.kp: a "),
    "text": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = "0.1"\n',
        "[plant] payload_mass: must be a number, got '0.1'",
    ),
    "bool": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = true\n',
        "[plant] payload_mass: must be a number, got True",
    ),
    "nan": (
        f'format = "{FORMAT}"\n[plant]\nfriction_coulomb = nan\n',
        "[plant] friction_coulomb: must be a finite number, got nan",
    ),
    "inf": (f'format = "{FORMAT}"\n[plant]\nfriction_coulomb = inf\n', "must be a finite"),
    "domain": (
        f'format = "{FORMAT}"\n[plant]\nfriction_coulomb = -1\n',
        "[plant] friction_coulomb: must be in [0, 229.585] N m, got -1",
    ),
    "plantconfig": (
        f'format = "{FORMAT}"\n[plant]\nuncertainty_b = 1.0\n',
        "[plant] uncertainty_b: PlantConfig.uncertainty_b must be < 1",
    ),
    "integer": (
        f'format = "{FORMAT}"\n[plant]\nencoder_counts = 1000.0\n',
        "[plant] encoder_counts: must be an integer (no decimal point), got 1000.0",
    ),
    "sub-table": (f'format = "{FORMAT}"\n[plant.payload]\nmass = 1\n', "[plant] payload: a "),
    "calibration name": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = 0.1\n'
        "[calibration.friction_coulomb]\nstd = 0.1\n",
        "[calibration.friction_coulomb]: not a parameter of the file's",
    ),
    "calibration key": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = 0.1\n'
        "[calibration.payload_mass]\nvalue = 0.1\n",
        "[calibration.payload_mass] value: unknown key; allowed: std",
    ),
    "calibration std": (
        f'format = "{FORMAT}"\n[plant]\npayload_mass = 0.1\n'
        '[calibration.payload_mass]\nstd = "big"\n',
        "[calibration.payload_mass] std: must be a finite number >= 0 or ",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_read_refuses_with_one_line_naming_the_file_and_key(tmp_path, case):
    text, words = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        read_plant(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: "), message
    assert words in message, message


def test_read_refuses_a_file_that_is_not_text(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match=r"bin.toml: not TOML: not UTF-8 text$"):
        read_plant(path)


def test_values_put_the_plant_under_set_for_any_parser(tmp_path):
    """The merge the lead's replay/calibrate get by adding ``plant_option`` (no other field)."""
    args = argparse.Namespace(set=["payload_mass=0.5", "q0=0.1"], plant=_plant(tmp_path))
    values = run_values(args)
    assert values == {**VALUES, "payload_mass": 0.5, "q0": 0.1}
    assert run_values(argparse.Namespace(set=["q0=0.1"])) == {"q0": 0.1}


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "step", *SHORT],
        ["sweep", "step", "--grid", "q0=0,0.1", "--duration", "0.3", "--out", "OUT"],
        ["score", "--scenario", "step", "--quick", "--controller", "smc", "--out", "OUT"],
        ["export-log", "coupling", "--duration", "0.3", "--out", "OUT.csv"],
    ],
    ids=["run", "sweep", "score", "export-log"],
)
def test_every_command_refuses_a_bad_plant_file_exit_2_one_line(tmp_path, capsys, argv):
    argv = [a.replace("OUT", str(tmp_path / "out")) for a in argv]
    bad = tmp_path / "bad.toml"
    bad.write_text(f'format = "{FORMAT}"\n[plant]\nfriction_coulomb = -1\n')
    command = argv[0]
    assert main([*argv, "--plant", str(bad)]) == 2
    err = capsys.readouterr().err
    assert (
        err == f"twin {command}: error: {bad}: [plant] friction_coulomb: must be in "
        "[0, 229.585] N m, got -1\n"
    )
    assert main([*argv, "--plant", str(tmp_path / "none.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --plant: no such plant file" in err, err
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.csv").exists()


def _run(tmp_path: Path, name: str, *argv: str) -> tuple[dict, dict]:
    js, npz = tmp_path / f"{name}.json", tmp_path / f"{name}.npz"
    assert main(["run", "step", *SHORT, *argv, "--json", str(js), "--npz", str(npz)]) == 0
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(js.read_text()), arrays


def test_run_with_the_plant_equals_run_with_set_bit_for_bit(tmp_path):
    plant = _plant(tmp_path)
    body, arrays = _run(tmp_path, "plant", "--plant", str(plant))
    ref, ref_arrays = _run(tmp_path, "set", *SET)
    assert body.pop("plant_file") == {"path": str(plant), "values": VALUES}
    assert body == ref  # every metric and plant field, exactly
    assert body["plant"]["payload_mass"] == VALUES["payload_mass"]
    assert arrays.keys() == ref_arrays.keys()
    for k in arrays:
        assert np.array_equal(arrays[k], ref_arrays[k]), k
    nominal, _ = _run(tmp_path, "nominal")
    assert nominal["results"] != ref["results"]  # the plant changed the run


def test_set_overrides_the_plant_file(tmp_path):
    plant = _plant(tmp_path)
    body, arrays = _run(tmp_path, "over", "--plant", str(plant), "--set", "payload_mass=0.5")
    ref, ref_arrays = _run(tmp_path, "ref", *SET[1:], "--set", "payload_mass=0.5")
    assert body.pop("plant_file")["values"] == VALUES  # the file as it is
    assert body == ref and body["plant"]["payload_mass"] == 0.5
    assert all(np.array_equal(arrays[k], ref_arrays[k]) for k in arrays)


def test_export_log_with_the_plant_equals_export_with_set(tmp_path):
    plant = _plant(tmp_path)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    base = ["export-log", "coupling", "--duration", "0.3"]
    assert main([*base, "--plant", str(plant), "--out", str(a)]) == 0
    assert main([*base, *SET, "--out", str(b)]) == 0
    la, lb = read_log(a), read_log(b)
    assert la.metadata.pop("plant") == str(plant)
    assert lb.metadata.pop("set") == " ".join(f"{k}={v!r}" for k, v in VALUES.items())
    for column in ("t", "dac", "enc_active", "enc_passive", "tach", "brake"):
        assert np.array_equal(getattr(la, column), getattr(lb, column)), column
    assert la.metadata == lb.metadata


SWEEP = ["sweep", "step", "--controller", "smc", "--grid", "q0=0,0.1", "--duration", "0.3"]


def test_sweep_with_the_plant_equals_one_value_grids_and_resume_checks_it(tmp_path, capsys):
    plant, other = _plant(tmp_path), _plant(tmp_path, {"payload_mass": 0.2}, "other.toml")
    grids = [a for k, v in VALUES.items() for a in ("--grid", f"{k}={v!r}")]
    one, two = tmp_path / "plant", tmp_path / "grid"
    assert main([*SWEEP, "--plant", str(plant), "--out", str(one)]) == 0
    assert (
        main(["sweep", "step", "--controller", "smc", *grids, *SWEEP[4:], "--out", str(two)]) == 0
    )
    for name in ("variants.jsonl", "variants.csv"):  # same values first, same columns
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    manifest = json.loads((one / "manifest.json").read_text())
    assert manifest["spec"]["plant"] == VALUES
    capsys.readouterr()
    assert main([*SWEEP, "--plant", str(other), "--out", str(one), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has a different spec: plant was {" in err, err
    assert err.rstrip().endswith('now {"payload_mass": 0.2}'), err
    assert main([*SWEEP, "--out", str(one), "--resume"]) == 2  # no plant now: refused too
    assert capsys.readouterr().err.rstrip().endswith("now null")
    assert main([*SWEEP, "--plant", str(plant), "--out", str(one), "--resume"]) == 0


def test_spec_plant_is_under_the_grid_and_in_the_hash_only_when_given(tmp_path):
    bare = SweepSpec(scenario="step", controllers=("smc",), grid={"q0": (0.0, 0.1)}, duration=0.3)
    # the hash of this spec before plant files existed (commit 82d5028): unchanged
    assert spec_hash(bare) == "b33d6558f163e2e271ca6360f7194c7aa3986d73d9e06f924f55bf5f9ea7d1ca"
    assert "plant" not in canonical(bare)
    spec = SweepSpec(
        scenario="step",
        grid={"payload_mass": (0.0, 0.5)},
        plant={"payload_mass": 0.3, "m1_scale": 1.1},
    )
    assert [v["payload_mass"] for v in variants(spec)] == [0.0, 0.5]  # the grid overrides
    assert all(v["m1_scale"] == 1.1 for v in variants(spec))
    assert canonical(spec)["plant"] == {"payload_mass": 0.3, "m1_scale": 1.1}
    assert spec_hash(spec) != spec_hash(SweepSpec(scenario="step", grid=spec.grid))
    for plant, words in (
        ({"q0": 0.1}, "sweep plant value q0: an initial state"),
        (
            {"friction_coulomb": -1},
            r"sweep plant value friction_coulomb: must be in \[0, 229.585\] N m",
        ),
        ("plant.toml", "sweep plant must be a table of plant values"),
    ):
        with pytest.raises(ValueError, match=words):
            SweepSpec(scenario="step", grid={"q0": (0.0,)}, plant=plant)


def test_sweep_file_names_its_plant_file_relative_to_itself(tmp_path, capsys):
    folder = tmp_path / "study"
    folder.mkdir()
    _plant(folder, name="cal.toml")
    sweep = folder / "sweep.toml"
    sweep.write_text('scenario = "step"\nplant = "cal.toml"\n[grid]\nq0 = [0.0, 0.1]\n')
    assert read_sweep_file(sweep).plant == VALUES
    out = tmp_path / "out"
    assert (
        main(
            ["sweep", "--file", str(sweep), "--plant", str(folder / "cal.toml"), "--out", str(out)]
        )
        == 2
    )
    assert "the sweep file names a plant file and so does --plant" in capsys.readouterr().err
    sweep.write_text('scenario = "step"\nplant = "missing.toml"\n[grid]\nq0 = [0.0]\n')
    with pytest.raises(ValueError, match=r"sweep\.toml': .*missing\.toml: cannot read: No such"):
        read_sweep_file(sweep)
    sweep.write_text('scenario = "step"\nplant = 1\n[grid]\nq0 = [0.0]\n')
    with pytest.raises(ValueError, match="key 'plant' must be a text"):
        read_sweep_file(sweep)
    sweep.write_text('scenario = "step"\n[grid]\nq0 = [0.0]\n')  # no plant: --plant gives it
    args = build_parser().parse_args(
        ["sweep", "--file", str(sweep), "--plant", str(folder / "cal.toml"), "--out", str(out)]
    )
    assert sweep_spec(args).plant == VALUES


def test_score_jobs_take_the_plant_under_each_criterion():
    plant = {"payload_mass": 0.3, "friction_coulomb": 0.9, "tach_noise_std": 0.01}
    todo = score_run.jobs("step", quick=True, seed=5, plant=plant)
    bare = score_run.jobs("step", quick=True, seed=5)
    assert len(todo) == len(bare)
    for job, ref in zip(todo, bare, strict=True):
        assert job.values == {**plant, **ref.values}  # the criterion's own values win
    payload = [j for j in todo if j.criterion == "payload"]
    assert {j.values["payload_mass"] for j in payload} == {
        j.values["payload_mass"] for j in bare if j.criterion == "payload"
    }
    noise = [j for j in todo if j.criterion == "velocity_noise"]
    assert [j.values["tach_noise_std"] for j in noise] == [0.0, 0.5, 1.0]


def test_score_with_the_plant_records_it_in_the_card(tmp_path, small_battery):
    small_battery()  # 16 runs, not 48: the test takes a few seconds
    plant, out = _plant(tmp_path), tmp_path / "card"
    argv = ["score", "--scenario", "step", "--quick", "--controller", "smc"]
    assert main([*argv, "--plant", str(plant), "--out", str(out)]) == 0
    card = json.loads((out / "scorecard.json").read_text())
    assert card["plant_file"] == {"path": str(plant), "values": VALUES}
    assert f"Plant file `{plant}`: payload_mass = {VALUES['payload_mass']!r}" in (
        (out / "scorecard.md").read_text()
    )
    rows = [json.loads(line) for line in (out / "variants.jsonl").read_text().splitlines()]
    assert len(rows) == 16  # step: 8 model parts and 8 other criteria, one level each
    coulomb = {(r["criterion"], r["part"]): r["friction_coulomb"] for r in rows}
    assert coulomb.pop(("model", "friction_coulomb")) != VALUES["friction_coulomb"]  # 0.75 x
    assert set(coulomb.values()) == {VALUES["friction_coulomb"]}
    counts = {(r["criterion"], r["part"]): r["encoder_counts"] for r in rows}
    assert counts.pop(("encoder_counts", "")) == 250  # the criterion's first quick level wins
    assert set(counts.values()) == {2000}  # the plant's, under every other criterion
    assert all(
        r["payload_mass"] == VALUES["payload_mass"] for r in rows if r["criterion"] != "payload"
    )


def test_the_docs_example_is_a_plant_file_and_names_the_rules(tmp_path):
    doc = (Path(__file__).resolve().parents[1] / "docs" / "plant-file.md").read_text()
    example = doc.split("```toml\n")[1].split("```")[0]
    path = tmp_path / "doc.toml"
    path.write_text(example)
    values, calibration = read_plant_file(path)
    assert values["payload_mass"] == 0.9031415926535898 and len(values) == 4
    assert calibration == {"payload_mass": {"std": 0.0021}, "brake_engage_latency": {"std": None}}
    assert plant_text(
        values, comment_lines=[example.splitlines()[1][2:]], calibration=calibration
    ) == (example)  # the example is what write_plant writes
    for name in INTEGER:
        if PARAMETERS[name][0] == "plant":
            assert f"`{name}`" in doc, name
