"""Shoulder stops, stop-hit events and metrics, the capped Sec IV disturbance, long runs."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

import twin
from twin.cli.main import main
from twin.controllers.references import CosineTracking
from twin.plant import dynamics as dyn
from twin.plant.nominal import NOMINAL
from twin.rig.uncertainty import cap_torque
from twin.scenarios.registry import SCENARIOS, get_scenario
from twin.scenarios.runs import run_scenario
from twin.sim.monitor import STOP_HYSTERESIS

from .conftest import FnController

RATE = 2900.0
LOWER, UPPER = math.radians(-150.0), math.radians(60.0)  # models/passive_arm.xml
STOP_BOUND_DEG = 0.5  # issue 9: a believable stop holds the shoulder within 0.5 deg


@pytest.fixture(scope="module")
def tracking_10s():
    """The issue's run: `twin run tracking --duration 10` (smc and ctc, about 6 s)."""
    return run_scenario("tracking", duration=10.0)


@pytest.fixture(scope="module")
def paper_sim_10s():
    """`twin run paper-sim --duration 10 --ideal` (diverged at 6.36 s before the cap)."""
    return run_scenario("paper-sim", duration=10.0, ideal=True)


def full_torque_run(config: twin.PlantConfig, duration: float = 0.4, **kwargs):
    """Full positive torque from the lower stop: the fastest hit the motor can make."""
    torque = twin.resolve(twin.build_model(config)).torque_max
    return twin.simulate(
        controller=FnController(lambda t: torque),
        duration=duration,
        config=config,
        initial_state=(LOWER + 1e-6, 0.0, 0.0, 0.0),
        **kwargs,
    )


def test_10s_tracking_stays_within_half_a_degree_of_the_range(tracking_10s):
    """Both controllers hit the stops (zero dynamics); the stop holds them within 0.5 deg."""
    assert tracking_10s.failure is None
    for name in ("smc", "ctc"):
        m = tracking_10s.runs[name].metrics
        lo, hi = m["shoulder_range_deg"]
        # before: -166.3 and +75.2 deg (MuJoCo's default soft limit); now 0.19-0.32 deg past
        assert -150.0 - STOP_BOUND_DEG < lo < -150.0 and 60.0 < hi < 60.0 + STOP_BOUND_DEG
        assert m["stop_hits"] > 1 and m["after_stop_hit"] and m["limit_hits"] == m["stop_hits"]
        assert m["max_stop_penetration_deg"] == pytest.approx(max(-150.0 - lo, hi - 60.0))
        # the zero dynamics reach the lower stop at 5.29 s (smc) / 5.30 s (ctc)
        assert 5.2 < m["first_stop_hit_s"] < 5.4


@pytest.mark.parametrize("locked", [False, True])
def test_full_speed_hit_is_shallow_stable_and_loses_energy(locked):
    """About 44 rad/s into the upper stop: penetration, no bad qacc, no energy gain."""
    cfg = twin.ideal_config()
    r = full_torque_run(cfg, brake_engaged=locked)
    hit = r.stop_hits[0]
    assert r.events_of("stop_hit")[0].t == hit.t
    assert hit.stop == "upper" and 40.0 < hit.speed < 46.0  # measured 43.5 / 44.3 rad/s
    assert 0.0 < hit.penetration_deg < STOP_BOUND_DEG  # sampled at 2.9 kHz
    assert not r.mujoco_warnings  # no mjWARN_BADQACC (nor any other warning)
    p = twin.arm_params(twin.build_model(cfg))
    k_in, k_out = round(hit.t * RATE) - 1, round(hit.t_exit * RATE)
    L = r.log
    energy = dyn.kinetic_energy(p, L.q, L.zd, L.qd)
    # the rebound keeps at most what came in (measured 20 % free, 1.4 % locked); the
    # motor, still at full torque, pushes against the rebound
    assert energy[k_out] < energy[k_in]
    assert L.zd[k_out] < 0.0  # it bounced


def test_stop_penetration_and_peak_torque_per_physics_step():
    """The documented stop figures, at every RK4 step: 0.315 deg and 1.15e5 N m."""
    model = twin.build_model(twin.ideal_config())
    h = twin.resolve(model)
    data = mujoco.MjData(model)
    data.qpos[h.z_qpos] = LOWER
    data.ctrl[h.motor] = h.ctrl_max
    p = twin.arm_params(model)
    deepest = peak = 0.0
    energy_in = None
    for _ in range(round(0.3 / model.opt.timestep)):
        before = dyn.kinetic_energy(p, data.qpos[h.q_qpos], data.qvel[h.z_dof], data.qvel[h.q_dof])
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # the constraint force at the new state
        pen = data.qpos[h.z_qpos] - UPPER
        if pen > 0.0 and energy_in is None:
            energy_in = before
            data.ctrl[h.motor] = 0.0  # the bounce alone: no motor work
        if energy_in is not None:
            deepest = max(deepest, pen)
            peak = max(peak, abs(data.qfrc_constraint[h.z_dof]))  # the limit, not the brake
            if pen <= 0.0:
                break
    energy_out = dyn.kinetic_energy(p, data.qpos[h.q_qpos], data.qvel[h.z_dof], data.qvel[h.q_dof])
    assert math.degrees(deepest) < STOP_BOUND_DEG  # measured 0.315 deg
    assert energy_out < 0.5 * energy_in  # measured 0.204: no energy gain in the bounce
    # docs/assumptions.md quotes 1.15e5 N m; 10 % keeps the docs true to the model
    assert peak == pytest.approx(1.15e5, rel=0.1)
    assert not any(data.warning[i].number for i in range(len(data.warning)))


def test_hit_still_open_at_the_end_has_its_depth_and_no_exit():
    """Pushed into the stop from rest: one hit, speed 0, still in at the end."""
    cfg = twin.ideal_config()
    torque = twin.resolve(twin.build_model(cfg)).torque_max
    r = twin.simulate(
        controller=FnController(lambda t: torque),
        duration=0.2,
        config=cfg,
        initial_state=(UPPER + 1e-4, 0.0, 0.0, 0.0),
    )
    (hit,) = r.stop_hits
    assert hit.stop == "upper" and hit.speed == 0.0 and hit.t_exit is None
    # started 1e-4 rad in; the monitor checks after each period, when the stop has pushed
    # it partly back (measured 0.0045 deg of the 0.0057 deg start)
    assert 0.5 * math.degrees(1e-4) < hit.penetration_deg < math.degrees(1e-4)
    (event,) = r.events_of("stop_hit")
    assert event.detail == hit.detail() and "at the stop at the end" in event.detail
    assert r.limit_hits == 1


def test_hysteresis_merges_chatter_into_one_hit():
    """A stop hit ends only 0.1 deg back inside: the rebounds re-enter as new hits."""
    r = full_torque_run(twin.ideal_config(), duration=0.6)
    for hit in r.stop_hits:
        if hit.t_exit is not None:
            k = round(hit.t_exit * RATE)
            assert r.log.z[k] < UPPER - STOP_HYSTERESIS
    times = [h.t for h in r.stop_hits]
    assert times == sorted(times) and len(set(times)) == len(times)


def test_cli_says_a_run_hit_a_stop_and_went_past_its_validated_length(tmp_path, capsys):
    js = tmp_path / "t.json"
    argv = ["run", "tracking", "--controller", "smc", "--duration", "6", "--json", str(js)]
    assert main(argv) == 0  # hitting a stop is physics
    err = capsys.readouterr().err.splitlines()
    warn = [line for line in err if "warning" in line]
    assert len(warn) == 1 and "past tracking's validated 5 s" in warn[0] and "-80 deg" in warn[0]
    stop = [line for line in err if "hit a shoulder stop" in line]
    assert len(stop) == 1 and stop[0].startswith("twin run: smc") and "after a stop hit" in stop[0]
    m = json.loads(js.read_text())["results"]["smc"]
    assert m["stop_hits"] >= 1 and m["limit_hits"] == m["stop_hits"] and m["after_stop_hit"]
    assert m["first_stop_hit_s"] == pytest.approx(5.2928, abs=1e-3)  # 1 ms: one sample is 0.34
    assert 0.0 < m["max_stop_penetration_deg"] < STOP_BOUND_DEG


def test_default_runs_stay_inside_their_validated_length(capsys):
    for s in SCENARIOS.values():
        assert s.past_validated(s.duration) is None and s.past_validated(None) is None
    assert get_scenario("tracking").past_validated(5.0) is None
    assert "validated 5 s" in get_scenario("paper-sim").past_validated(5.5)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "4 s, validated up to 5 s" in out and "validated any length" in out


def test_default_run_reports_no_stop_hit(reproduced):
    for done in reproduced.scenarios.values():
        for run in done.runs.values():
            m = run.metrics
            assert m["stop_hits"] == 0 and m["first_stop_hit_s"] is None
            assert not m["after_stop_hit"]


def test_cap_is_elementwise_and_counts():
    tau = np.array([1.0, -300.0, 250.0, np.nan])
    cap = np.array([229.585, 229.585, 300.0, 229.585])
    capped = np.zeros(4, dtype=np.int64)
    cap_torque(tau, cap, capped)
    np.testing.assert_array_equal(tau[:3], [1.0, -229.585, 250.0])
    np.testing.assert_array_equal(capped, [0, 1, 0, 0])  # NaN is left to the monitor


def test_capped_disturbance_keeps_10s_ideal_paper_sim_finite(paper_sim_10s):
    assert paper_sim_10s.failure is None  # before: "diverged" at 6.36 s (tau_d -4.6e6 N m)
    for name in ("smc", "ctc"):
        run = paper_sim_10s.runs[name]
        tau = run.result.log.tau_dist
        rated = twin.resolve(twin.build_model()).torque_max  # the motor's joint rating
        assert np.isfinite(tau).all() and np.abs(tau).max() <= rated
        capped = run.metrics["disturbance_capped_samples"]
        assert capped == int((np.abs(tau) == np.abs(tau).max()).sum()) > 0
        # inside the envelope (4 s) the cap never binds: abs(tau_d) <= 1.98 N m there
        assert np.abs(tau[: round(4.0 * RATE)]).max() < 2.0
        assert run.metrics["after_stop_hit"]


def test_reproduced_paper_sim_never_caps(reproduced):
    for run in reproduced.runs["paper-sim"].values():
        assert run.metrics["disturbance_capped_samples"] == 0


def test_shoulder_drift_is_the_zero_dynamics_of_eq_45(paper_sim_10s):
    """Eq. (38) with q = q_d: -42 deg over the first period, -78 over the second."""
    ref = CosineTracking()
    p = NOMINAL
    buf = [np.zeros(1) for _ in range(3)]

    def accel(t: float, zd: float) -> float:
        ref(np.array([t]), *buf)
        return float(dyn.active_accel(p, buf[0][0], zd, buf[2][0]))

    z, zd, dt, zero = 0.0, 0.0, 1e-3, {}
    for k in range(4001):  # RK4 on (z, z')
        if k % 2000 == 0:
            zero[k // 1000] = math.degrees(z)
        t = k * dt
        k1 = (zd, accel(t, zd))
        k2 = (zd + dt / 2 * k1[1], accel(t + dt / 2, zd + dt / 2 * k1[1]))
        k3 = (zd + dt / 2 * k2[1], accel(t + dt / 2, zd + dt / 2 * k2[1]))
        k4 = (zd + dt * k3[1], accel(t + dt, zd + dt * k3[1]))
        z += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        zd += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert zero[2] == pytest.approx(-42.0, abs=0.5) and zero[4] == pytest.approx(-120.4, abs=0.5)
    for name in ("smc", "ctc"):
        z_run = np.degrees(paper_sim_10s.runs[name].result.log.z)
        # 1 deg: the controllers track q_d to a fraction of a degree, so z follows eq. (38)
        assert z_run[round(2.0 * RATE)] == pytest.approx(zero[2], abs=1.0)
        assert z_run[round(4.0 * RATE)] == pytest.approx(zero[4], abs=1.0)
