"""Sec III on any arm: the multi-input laws, their equality with the scalar ones, runs on n links.

The nominal model they use (``twin.plant.chain``) is checked against MuJoCo's ``mj_fullM``
and ``mj_rne`` at 1,000 random states of every shipped arm to 1e-9 in
``tests/test_chain.py::test_generated_model_equals_pinocchio``.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from twin.cli.main import main
from twin.controllers.active import JointPD, MultiJointPD
from twin.controllers.base import Observation
from twin.controllers.multi_input import (
    MultiComputedTorque,
    MultiCouplingPD,
    MultiSlidingMode,
    check_steerable,
)
from twin.controllers.passive import ComputedTorque, CouplingPD, SlidingMode
from twin.plant.arm import load_arm
from twin.scenarios.runs import run_scenario

ROOT = Path(__file__).parents[1]
# The general laws compute f, b by a linear solve (twin.plant.chain) where the scalar ones
# use eq. (39)'s closed form; both round near 1e-15 relative, amplified at most by 1/|b|
# down to its floor (20x): 1e-12 relative has a hundredfold margin over what we measured
# (3.6e-14 worst at 500 random states) and catches any modelling difference.
RTOL = 1e-12


def random_observation(size: int, seed: int) -> Observation:
    rng = np.random.default_rng(seed)
    obs = Observation.zeros(size)
    for row, span in ((obs.z, 2.0), (obs.q, 2.0), (obs.zd, 3.0), (obs.qd, 3.0)):
        row[:] = rng.uniform(-span, span, size)
    obs.q_ref[:], obs.qd_ref[:] = rng.uniform(-1.5, 1.5, size), rng.uniform(-2, 2, size)
    obs.qdd_ref[:], obs.z_target[:] = rng.uniform(-10, 10, size), rng.uniform(-1, 1, size)
    obs.t[:] = rng.uniform(0, 3, size)
    return obs


@pytest.mark.parametrize(
    ("scalar", "general"),
    [
        (SlidingMode, MultiSlidingMode),
        (ComputedTorque, MultiComputedTorque),
        (CouplingPD, MultiCouplingPD),
        (JointPD, MultiJointPD),
    ],
)
def test_general_laws_give_the_scalar_torques_on_the_paper_arm(scalar, general):
    obs = random_observation(500, seed=4)
    expected = scalar()(obs).copy()
    got = general()(obs)
    assert got.shape == expected.shape == (500,)
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0)


def test_sliding_mode_bounds_coincide_with_one_motor_and_fall_back_with_two():
    obs = random_observation(200, seed=5)
    paper, structured = MultiSlidingMode(), MultiSlidingMode(relative_bound=True)
    np.testing.assert_allclose(structured(obs), paper(obs), rtol=RTOL, atol=0)
    assert paper.relative_samples.sum() == 0  # one motor: eq. (34)'s denominator is 0.8
    arm = load_arm("planar-4r")
    o4 = _obs_of(arm, 100, seed=6)
    paper, structured = MultiSlidingMode(arm), MultiSlidingMode(arm, relative_bound=True)
    u1, u2 = paper(o4), structured(o4)
    assert u1.shape == u2.shape == (100, 2)
    # cond(b) ~ 6 on this arm: eq. (34)'s denominator 1 - Y2 ||b^-1 sgn s|| is below 0.1
    # at some states (there the structured bound is used: equal torques) and not at others
    used = paper.relative_samples.astype(bool)
    assert 0 < used.sum() < 100
    np.testing.assert_allclose(u1[used], u2[used], rtol=RTOL, atol=0)
    assert not np.allclose(u1[~used], u2[~used])
    assert paper.gain_floored_samples.sum() == structured.gain_floored_samples.sum() == 0


def _obs_of(arm, size: int, seed: int) -> Observation:
    """An observation of ``arm`` laid out as the engine lays it out (views of rows)."""
    rng = np.random.default_rng(seed)
    n, r = arm.n, arm.r
    meas, ref = rng.uniform(-0.5, 0.5, (2 * n, size)), rng.uniform(-1, 1, (3 * r, size))
    brakes = np.zeros((len(arm.brake_index), size), dtype=bool)
    paper = dict.fromkeys(("z", "q", "zd", "qd", "brake", "q_ref", "qd_ref", "qdd_ref"))
    return Observation(
        rng.uniform(0, 3, size), **paper, q_target=None, z_target=None, phase=np.zeros(size),
        theta=meas[:n].T, thetad=meas[n:].T, brakes=brakes.T, ref=ref[:r].T,
        ref_rate=ref[r : 2 * r].T, ref_acc=ref[2 * r :].T, targets=np.zeros((size, n)),
    )  # fmt: skip


def test_torques_come_per_motor_base_outwards_on_planar_3r():
    """planar-3r steers with the elbow (u = [elbow; shoulder]); torques come (shoulder, elbow)."""
    arm = load_arm("planar-3r")
    law = MultiComputedTorque(arm)
    obs = _obs_of(arm, 8, seed=7)
    u = law(obs)
    from twin.plant import chain

    f, b = chain.reduced(arm, obs.theta, obs.thetad)
    e, ed = law.model.errors(obs)
    want = np.linalg.solve(b, (obs.ref_acc - f - law.kd * ed - law.kp * e)[..., None])[..., 0]
    # the law inverts b by its SVD, the check by an LU solve: they differ by about
    # cond(b) eps (cond(b) <= 9 at these states; measured worst 6.8e-14 over 50 seeds)
    np.testing.assert_allclose(u, want[:, ::-1], rtol=RTOL)


def test_a_singular_target_is_refused_in_one_line():
    arm = load_arm("paper")
    check_steerable(arm, [0.0, math.radians(110)], "x")  # inside: sigma 0.0107 > 0.0077
    with pytest.raises(ValueError, match="cannot be reached through the coupling"):
        check_steerable(arm, [0.0, math.radians(112)], "x")


@pytest.mark.parametrize("name", ["planar-3r", "planar-4r"])
@pytest.mark.parametrize("scenario", ["tracking", "step", "position", "paper-sim"])
def test_every_scenario_runs_every_law_on_n_links(name, scenario):
    arm = load_arm(name)
    out = run_scenario(scenario, ["smc", "ctc", "pd"], duration=0.6, arm=arm)
    assert out.failure is None
    joints = [arm.names[i] for i in arm.q_index]
    for run in out.runs.values():
        m = run.metrics
        assert m["arm"] == name
        for j in joints:
            assert math.isfinite(m[f"{j}_rms_error_deg"])
        assert m["rms_error_deg"] == pytest.approx(
            math.sqrt(np.mean([m[f"{j}_rms_error_deg"] ** 2 for j in joints])), rel=1e-9
        )  # equal lengths: the RMS over joints is the RMS of the per-joint RMS values
    if scenario == "position":  # every joint's final error, success by the paper's rule
        assert {f"final_{j}_error_deg" for j in arm.names} <= set(out.runs["smc"].metrics)


def test_sliding_mode_tracks_on_planar_3r():
    """Measured (4 s, docs/arms.md): smc 0.39 deg RMS over both joints, ctc 1.31, pd 3.16."""
    out = run_scenario("tracking", ["smc", "ctc"], arm=load_arm("planar-3r"))
    smc, ctc = (out.runs[c].metrics for c in ("smc", "ctc"))
    assert smc["stop_hits"] == ctc["stop_hits"] == 0
    assert smc["rms_error_deg"] < 1.0 < ctc["rms_error_deg"]  # the scorecard's 1 deg rule


def test_a_users_arm_and_controller_run_tracking(tmp_path, capsys):
    desc = tmp_path / "mine.toml"
    shutil.copy(ROOT / "models" / "planar-3r.toml", desc)
    desc.write_text(desc.read_text().replace('name = "planar-3r"', 'name = "mine"'))
    law = tmp_path / "law.py"
    law.write_text(
        "from twin.controllers.multi_input import MultiComputedTorque\n"
        "class Mine(MultiComputedTorque):\n"
        "    pass\n"
    )
    argv = ["run", "tracking", "--arm", str(desc), "--controller", f"{law}:Mine"]
    assert main([*argv, "--duration", "0.5", "--json", str(tmp_path / "r.json")]) == 0
    text = capsys.readouterr().out
    assert "wrist_rms_error_deg" in text and "shoulder_rms_error_deg" in text


@pytest.mark.parametrize("name", ["planar-3r", "planar-4r"])
def test_position_reaches_every_target_on_n_links(name):
    """Measured (6 s, smc): planar-3r final errors shoulder 0.16, elbow 0.14, wrist -0.41
    deg; planar-4r elbow -0.49, hand 0.05 deg: within the paper's rule (1 deg passive,
    0.5 deg motor), every brake engaged, no stop hit."""
    arm = load_arm(name)
    m = run_scenario("position", ["smc"], arm=arm).runs["smc"].metrics
    assert m["success"] is True and m["stop_hits"] == 0
    for i, joint in enumerate(arm.names):
        tol = 0.5 if arm.joints[i].is_motor else 1.0
        assert abs(m[f"final_{joint}_error_deg"]) <= tol


def test_the_rules_and_the_list_name_another_arms_joints(capsys):
    from twin.score.battery import success_rule

    arm = load_arm("planar-3r")
    assert "joints of q (shoulder, wrist)" in success_rule("tracking", 1.0, arm).text
    assert success_rule("tracking").text.startswith("RMS elbow error")  # the paper's card
    assert main(["list"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("planar-3r")]
    assert len(lines) == 1 and "validated: paper-sim" in lines[0] and "tracking up to" in lines[0]


def test_a_reference_through_the_singularity_is_refused(tmp_path, capsys):
    """The paper's arm with a 60 deg amplitude: eq. (45)'s trough -120 deg is 0.8 deg from
    H21 = 0 (120.8 deg); tracking refuses it before running, exit 2, one line."""
    desc = tmp_path / "deep.toml"
    text = (ROOT / "models" / "paper.toml").read_text().replace('name = "paper"', 'name = "deep"')
    text = text.replace('symbol = "q"', 'symbol = "q"\nreference_amplitude_deg = 60', 1)
    desc.write_text(text)
    assert main(["run", "tracking", "--arm", str(desc), "--duration", "1.0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tracking's reference cannot be reached" in err[0], err


def test_a_sweep_runs_tracking_on_planar_4r_with_metrics_per_joint(tmp_path):
    import csv

    out = tmp_path / "sw"
    argv = ["sweep", "tracking", "--arm", "planar-4r", "--grid", "payload_mass=0,1.0"]
    assert main([*argv, "--duration", "0.5", "--out", str(out)]) == 0
    rows = [r for r in csv.DictReader((out / "variants.csv").open()) if r["controller"] == "smc"]
    assert [float(r["payload_mass"]) for r in rows] == [0.0, 1.0]
    for r in rows:
        assert float(r["hand_rms_error_deg"]) >= 0 and float(r["rms_error_deg"]) >= 0
    assert rows[0]["hand_rms_error_deg"] != rows[1]["hand_rms_error_deg"]
