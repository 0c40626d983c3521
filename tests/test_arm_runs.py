"""Any arm through the one engine: channels per joint, brakes per passive joint, twin run --arm."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.cli.main import main
from twin.plant.arm import arm_names, load_arm, paper_arm
from twin.rig.layout import layout_of
from twin.sim.contract import ControllerError
from twin.sim.engine import run_batch, variant_result

ARMS = Path(__file__).parent / "arms"

#: The paper's arm's channels, row for row as the twin logged them before arms were data:
#: the pinned .npz files name these arrays (tests/test_pinned.py checks their bits).
PAPER_CHANNELS = [
    "t", "z", "q", "zd", "qd", "z_meas", "q_meas", "zd_meas", "qd_meas", "q_ref", "qd_ref",
    "qdd_ref", "u_cmd", "u_applied", "tau_dist", "brake_torque",
]  # fmt: skip
PAPER_FLAGS = ["brake", "brake_slip", "dac_saturated", "tach_saturated"]


class Pulse:
    """A 0.5 s cosine pulse of 1.5 N m on every motor; records what it observed."""

    def __init__(self, motors: int) -> None:
        self.motors = motors
        self.shapes: set[tuple[tuple[int, ...], ...]] = set()

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: twin.Observation) -> np.ndarray:
        self.shapes.add((obs.theta.shape, obs.thetad.shape, obs.brakes.shape))
        u = 0.75 * (1.0 - np.cos(4.0 * np.pi * obs.t)) * (obs.t < 0.5)
        return u if self.motors == 1 else np.repeat(u[:, None], self.motors, axis=1)


def run(arm: twin.plant.arm.Arm, controller: object, duration: float = 1.0, size: int = 2):
    """A batch of ``size`` variants of ``arm`` from rest, brakes engaging at 0.6 s."""
    configs = [twin.PlantConfig(payload_mass=0.1 * i) for i in range(size)]
    return run_batch(
        controller=controller,
        configs=configs,
        duration=duration,
        initial_states=np.zeros((size, 2 * arm.n)),
        brake_engaged=np.zeros(size, dtype=bool),
        brake_schedule=((0.6, True),),
        seeds=list(range(size)),
        arm=arm,
    )


def test_the_paper_arm_keeps_its_channels_row_for_row():
    layout = layout_of(paper_arm())
    assert list(layout.channels) == PAPER_CHANNELS
    assert list(layout.flags) == PAPER_FLAGS


def test_channels_name_every_joint_motor_and_brake():
    layout = layout_of(load_arm("planar-4r"))  # motor, passive, motor, passive
    joints = ["shoulder", "elbow", "wrist", "hand"]
    for j in joints:
        assert {j, f"{j}d", f"{j}_meas", f"{j}d_meas"} <= set(layout.channels)
    assert layout.group("u_cmd") == ("u_cmd_shoulder", "u_cmd_wrist")
    assert layout.group("brake") == ("brake_elbow", "brake_hand")
    assert {"elbow_ref", "hand_ref"} <= set(layout.channels)  # the passive joints' references


@pytest.mark.parametrize("name", arm_names())
def test_every_shipped_arm_runs_with_a_channel_per_joint(name):
    arm = load_arm(name)
    pulse = Pulse(arm.r)
    result = run(arm, pulse)
    assert result.failures == [None, None]
    r = variant_result(result, 1)
    assert r.log.length == 2900
    assert set(layout_of(arm).channels) | set(layout_of(arm).flags) <= set(r.log.arrays)
    assert pulse.shapes == {((2, arm.n), (2, arm.n), (2, len(arm.brake_index)))}
    assert len(r.final_state) == 2 * arm.n
    # the logged true angles are the simulation's: the last sample's angles (the state at
    # the last period's start) reach the final state at the logged rates within a period,
    # to twice that motion (the rate changes within the period; a bound, not 0)
    last = np.array([r.log.arrays[s][-1] for s in arm.symbols])
    rate = np.array([r.log.arrays[f"{s}d"][-1] for s in arm.symbols])
    moved = np.abs(np.array(r.final_state[: arm.n]) - last)
    assert np.all(moved <= 2 * np.abs(rate) / 2900 + 1e-12)
    # every brake engaged at 0.6 s + its latency and says which joint it holds
    engages = [e for e in r.events if e.kind == "brake_engage"]
    assert sorted(e.detail.split(" at ")[0] for e in engages) == sorted(
        arm.names[i] for i in arm.brake_index
    )


def test_the_torque_moves_the_passive_joints_through_the_coupling():
    arm = load_arm("planar-3r")  # motor, motor, passive + brake
    r = variant_result(run(arm, Pulse(arm.r)), 0)
    wrist = r.log.arrays["wrist"]
    assert np.ptp(wrist[: int(0.6 * 2900)]) > np.radians(5)  # no motor on it: it swung
    locked = r.log.arrays["brake"][-100:]
    assert locked.all() and np.ptp(wrist[-100:]) < np.radians(0.5)  # held by its brake


def test_a_controller_with_the_wrong_torque_shape_is_told_the_arms():
    arm = load_arm("planar-3r")
    with pytest.raises(ControllerError, match=r"expected \(2, 2\)"):
        run(arm, Pulse(1))


def test_the_paper_controllers_fields_are_none_on_other_arms():
    seen = {}

    class Look(Pulse):
        def __call__(self, obs):
            seen.update(z=obs.z, q_ref=obs.q_ref, brake=obs.brake)
            return super().__call__(obs)

    run(load_arm("planar-3r"), Look(2), duration=0.01)
    assert seen == {"z": None, "q_ref": None, "brake": None}


def test_a_description_from_outside_runs_coupling_and_records_the_arm(tmp_path, capsys):
    own = tmp_path / "my-six.toml"
    shutil.copy(ARMS / "vertical-6.toml", own)
    arm = load_arm(own)
    js, npz = tmp_path / "c.json", tmp_path / "c.npz"
    argv = ["run", "coupling", "--arm", str(own), "--json", str(js), "--npz", str(npz)]
    assert main(argv) == 0
    body = json.loads(js.read_text())
    assert body["arm"] == {"name": arm.name, "file": str(own), "sha256": arm.sha256}
    with np.load(npz) as z:
        for s in arm.symbols:
            assert f"pulse/{s}" in z and f"pulse/{s}_meas" in z
    for i in arm.passive_index:
        assert f"{arm.names[i]}_range_deg" in body["results"]["pulse"]


def test_brake_catch_runs_on_another_arm_brake_by_brake(tmp_path):
    js = tmp_path / "b.json"
    assert main(["run", "brake-catch", "--arm", "planar-3r", "--json", str(js)]) == 0
    body = json.loads(js.read_text())
    catch = body["results"]["none"]["brakes"]["wrist"]
    # the brake's rating is the description's 12 N m: it never holds more
    assert 0.0 < catch["peak_brake_torque_nm"] <= 12.0
    assert catch["holds"] is True
    assert body["arm"]["file"] == "models/planar-3r.toml"


def test_the_paper_arm_json_records_its_file():
    from twin.plant.arm import arm_record

    record = arm_record(paper_arm())
    assert record["file"] == "models/paper.toml" and len(record["sha256"]) == 64


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "position", "--arm", "planar-3r", "--target", "wrist=100"], "outside the wrist"),
        (["run", "step", "--arm", "planar-3r", "--target", "elbow=10"], "has no elbow target"),
        (["run", "position", "--target", "elbow=115"], "cannot be reached through the coupling"),
        (["run", "coupling", "--arm", "planar-3r", "--set", "uncertainty_f=0.5"], None),
        (["run", "coupling", "--arm", "no-such-arm"], "neither a shipped arm"),
        (
            ["run", "coupling", "--arm", "planar-3r", "--fault", "motor_loss@0.1"],
            "needs a joint: motor_loss:shoulder or motor_loss:elbow",
        ),
        (
            ["run", "coupling", "--arm", "planar-3r", "--fault", "brake_slip:elbow@0.1"],
            "needs a joint: brake_slip:wrist, got 'elbow'",
        ),
    ],
)
def test_what_another_arm_cannot_run_is_one_line(argv, message, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    if message is None:  # uncertainty_f alone changes nothing the arm lacks: it runs
        assert code == 0
        return
    assert code == 2
    assert len(err) == 1 and message in err[0], err


def test_the_docs_any_arm_controller_runs_on_planar_3r():
    doc = (Path(__file__).parents[1] / "docs" / "controllers.md").read_text()
    code = doc[doc.index("class Hold:") : doc.index("```", doc.index("class Hold:"))]
    space: dict = {"np": np}
    exec(code, space)  # the docs' example, as written
    arm = load_arm("planar-3r")
    states = np.zeros((1, 6))
    states[0, :2] = 0.2  # both motor joints start off zero: the PD brings them back
    result = run_batch(
        controller=space["Hold"](), configs=[twin.PlantConfig()], duration=1.0,
        initial_states=states, brake_engaged=np.ones(1, bool), seeds=[0], arm=arm,
    )  # fmt: skip
    r = variant_result(result, 0)
    assert result.failures == [None]
    # 0.2 rad -> below half of it in 1 s: the law acts on both motors (a slow, soft PD:
    # kp 20 N m/rad on some 1 kg m^2; the 0.5 N m Coulomb friction alone holds 0.025 rad)
    for s in ("shoulder", "elbow"):
        assert abs(r.log.arrays[s][-1]) < 0.1


def test_calibrate_fits_a_log_of_another_arm(tmp_path, capsys):
    """planar-3r's coupling with 0.3 kg and 0.6 N m on both drives: the fit finds them from
    every joint's encoder and both tachometers (measured: 0.3057 kg, 0.5995 N m)."""
    path, js = tmp_path / "3r.csv", tmp_path / "c.json"
    argv = ["export-log", "coupling", "--arm", "planar-3r", "--duration", "1.0", "--set",
            "payload_mass=0.3", "--set", "friction_coulomb=0.6", "--out", str(path)]  # fmt: skip
    assert main(argv) == 0
    assert main(["calibrate", str(path), "--fit", "payload_mass,friction_coulomb",
                 "--json", str(js)]) == 0  # fmt: skip
    body = json.loads(js.read_text())
    fitted = body["parameters"]
    # the paper arm's goals (docs/calibration.md): payload within 5 %, Coulomb within 10 %
    assert fitted["payload_mass"]["value"] == pytest.approx(0.3, rel=0.05)
    assert fitted["friction_coulomb"]["value"] == pytest.approx(0.6, rel=0.10)
    assert set(body["after"]) == {"enc_shoulder", "enc_elbow", "enc_wrist", "tach_shoulder",
                                  "tach_elbow"}  # fmt: skip
    assert body["logs"][0]["arm"]["name"] == "planar-3r"


def test_faults_act_on_the_joints_the_arm_names(tmp_path):
    npz = tmp_path / "f.npz"
    faults = ["motor_loss:elbow@0+2", "encoder_stuck:wrist@0.2+0.1", "brake_slip=0.1@1.5"]
    argv = ["run", "coupling", "--arm", "planar-3r", "--npz", str(npz)]
    assert main([*argv, *(x for f in faults for x in ("--fault", f))]) == 0
    with np.load(npz) as z:
        t = z["pulse/t"]
        # the elbow's motor is lost for the whole run: commanded, never applied
        assert np.abs(z["pulse/u_cmd_elbow"]).max() > 1.0
        assert not z["pulse/u_applied_elbow"].any() and z["pulse/u_applied_shoulder"].any()
        # the wrist's encoder froze in [0.2, 0.3) s while the wrist moved on
        window = (t >= 0.2 - 1e-12) & (t < 0.3 - 1e-12)
        assert np.ptp(z["pulse/wrist_meas"][window]) == 0.0
        assert np.ptp(z["pulse/wrist"][window]) > 0.0
        # the one brake (no joint named) held only 0.1 x 12 N m from 1.5 s: never more
        late = t >= 1.5 + 1 / 2900
        # (1e-9 N m: the rating is 0.1 x 12.0 computed in floating point)
        assert np.abs(z["pulse/brake_torque"][late]).max() <= 0.1 * 12.0 + 1e-9


def test_every_joint_with_stops_reports_its_hits():
    from twin.scenarios.runs import run_scenario

    arm = load_arm("planar-4r")  # stops on the shoulder and on the wrist
    assert [j.name for j in arm.joints if j.range is not None] == ["shoulder", "wrist"]
    done = run_scenario("brake-catch", duration=2.0, arm=arm)
    result = done.runs["none"].result
    joints = {h.joint for h in result.stop_hits}
    assert joints == {"shoulder", "wrist"}  # both passive joints at 10 rad/s fling both
    texts = [e.detail for e in result.events if e.kind == "stop_hit"]
    assert any(t.startswith("wrist ") for t in texts)  # another joint's hit names it
    assert any(t.startswith(("lower stop", "upper stop")) for t in texts)  # z's: as ever
    assert result.limit_hits == len(result.stop_hits)


def test_a_sweep_runs_another_arm_with_columns_per_joint(tmp_path):
    import csv

    from twin.sweeps.spec import SweepSpec, canonical, read_sweep_file

    out = tmp_path / "sw"
    argv = ["sweep", "coupling", "--arm", "planar-3r", "--grid", "payload_mass=0,0.5"]
    assert main([*argv, "--duration", "0.5", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "variants.csv").open()))
    assert [r["payload_mass"] for r in rows] == ["0", "0.5"]
    assert {r["arm"] for r in rows} == {"planar-3r"}
    low = [float(r["wrist_min_deg"]) for r in rows]
    assert low[0] < low[1] < 0  # a payload on the wrist's link: it swings less far
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec"]["arm"]["name"] == "planar-3r"
    # a sweep file names its arm; the paper's spec keeps the data it had before arms
    spec_file = tmp_path / "s.toml"
    spec_file.write_text('scenario = "brake-catch"\narm = "planar-3r"\n[grid]\nseed = [0]\n')
    assert read_sweep_file(spec_file).arm == "planar-3r"
    assert "arm" not in canonical(SweepSpec(scenario="coupling", grid={"seed": (0,)}))
    # every scenario runs on every arm (Sec III's laws); positioning needs every brake
    assert SweepSpec(scenario="tracking", grid={"seed": (0,)}, arm="planar-3r").arm == "planar-3r"


def test_a_recording_of_another_arm_draws_every_link_and_channel(tmp_path):
    from tests.test_viz import rows_by_entity
    from twin.viz.recording import recording_problem

    path = tmp_path / "c.rrd"
    assert main(["run", "coupling", "--arm", "planar-4r", "--rrd", str(path)]) == 0
    assert recording_problem(path) is None
    rows, static = rows_by_entity(path)  # it also checks the one timeline
    n = 2 * 2900  # the coupling's 2 s
    link = "/pulse/arm"
    for i, joint in enumerate(["shoulder", "elbow", "wrist", "hand"]):
        link += f"/link{i + 1}"  # each link's transform turns by its joint's angle
        assert rows.get(link) == n and f"{link}/geom" in static
        assert rows.get(f"/pulse/joints/{joint}") == n == rows.get(f"/pulse/joints/{joint}_meas")
    for motor in ("shoulder", "wrist"):
        assert rows.get(f"/pulse/torque/{motor}") == n
    for passive in ("elbow", "hand"):  # a brake and a phase portrait per passive joint
        assert rows.get(f"/pulse/brake/{passive}") == n
        assert rows.get(f"/pulse/phase/{passive}/now") == n
    assert rows.get("/pulse/events", 0) > 0


def test_per_link_factors_and_per_joint_friction_on_any_arm():
    from twin.plant.mjcf import build_model
    from twin.scenarios.parameters import check, setup

    arm = load_arm("planar-3r")
    run = setup(twin.PlantConfig(), {"link3.mass_scale": 2.0, "elbow.friction_coulomb": 0.3}, 0)
    assert run.config.link_scales == (("link3.mass_scale", 2.0),)
    model, nominal = build_model(run.config, arm=arm), build_model(arm=arm)
    assert model.body("link3").mass[0] == 2.0 * nominal.body("link3").mass[0]
    dof = model.joint("elbow").dofadr[0]
    assert model.dof_frictionloss[dof] == 0.3 and nominal.dof_frictionloss[dof] == 0.5
    assert model.dof_frictionloss[model.joint("shoulder").dofadr[0]] == 0.5  # the others'
    # the paper's names are aliases of links 1 and 2's: the same model, to the bit
    a = build_model(twin.PlantConfig(m2_scale=1.3, lc1_scale=0.9))
    b = build_model(twin.PlantConfig(link_scales=(("link1.com_scale", 0.9),
                                                  ("link2.mass_scale", 1.3))))  # fmt: skip
    assert np.array_equal(a.body_mass, b.body_mass) and np.array_equal(a.body_ipos, b.body_ipos)
    for name, value, message in (
        ("link0.mass_scale", 1.0, "unknown parameter"),
        ("link2.mass_scale", 0.0, "must be finite and > 0"),
        ("elbow.friction_viscous", -1.0, "must be finite and >= 0"),
    ):
        with pytest.raises(ValueError, match=message):
            check(name, value)


def test_noises_draw_one_number_per_motor_and_passive_joint():
    from twin.scenarios.runs import run_scenario

    arm = load_arm("planar-4r")  # two motors, two passive joints
    values = {"torque_noise_std": 0.5, "elbow_rate_noise_std": 0.2}
    noisy = run_scenario("coupling", duration=0.3, arm=arm, values=values).runs["pulse"]
    clean = run_scenario("coupling", duration=0.3, arm=arm).runs["pulse"]
    a, b = noisy.result.log.arrays, clean.result.log.arrays
    for motor in ("shoulder", "wrist"):
        assert not np.array_equal(a[f"u_applied_{motor}"], b[f"u_applied_{motor}"])
    # independent draws: the two motors' noises differ (the pulse is the same on both)
    diff = [a[f"u_applied_{m}"] - b[f"u_applied_{m}"] for m in ("shoulder", "wrist")]
    assert not np.array_equal(diff[0], diff[1])
    for joint in ("elbow", "hand"):  # each passive joint's rate estimate is noisy
        assert not np.array_equal(a[f"{joint}d_meas"][:10], b[f"{joint}d_meas"][:10])


@pytest.mark.parametrize("arm_name", ["planar-3r", "planar-4r"])
def test_the_sec_iv_disturbance_on_any_arm_is_eqs_41_42_on_eq_10(arm_name):
    """The motors' tau_d makes MuJoCo's q'' = (1 + a_f s) f + (1 + a_b s) b u at random
    states (q = [q_act; q_pas], eq. (10) from twin.plant.chain)."""
    import mujoco

    from twin.plant import chain
    from twin.plant.mjcf import build_model, resolve
    from twin.rig.uncertainty import ChainDisturbance

    arm = load_arm(arm_name)
    cfg = twin.ideal_config(uncertainty=True, payload_mass=0.2)  # no friction: eq. (1)
    model = build_model(cfg, arm=arm)
    h = resolve(model, arm)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    dist = ChainDisturbance([cfg], arm, np.full((arm.r, 1), np.inf))
    order = [list(arm.motor_index).index(i) for i in (*arm.steer_index, *arm.act_index)]
    rows = [*arm.act_index, *arm.passive_index]  # q of eq. (10)
    for _ in range(20):
        theta, thetad = rng.uniform(-1.0, 1.0, arm.n), rng.uniform(-2.0, 2.0, arm.n)
        u = rng.uniform(-5.0, 5.0, arm.r)  # motor torques at the joints, joint order
        t = rng.uniform(0.0, 1.0)
        tau = np.zeros((arm.r, 1))
        dist.torque(t, np.concatenate([theta, thetad])[:, None], u[:, None],
                    np.zeros((len(arm.brake_index), 1), bool), tau)  # fmt: skip
        data.qpos[list(h.qpos)], data.qvel[list(h.dof)] = theta, thetad
        data.ctrl[list(h.motors)] = u / np.array(h.gears)
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[[h.dof[i] for i in arm.motor_index]] = tau[:, 0]
        mujoco.mj_forward(model, data)
        f, b = chain.reduced(arm, theta, thetad, 0.2)
        s = np.sin(2 * np.pi * cfg.uncertainty_hz * t)
        want = (1 + cfg.uncertainty_f * s) * f + (1 + cfg.uncertainty_b * s) * (b @ u[order])
        got = data.qacc[[h.dof[i] for i in rows]]
        # chain and the generated model agree to 1e-9 relative (tests/test_chain.py)
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8)


def test_the_disturbance_acts_while_the_brakes_are_released():
    arm = load_arm("planar-3r")
    cfg = twin.PlantConfig(uncertainty=True)
    result = run_batch(controller=Pulse(arm.r), configs=[cfg], duration=1.0,
                       initial_states=np.zeros((1, 6)), brake_engaged=np.zeros(1, bool),
                       brake_schedule=((0.6, True),), seeds=[0], arm=arm)  # fmt: skip
    log = variant_result(result, 0).log
    tau = np.abs(np.column_stack([log.arrays["tau_dist_shoulder"], log.arrays["tau_dist_elbow"]]))
    free, locked = ~log.arrays["brake"], log.arrays["brake"]
    assert tau[free].max() > 0.1 and not tau[locked].any()
    assert result.disturbance_capped[0] == 0  # far from H21's singular wrist angle


def test_score_runs_on_another_arm_with_its_parts(tmp_path, small_battery):
    """planar-3r's battery: the model criterion per link and motor, payload per link 3's mass."""
    small_battery(whole=("payload",))  # each part once, the payload's three levels: 23 runs
    out = tmp_path / "card"
    argv = ["score", "--quick", "--scenario", "step", "--controller", "ctc", "--out", str(out)]
    assert main([*argv, "--arm", "planar-3r"]) == 0
    card = json.loads((out / "scorecard.json").read_text())
    assert card["arm"]["name"] == "planar-3r"
    criteria = card["controllers"]["ctc"]["criteria"]
    links = {f"link{i}.{k}" for i in (1, 2, 3) for k in ("mass", "inertia", "com")}
    motors = {f"{j}.friction_{k}" for j in ("shoulder", "elbow") for k in ("viscous", "coulomb")}
    assert set(criteria["model"]["parts"]) == links | motors  # every part of this arm, only
    assert criteria["payload"]["unit"] == "x link 3 mass"
    assert criteria["payload"]["levels"] == [0.0, 1.04, 2.08]
    rows = [r for r in csv.DictReader((out / "variants.csv").open()) if r["criterion"] == "payload"]
    masses = [float(r["payload_mass"]) for r in rows]
    m3 = load_arm("planar-3r").links[2].mass  # link 3's mass [kg], models/planar-3r.toml
    assert masses == pytest.approx([0.0, 1.04 * m3, 2.08 * m3], rel=1e-12)


def test_per_link_and_per_joint_parameters_are_fitted_and_written(tmp_path, capsys):
    """link3's mass x1.5 and the elbow drive's Coulomb 0.8 N m on planar-3r: the fit finds
    both (measured: 1.4988, 0.79989) and its plant file replays the log to the count."""
    from twin.scenarios.plant_file import read_plant

    log, plant, js = tmp_path / "e.csv", tmp_path / "e.toml", tmp_path / "r.json"
    truth = ["--set", "link3.mass_scale=1.5", "--set", "elbow.friction_coulomb=0.8"]
    argv = ["export-log", "coupling", "--arm", "planar-3r", "--duration", "1.0", *truth]
    argv += ["--out", str(log)]
    assert main(argv) == 0
    fit = ["calibrate", str(log), "--arm", "planar-3r", "--fit",
           "link3.mass_scale,elbow.friction_coulomb", "--out", str(plant)]  # fmt: skip
    assert main(fit) == 0
    values = read_plant(plant)
    # the paper arm's calibration goals (docs/calibration.md): 5 % on a mass, 10 % on Coulomb
    assert values["link3.mass_scale"] == pytest.approx(1.5, rel=0.05)
    assert values["elbow.friction_coulomb"] == pytest.approx(0.8, rel=0.10)
    assert main(["replay", str(log), "--plant", str(plant), "--json", str(js)]) == 0
    errors = json.loads(js.read_text())["channels"]
    assert max(e["max_abs"] for e in errors.values()) <= 1  # a count at most on every channel


def test_a_users_description_exports_and_replays_with_a_channel_per_joint(tmp_path):
    """A 6-joint vertical arm written outside the project: export-log, then replay with
    --arm FILE (not shipped: the log's metadata alone cannot find it)."""
    own = tmp_path / "six.toml"
    shutil.copy(ARMS / "vertical-6.toml", own)
    arm = load_arm(own)
    log, js = tmp_path / "six.csv", tmp_path / "r.json"
    assert main(["export-log", "coupling", "--arm", str(own), "--duration", "0.5",
                 "--out", str(log)]) == 0  # fmt: skip
    header = next(x for x in log.read_text().splitlines() if x.startswith("t,"))
    assert [c for c in header.split(",") if c.startswith("enc_")] == [f"enc_{j}" for j in arm.names]
    assert main(["replay", str(log), "--arm", str(own), "--json", str(js)]) == 0
    channels = json.loads(js.read_text())["channels"]
    assert {f"enc_{j}" for j in arm.names} <= set(channels)
    assert all(c["max_abs"] == 0.0 for c in channels.values())  # its own log, same seed
