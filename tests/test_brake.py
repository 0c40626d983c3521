"""The brake's rating: it holds below, slips against its kinetic torque above, re-locks."""

from __future__ import annotations

import json

import numpy as np
import pytest

import twin
from twin.cli.main import main
from twin.controllers.base import NoControl
from twin.plant import dynamics as dyn
from twin.plant.config import BRAKE_HOLDING_TORQUE, BRAKE_KINETIC_RATIO
from twin.scenarios.runs import run_scenario
from twin.sim.engine import run_batch, variant_result

from .conftest import FnController, square

FULL = 229.58517  # N m, the motor's rated torque at the shoulder
HOLD = BRAKE_HOLDING_TORQUE
KINETIC = BRAKE_KINETIC_RATIO * BRAKE_HOLDING_TORQUE


def locked_square_wave(amp, cfg, duration=1.0, q_lock=0.7):
    """A +-amp square wave (period 0.1 s) on the shoulder with the elbow locked at q_lock."""
    return twin.simulate(
        controller=FnController(square(amp, 0.1)),
        duration=duration,
        config=cfg,
        initial_state=(0.0, q_lock, 0.0, 0.0),
        brake_engaged=True,
    )


def test_realistic_lock_holds_below_its_rating():
    """+-25 N m needs ~2 N m of the lock (H21 / H11 x 25): far below 16 N m, no slip."""
    r = locked_square_wave(25.0, twin.PlantConfig())
    L = r.log
    assert L.brake.all() and not L.brake_slip.any()
    assert not r.events_of("brake_slip")
    assert np.abs(L.q - 0.7).max() <= 1e-4  # the bound; seen 4.1e-8 rad
    assert 1.0 < np.abs(L.brake_torque).max() < HOLD


def test_above_its_rating_the_lock_slips_and_relocks():
    """Full torque needs ~17.8 N m at q = 0.7 > 16 N m: the elbow slips, then re-locks."""
    cfg = twin.PlantConfig()
    r = locked_square_wave(FULL, cfg)
    L = r.log
    slips, holds = r.events_of("brake_slip"), r.events_of("brake_hold")
    assert slips and holds and L.brake_slip.any() and (L.brake & ~L.brake_slip).any()
    assert slips[0].t == 0.0 and "> holding 16.000 N m" in slips[0].detail
    # the breakaway period is stepped again slipping: the channel never exceeds the rating
    assert np.abs(L.brake_torque).max() <= HOLD
    assert L.brake_slip[0] and abs(L.brake_torque[0]) == pytest.approx(KINETIC, rel=1e-9)
    slipping = np.abs(L.brake_torque[L.brake_slip])
    assert slipping.max() <= KINETIC * (1 + 1e-9)  # friction is clamped at T_k in the solver
    assert np.median(slipping) == pytest.approx(KINETIC, rel=1e-6)  # mostly saturated
    assert np.ptp(L.q) > np.radians(5.0)  # it really slipped (seen ~16 deg)
    assert r.limit_hits == 0


def test_ideal_brake_never_slips():
    """ideal=True: infinite holding torque; full torque and a 30 rad/s catch are held."""
    r = locked_square_wave(FULL, twin.ideal_config(), duration=0.3)
    assert not r.log.brake_slip.any() and np.abs(r.log.q - 0.7).max() < 2 * np.pi / 1000
    catch = twin.simulate(
        controller=NoControl(),
        duration=0.2,
        config=twin.ideal_config(),
        initial_state=(0.0, 0.0, 0.0, 30.0),
        brake_schedule=[(0.05, True)],
    )
    assert not catch.events_of("brake_slip")
    assert np.abs(catch.log.brake_torque).max() > 400.0  # the rigid lock: ~16 N m per rad/s


def test_brake_catch_stops_within_5_percent_of_momentum_over_kinetic_torque():
    """brake-catch: elbow coasting, no shoulder torque, brake commanded at 0.1 s.

    With the shoulder free and a torque T on the elbow alone, eq. (37) reads
    H11 z'' + H12 q'' + C1 = 0 and H21 z'' + H22 q'' + C2 = T.  Eliminating z'':
    (H22 - H21^2 / H11) q'' = T - C2 + (H21 / H11) C1.  The effective inertia is
    I_eff = H22 - H21^2 / H11 (not H22: the free shoulder turns back as the elbow is
    braked); with T = -T_k sign(q') the elbow stops after I_eff |w0| / T_k.
    """
    done = run_scenario("brake-catch")
    run = done.runs["none"]
    L, m = run.result.log, run.metrics
    k_e = int(np.argmax(L.brake))
    assert L.t[k_e] == pytest.approx(0.12, abs=1e-12)  # commanded at 0.1 s + 20 ms latency
    p = twin.arm_params(twin.build_model(run.result.config))
    h11, h12, h22 = dyn.mass_matrix(p, L.q[k_e])
    i_eff = h22 - h12**2 / h11
    w0 = L.qd[k_e]  # 9.16 rad/s: coasting with the shoulder free, the rate drifts from 10
    estimate = i_eff * abs(w0) / KINETIC
    # 5 % (the bound) covers what the estimate leaves out: the velocity terms C
    # (a few % of T_k at 10 rad/s), I_eff changing over the 4.7 deg slip, the re-lock at
    # 0.25 rad/s instead of 0 (-2.7 %) and the control period (+-1.9 %); seen -1.0 %.
    assert m["stop_time_s"] == pytest.approx(estimate, rel=0.05)
    assert m["stop_time_estimate_s"] == pytest.approx(estimate, rel=1e-12)
    assert m["peak_brake_torque_nm"] <= HOLD
    assert np.abs(L.brake_torque[L.brake_slip]).max() == pytest.approx(KINETIC, rel=1e-9)
    assert m["holds"] and m["brake_slips"] == 1 and m["brake_holds"] == 1
    assert m["hold_drift_deg"] < 0.05  # the lock catching the last < 0.25 rad/s; seen 0.010
    assert m["slip_angle_deg"] == pytest.approx(np.degrees(0.5 * w0 * estimate), rel=0.05)


def test_lower_holding_torque_slips_longer():
    """Half the rating: about twice the stopping time (the catch scales as 1 / T_k)."""
    base = run_scenario("brake-catch").runs["none"].metrics
    half = run_scenario("brake-catch", values={"brake_holding_torque": HOLD / 2})
    m = half.runs["none"].metrics
    assert m["stop_time_s"] / base["stop_time_s"] == pytest.approx(2.0, rel=0.05)
    assert m["peak_brake_torque_nm"] <= HOLD / 2


def test_a_variant_with_slips_is_bit_identical_alone_and_in_a_batch():
    """Breakaway repeats a period for the slipping variants only: element-wise over B."""
    cfgs = [twin.PlantConfig(brake_holding_torque=h) for h in (16.0, 30.0, 10.0, 16.0)]
    states = np.array([[0, 0.7, 0, 0], [0, 0.7, 0, 0], [0, 0.3, 0, 0], [0, 0.0, 0, 5.0]], float)
    engaged = np.array([True, True, True, False])
    wave = square(FULL, 0.1)

    class Wave:
        def __init__(self, n):
            self.out = np.zeros(n)

        def reset(self):
            pass

        def __call__(self, obs):
            self.out[:] = wave(float(obs.t[0]))
            return self.out

    kw = {"duration": 0.4, "brake_schedule": [(0.05, True)]}
    batch = run_batch(controller=Wave(4), configs=cfgs, initial_states=states,
                      brake_engaged=engaged, seeds=[0, 1, 2, 3], **kw)  # fmt: skip
    slipped = 0
    for i in range(4):
        alone = twin.simulate(controller=Wave(1), config=cfgs[i], initial_state=states[i],
                              brake_engaged=bool(engaged[i]), seed=i, **kw)  # fmt: skip
        mine = variant_result(batch, i)
        for name, values in alone.log.arrays.items():
            np.testing.assert_array_equal(values, mine.log.arrays[name], err_msg=name)
        assert alone.events == mine.events
        slipped += bool(alone.events_of("brake_slip"))
    assert slipped == 3  # all but the 30 N m brake slip


def test_holding_torque_can_change_at_run_time():
    """A lower holding torque written during a run (e.g. a fault) makes the lock slip."""
    from twin.scenarios import env as twin_env

    env = twin_env.load("position", time_limit=0.3)
    env.reset()
    for _ in range(100):  # brake commanded at once: locked after its 20 ms (58 periods)
        env.step(np.array([50.0, 1.0]))
    brakes = env.task.rig.brake
    brake = brakes.units[0]  # the elbow's, the arm's one brake
    assert brake.engaged[0] and not brake.slipping[0]
    torque = abs(env.task.frame.brake_torque[0, 0])
    assert 1.0 < torque < HOLD  # 50 N m at the shoulder: ~4 N m in the lock
    brakes.set_holding(torque / 2)
    env.step(np.array([50.0, 1.0]))
    assert brake.slipping[0] and env.task.events[-1].kind == "brake_slip"
    kinetic = BRAKE_KINETIC_RATIO * torque / 2
    assert abs(env.task.frame.brake_torque[0, 0]) == pytest.approx(kinetic, rel=1e-9)


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"brake_holding_torque": 0.0}, "brake_holding_torque must be finite and > 0"),
        ({"brake_kinetic_ratio": 1.5}, "brake_kinetic_ratio must be <= 1"),
        ({"brake_kinetic_ratio": 0.0}, "brake_kinetic_ratio must be finite and > 0"),
        ({"brake_relock_rate": float("inf")}, "brake_relock_rate must be finite"),
    ],
)
def test_brake_parameters_are_validated(changes, needle):
    with pytest.raises(ValueError, match=needle):
        twin.PlantConfig(**changes)


def test_effective_brake_values():
    cfg = twin.PlantConfig()
    assert (cfg.holding_torque(), cfg.relock_rate) == (16.0, 0.25)
    ideal = twin.ideal_config(brake_holding_torque=5.0)
    assert ideal.holding_torque() == np.inf and ideal.relock_rate == np.inf


def test_run_json_lists_the_plant(tmp_path, capsys):
    js, rrd = tmp_path / "c.json", tmp_path / "c.rrd"
    argv = ["run", "brake-catch", "--set", "brake_holding_torque=20", "--json", str(js)]
    assert main([*argv, "--rrd", str(rrd)]) == 0
    body = json.loads(js.read_text())
    assert body["plant"]["brake_holding_torque"] == 20.0
    assert body["plant"]["brake_kinetic_ratio"] is None  # unset: the arm's description's
    assert body["arm"]["name"] == "paper"
    assert twin.plant.arm.paper_arm().joints[1].brake_kinetic_ratio == BRAKE_KINETIC_RATIO
    assert set(body["plant"]) == {f.name for f in twin.PlantConfig.__dataclass_fields__.values()}
    assert body["results"]["none"]["peak_brake_torque_nm"] <= 20.0
    assert rrd.stat().st_size > 0
    assert "brake-catch" in capsys.readouterr().out


def test_state_machine_transitions():
    """The brake alone on hand-set arrays: engage, breakaway, re-lock rules, release."""
    from twin.rig.brake import Brake

    cfg = twin.PlantConfig()
    model = twin.build_model(cfg)
    h = twin.resolve(model)
    qpos, qvel, eq, cons = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((1, 2))
    events = []
    elbow = twin.plant.arm.paper_arm().joints[1]
    brake = Brake([cfg], [model], qpos, qvel, eq, cons, elbow, (h.q_qpos, h.q_dof, h.brake))
    brake.on_event = lambda t, i, kind, detail: events.append(kind)
    out = np.zeros(1)

    def period(t, rate, torque):
        qvel[0, h.q_dof], cons[0, h.q_dof] = rate, torque
        brake.after_period(t, out)

    qvel[0, h.q_dof] = 1.0  # engaging at 1 rad/s > 0.25: it slips at T_k
    brake.set([True])
    assert brake.slipping[0] and eq[0, h.brake] == 0
    assert model.dof_frictionloss[h.q_dof] == KINETIC
    period(0.0, 0.2, -KINETIC)  # below the re-lock rate and slowing down: locks
    assert not brake.slipping[0] and eq[0, h.brake] == 1 and model.dof_frictionloss[h.q_dof] == 0
    period(0.1, 0.0, 20.0)  # the lock needs 20 N m > 16: breakaway (no stepper: not redone)
    assert brake.slipping[0] and out[0] == 20.0 and brake.slipped[0]
    period(0.2, 1e-3, KINETIC)  # speeding up from rest at the kinetic torque: still slipping
    assert brake.slipping[0]
    period(0.3, 2e-3, 5.0)  # speeding up, but the friction holds below T_k: stuck, locks
    assert not brake.slipping[0]
    assert events == ["brake_slip", "brake_hold", "brake_slip", "brake_hold"]
    brake.command(0.4, False)
    brake.update(0.4 + cfg.release_latency(elbow))
    assert not brake.engaged[0] and eq[0, h.brake] == 0
