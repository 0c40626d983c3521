"""Arm descriptions become MuJoCo models: generator, refusals, shipped arms, twin arm."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import twin
from twin.cli.main import main
from twin.models import MODELS_DIR, PAPER_XML
from twin.plant.arm import arm_names, load_arm, paper_arm
from twin.plant.generate import arm_model, arm_xml, h21_sigma

HANDWRITTEN = Path(__file__).parent / "fixtures" / "handwritten" / "scene.xml"
PAPER_TOML = (MODELS_DIR / "paper.toml").read_text()


def model_fields(model: mujoco.MjModel) -> dict[str, object]:
    """Every numeric field of a compiled model (names buffer included), by name."""
    fields: dict[str, object] = {}
    for name in dir(model):
        value = getattr(model, name, None)
        if name.startswith("_") or callable(value):
            continue
        if isinstance(value, np.ndarray | int | float | bytes | str):
            fields[name] = np.asarray(value).copy()
    for struct in ("opt", "vis", "stat"):
        _struct_fields(getattr(model, struct), struct, fields)
    return fields


def _struct_fields(obj: object, prefix: str, fields: dict[str, object]) -> None:
    for name in dir(obj):
        value = getattr(obj, name)
        if name.startswith("_") or callable(value):
            continue
        if isinstance(value, np.ndarray | int | float):
            fields[f"{prefix}.{name}"] = np.asarray(value).copy()
        else:
            _struct_fields(value, f"{prefix}.{name}", fields)


def differences(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    fa, fb = model_fields(a), model_fields(b)
    assert fa.keys() == fb.keys()
    return [
        k
        for k in fa
        if fa[k].shape != fb[k].shape
        or not np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind in "fc")
    ]


def test_generated_paper_arm_is_the_handwritten_model_field_by_field():
    hand = mujoco.MjModel.from_xml_path(str(HANDWRITTEN))
    # the hand-written file's literal timestep is 1 ulp above 1/11600; the twin always set
    # timestep = 1 / (sample_rate * substeps) first (the generator's default too)
    assert hand.opt.timestep == 8.620689655172414e-05
    hand.opt.timestep = twin.PlantConfig().timestep
    generated = arm_model(paper_arm())
    fields = model_fields(generated)
    assert len(fields) > 300 and "names" in fields and "body_mass" in fields
    assert differences(hand, generated) == []
    assert differences(hand, twin.build_model()) == []
    # the comparison sees a change of one field
    assert differences(hand, twin.build_model(twin.PlantConfig(payload_mass=0.1))) != []


def test_committed_mjcf_is_the_generators_output_for_paper_toml():
    assert PAPER_XML.read_text() == arm_xml(paper_arm(), "models/passive_arm.xml"), (
        "models/passive_arm.xml is stale: run twin arm paper --mjcf models/passive_arm.xml"
    )
    committed = mujoco.MjModel.from_xml_path(str(PAPER_XML))
    assert differences(committed, arm_model(paper_arm())) == []


@pytest.mark.parametrize("name", arm_names())
def test_every_shipped_arm_generates_and_compiles(name):
    arm = load_arm(name)
    model = arm_model(arm)  # includes the start-state H21 check
    assert model.njnt == model.nq == arm.n
    np.testing.assert_array_equal(model.jnt_axis, np.tile([0.0, 0.0, 1.0], (arm.n, 1)))
    assert [model.joint(i).name for i in range(arm.n)] == list(arm.names)
    assert model.nu == arm.r and model.neq == len(arm.brake_index)
    assert not model.eq_active0.any()
    for i in range(arm.n):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"link{i + 1}") >= 0
    for kind, name_ in [
        (mujoco.mjtObj.mjOBJ_BODY, "payload"),
        (mujoco.mjtObj.mjOBJ_SITE, "end_effector"),
        (mujoco.mjtObj.mjOBJ_CAMERA, "top"),
        (mujoco.mjtObj.mjOBJ_CAMERA, "perspective"),
    ]:
        assert mujoco.mj_name2id(model, kind, name_) >= 0
    for i in arm.motor_index:
        joint = arm.joints[i]
        motor = model.actuator(joint.motor_name)
        # one rounding of the product allowed (measured 0 on every shipped arm)
        assert motor.gear[0] * motor.ctrlrange[1] == pytest.approx(joint.rated_torque, rel=1e-15)
    gravity = [0.0, -9.81, 0.0] if arm.plane == "vertical" else [0.0, 0.0, -9.81]
    np.testing.assert_array_equal(model.opt.gravity, gravity)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    total = sum(link.mass + link.tip_mass for link in arm.links)
    # the two sums' orders differ: a few ulps allowed (measured 0 on every shipped arm)
    assert float(model.body_mass.sum()) == pytest.approx(total, rel=1e-12)
    # the --mjcf text is self-contained and compiles to the same model
    written = mujoco.MjModel.from_xml_string(arm_xml(arm, "out.xml"))
    assert differences(written, model) == []


def test_vertical_arm_falls_toward_minus_y():
    model = arm_model(load_arm("paper-vertical"))
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    mujoco.mj_forward(model, data)
    y0 = data.site_xpos[site][1]
    for _ in range(1000):
        mujoco.mj_step(model, data)
    # fell in the arm's plane: measured 0.039 m in the 0.086 s (g t^2 / 2 = 0.036 m); a
    # horizontal arm's tip does not move (gravity normal to the plane)
    assert data.site_xpos[site][1] < y0 - 0.01
    # stayed in it: the tip's height [m] measured exactly 0.54 (a hinge about z)
    assert data.site_xpos[site][2] == pytest.approx(0.54, abs=1e-12)


def kinetic(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return 0.5 * float(data.qvel @ full @ data.qvel)


@pytest.mark.parametrize("name", arm_names())
def test_free_swing_keeps_its_kinetic_energy(name):
    """Friction off, horizontal, stops off, brakes released, no torque: 5 s of RK4."""
    arm = load_arm(name)
    model = twin.build_model(twin.ideal_config(), arm=arm, joint_limits=False)
    model.opt.gravity[:] = 0.0  # a vertical arm swings as a horizontal one
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert not model.dof_damping.any() and not model.dof_frictionloss.any()
    data = mujoco.MjData(model)
    data.qvel[:] = np.random.default_rng(18).uniform(-1.0, 1.0, arm.n)  # rad/s
    mujoco.mj_forward(model, data)
    start = kinetic(model, data)
    steps = round(5.0 / model.opt.timestep)
    drift = 0.0
    for k in range(steps):
        mujoco.mj_step(model, data)
        if k % 100 == 99:
            drift = max(drift, abs(kinetic(model, data) - start) / start)
    assert steps == 58000
    # measured (MuJoCo 4.1.0, rates from seed 18): paper and paper-vertical 3.5e-14, planar-3r
    # 2.0e-14, planar-4r 5.7e-14 (RK4 at h = 1/11600 s; rounding, not truncation); the
    # brake's equality left active (a generator fault) loses 0.11 to 0.28 of it
    assert drift <= 1e-9, drift


def arm_file(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    assert old in PAPER_TOML
    path = tmp_path / "arm.toml"
    path.write_text(PAPER_TOML.replace(old, new, count))
    return path


def test_h21_singular_at_the_start_state_is_refused(tmp_path):
    # link 2's centre of mass on the elbow, almost no inertia: the shoulder cannot reach it
    path = arm_file(tmp_path, "com = 0.1525 ", "com = 0.0 ")
    path.write_text(path.read_text().replace("inertia = 0.0065 ", "inertia = 1e-9 "))
    with pytest.raises(ValueError, match=r"arm\.toml': steer: H21 singular at the start state"):
        arm_model(load_arm(path))
    sigma, _ = h21_sigma(paper_arm(), np.zeros(2))
    # I2 + m2 lc2^2 + m2 l1 lc2 at q = 0: measured 1.8e-16 relative (1 ulp)
    assert sigma == pytest.approx(0.0065 + 0.836 * 0.1525**2 + 0.836 * 0.397 * 0.1525, rel=1e-14)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('steer = ["shoulder"]', 'steer = ["shoulder", "shoulder"]', r"steer: must name n - r"),
        ('steer = ["shoulder"]', 'steer = ["elbow"]', r"steer: must name n - r = 1 distinct"),
        ("mass = 0.874 ", "mass = 0.0 ", r"link\[0\]\.mass: must be positive"),
        ("length = 0.305 ", "length = -0.305 ", r"link\[1\]\.length: must be positive"),
        ("inertia = 0.1148 ", "inertia = 0 ", r"link\[0\]\.inertia: must be positive"),
        ("com = 0.1985 ", "com = 0.5 ", r"link\[0\]\.com: must be in \[0, length"),
        ("com = 0.1525 ", "com = -0.1 ", r"link\[1\]\.com: must be >= 0"),
        ("tip_mass = 2.857 ", "tip_mass = 2.857\nwidth = 1 ", r"link\[0\]\.width: unknown key"),
        ('plane = "horizontal"', 'plane = "horizontal"\ncolour = 1', r": colour: unknown key"),
        ('kind = "passive"', 'kind = "free"', r"joint\[1\]\.kind: must be one of motor"),
    ],
)
def test_each_refusal_is_one_line_naming_file_and_key(tmp_path, capsys, old, new, needle):
    path = arm_file(tmp_path, old, new)
    with pytest.raises(ValueError, match=needle) as info:
        load_arm(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert main(["arm", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("twin arm: error: arm file")


def test_fewer_motors_than_half_the_joints_is_refused(tmp_path):
    joint = '[[joint]]\nname = "{}"\nkind = "passive"\n'
    link = "[[link]]\nmass = 1.0\nlength = 0.3\ncom = 0.15\ninertia = 0.01\n"
    text = (
        'format = "twin arm v1"\nname = "weak"\nsteer = ["a"]\n'
        '[[joint]]\nname = "a"\nkind = "motor"\nrated_torque = 10.0\n'
        + joint.format("b")
        + joint.format("c")
        + link * 2
        + link
        + "payload = true\n"
    )
    path = tmp_path / "weak.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"weak\.toml': joint: r = 1 motor joints of n = 3"):
        load_arm(path)


def test_twin_arm_prints_and_writes(tmp_path, capsys):
    out, js = tmp_path / "arm.xml", tmp_path / "arm.json"
    assert main(["arm", "planar-3r", "--mjcf", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "n = 3 joints, r = 2 motors, horizontal plane" in text
    assert "partition (eq. 2): z = elbow; q_act = shoulder; q_pas = wrist" in text
    body = json.loads(js.read_text())
    arm = load_arm("planar-3r")
    assert body["arm"] == "planar-3r" and body["sha256"] == arm.sha256
    assert body["file"] == str(arm.source) and body["mjcf"] == str(out)
    assert body["partition"] == {"z": ["elbow"], "q_act": ["shoulder"], "q_pas": ["wrist"]}
    # H21 of the elbow on the wrist: I3 + m3 l3c^2 + m3 l2 l3c cos(q3), least at the stops
    least = 0.0065 + 0.836 * 0.1525**2 + 0.836 * 0.397 * 0.1525 * np.cos(np.radians(90))
    # the grid holds the stops (at_deg): measured 1.1e-15 relative (a few roundings)
    assert body["h21"]["min"] == pytest.approx(least, rel=1e-9)
    assert body["h21"]["at_deg"]["wrist"] in (-90.0, 90.0)
    assert body["h21"]["at_deg"]["elbow"] is None  # H21 does not depend on the elbow angle
    assert "at elbow = any, wrist = " in text
    assert differences(mujoco.MjModel.from_xml_path(str(out)), arm_model(arm)) == []


def test_twin_arm_finds_the_papers_singular_elbow(tmp_path):
    js = tmp_path / "paper.json"
    assert main(["arm", "paper", "--json", str(js)]) == 0
    h21 = json.loads(js.read_text())["h21"]
    # H21 = 0 at cos(q) = -(I2 + m2 lc2^2) / (m2 l1 lc2): +-120.8 deg (NOMINAL.singular_angle)
    singular = np.degrees(twin.NOMINAL.singular_angle)
    # the grid (0.021 deg apart) then 12 refinements of a fifth each: the root to ~1e-10 deg
    # (measured: min 3.97e-14 kg m^2; H21's slope there is m2 l1 lc2 sin q = 0.044
    # kg m^2/rad); 1e-6 deg is far above that and far below the grid's step
    assert abs(abs(h21["at_deg"]["elbow"]) - singular) < 1e-6
    # start 0.077 kg m^2 (q = 0); the threshold is 1e-6 x |M| = 8.65e-7 kg m^2
    assert h21["min"] < h21["threshold"] < h21["start"] and h21["singular_in_ranges"]


def test_twin_arm_unknown_name_exits_2(capsys):
    assert main(["arm", "no-such-arm"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("twin arm: error: arm 'no-such-arm': ")
    assert "neither a shipped arm (paper, paper-vertical, planar-3r, planar-4r)" in err


def test_twin_list_lists_the_arms(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "  paper          n = 2, r = 1, horizontal" in lines  # its scenarios' own lengths
    assert any(x.startswith("  planar-4r      n = 4, r = 2, horizontal; validated:") for x in lines)
    for name in arm_names():
        assert sum(line.split()[0] == name for line in out.splitlines() if line.strip()) == 1


def test_config_and_nominal_read_the_papers_description():
    from twin.plant import config, nominal

    shoulder, elbow = paper_arm().joints
    assert config.RATED_TORQUE == shoulder.rated_torque == 229.5851712
    assert (config.ENCODER_COUNTS_PER_REV, config.TACH_RESOLUTION) == (1000, 0.0005411)
    assert config.BRAKE_HOLDING_TORQUE == elbow.brake_holding_torque == 16.0
    assert twin.PlantConfig().engage_latency(elbow) == elbow.brake_engage_latency == 0.02
    assert nominal.SHOULDER_RANGE == shoulder.range
    assert twin.arm_params(twin.build_model()) == nominal.NOMINAL
