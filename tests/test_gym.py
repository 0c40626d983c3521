"""The Gymnasium environments: registered ids, check_env, seeds, bit-identity to the twin,
the vector environment's autoreset, reset masks and randomisation."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twin
import twin.gym
from twin.controllers.references import CosineTracking, Step
from twin.gym.env import TwinEnv
from twin.gym.vector import TwinVectorEnv
from twin.plant.config import CONVERTER_BITS, RATED_TORQUE
from twin.scenarios.metrics import tracking_metrics
from twin.sim.goal import Goal

from .conftest import square

RATE = 2900
RANDOM = {"payload_mass": (0.0, 1.5), "tach_noise_std": (0.0, 0.005)}


def quiet_check(env):
    """check_env, without its advice on unbounded observations and unnormalised actions."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        check_env(env)


@pytest.mark.parametrize("env_id", sorted(twin.gym.ENV_IDS))
def test_every_id_makes_an_env_that_passes_check_env(env_id):
    env = gymnasium.make(env_id, duration=0.02)
    quiet_check(env.unwrapped)
    obs, info = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape and info["seed"] == 1
    size = 2 if env_id == "twin/Position-v0" else 1
    assert env.action_space.shape == (size,)


def test_module_prefix_imports_and_another_arm_passes_check_env():
    env = gymnasium.make("twin.gym:twin/Position-v0", arm="planar-3r", duration=0.02)
    quiet_check(env.unwrapped)
    # 3 encoders, 3 rates, 1 brake, 3 targets; 2 motor torques and 1 brake command
    assert env.observation_space.shape == (10,) and env.action_space.shape == (3,)
    tracking = gymnasium.make("twin/Tracking-v0", arm="planar-3r", duration=0.02)
    quiet_check(tracking.unwrapped)
    # 3 encoders, 3 rates, 1 brake, (q_d, q_d', q_d'') of both joints of q; 2 torques
    assert tracking.observation_space.shape == (13,) and tracking.action_space.shape == (2,)
    obs, _ = tracking.reset(seed=0)
    assert np.isfinite(obs).all()


def drive(env, torque, steps, brake_at=None, seed=5):
    """Observations (reset one first) and rewards of ``env`` under torque(t)."""
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for k in range(steps):
        t = k / RATE
        action = [torque(t)] if brake_at is None else [torque(t), float(t >= brake_at)]
        obs, reward, _, _, info = env.step(np.array(action))
        out.append(obs)
        rewards.append(reward)
    return np.array(out), np.array(rewards), info


def simulated(cfg, torque, duration, goal, brake_at=None, seed=5, faults=()):
    class Open:
        def reset(self):
            pass

        def __call__(self, o):
            return np.array([torque(float(o.t[0]))])

        if brake_at is not None:

            def brake_command(self, o):
                return o.t >= brake_at

    return twin.simulate(controller=Open(), duration=duration, config=cfg, seed=seed, goal=goal,
                         faults=faults)  # fmt: skip


TIMING = twin.PlantConfig(compute_delay=2, elbow_encoder_delay=3, overrun_probability=0.05)
FAULTS = ("tach_bias@0.05+0.1", "encoder_glitch:elbow=2@0.1", "motor_loss@0.2+0.03")


@pytest.mark.parametrize(
    ("task", "cfg", "faults"),
    [
        ("tracking", twin.PlantConfig(), ()),
        ("paper-sim", twin.ideal_config(uncertainty=True), ()),
        ("tracking", TIMING, FAULTS),
        ("tracking", twin.PlantConfig(uncertainty=True, torque_noise_std=0.5), FAULTS),
    ],
    ids=["tracking", "paper-sim", "timing+faults", "uncertainty+effects+faults"],
)
def test_env_is_bit_identical_to_simulate(task, cfg, faults):
    """Same torques and seed: every observation equals the log's sample, bit for bit."""
    torque = lambda t: 3.0 * math.sin(5 * t)  # noqa: E731
    env = TwinEnv(task, config=cfg, duration=0.3, faults=faults)
    obs, _, info = drive(env, torque, round(0.3 * RATE))
    log = simulated(cfg, torque, 0.3, Goal(CosineTracking()), faults=faults).log
    logged = [log.z_meas, log.q_meas, log.zd_meas, log.qd_meas, log.brake, log.q_ref,
              log.qd_ref, log.qdd_ref]  # fmt: skip
    # the env observes samples 0..N, the log holds 0..N-1 (each period's start)
    np.testing.assert_array_equal(obs[:-1], np.column_stack(logged))
    assert info["result"]["rms_error_deg"] == pytest.approx(
        tracking_metrics(log)["rms_error_deg"], rel=1e-12
    )  # the same samples, summed in another order (numpy's pairwise mean)


def test_position_env_brake_slip_is_bit_identical_to_simulate():
    """Full torque on the locked elbow: breakaways re-step periods in the cohort too."""
    torque = square(229.58517, 0.1)
    env = TwinEnv("position", duration=0.4)
    obs, _, _ = drive(env, torque, round(0.4 * RATE), brake_at=0.05)
    r = simulated(twin.PlantConfig(), torque, 0.4, None, brake_at=0.05)
    assert len(r.events_of("brake_slip")) > 2
    logged = np.column_stack(
        [r.log.z_meas, r.log.q_meas, r.log.zd_meas, r.log.qd_meas, r.log.brake]
    )
    np.testing.assert_array_equal(obs[:-1, :5], logged)
    assert env.events == r.events  # the env's monitor saw the same events


def test_step_env_follows_the_step_reference():
    env = TwinEnv("step", duration=0.05)
    obs, _, _ = drive(env, lambda t: 0.0, 10)
    goal = Goal(Step(math.pi / 3), q_target=math.pi / 3)
    log = simulated(twin.PlantConfig(), lambda t: 0.0, 10 / RATE, goal).log
    np.testing.assert_array_equal(
        obs[:-1, 5:], np.column_stack([log.q_ref, log.qd_ref, log.qdd_ref])
    )


def test_step_success_needs_the_holding_window():
    """The step rule reads the elbow from 1.5 s on: a shorter episode has no hold error."""
    short = TwinEnv("step", duration=0.01)
    _, _, info = drive(short, lambda t: 0.0, round(0.01 * RATE))
    assert info["result"]["hold_error_deg"] is None and not info["success"]


def test_seeded_resets_are_reproducible_and_seeds_matter():
    env = TwinEnv("tracking", duration=0.01, randomize=RANDOM)
    first, _, _ = drive(env, lambda t: 1.0, 20, seed=11)
    again, _, _ = drive(env, lambda t: 1.0, 20, seed=11)
    other, _, _ = drive(env, lambda t: 1.0, 20, seed=12)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)  # another tachometer noise and plant
    _, a = env.reset(seed=11)
    _, b = env.reset()
    _, c = env.reset(seed=11)
    _, d = env.reset()
    assert a == c and b == d and a != b  # reset() after reset(seed) draws the same episode


def test_randomized_plant_is_the_simulated_plant():
    """The drawn values are the episode's plant: the run equals twin.simulate with them."""
    env = TwinEnv("tracking", duration=0.1, randomize=RANDOM)
    obs, _, _ = drive(env, lambda t: 2.0, round(0.1 * RATE), seed=4)
    _, info = env.reset(seed=4)
    values = info["values"]
    assert 0.0 <= values["payload_mass"] <= 1.5 and 0.0 <= values["tach_noise_std"] <= 0.005
    cfg = twin.PlantConfig(**values)
    log = simulated(cfg, lambda t: 2.0, 0.1, Goal(CosineTracking()), seed=4).log
    logged = np.column_stack([log.z_meas, log.q_meas, log.zd_meas, log.qd_meas])
    np.testing.assert_array_equal(obs[:-1, :4], logged)


def single_runs(n, actions, seed, **kwargs):
    """n single envs (seeds seed + i) with next-step autoreset, as a vector env steps them."""
    out_obs, out_rew = [], []
    for i in range(n):
        env = TwinEnv("tracking", **kwargs)
        obs, _ = env.reset(seed=seed + i)
        o, r, auto = [obs], [], False
        for a in actions[:, i]:
            if auto:
                obs, _ = env.reset()
                reward, auto = 0.0, False
            else:
                obs, reward, term, trunc, _ = env.step(a)
                auto = term or trunc
            o.append(obs)
            r.append(reward)
        out_obs.append(o)
        out_rew.append(r)
    return np.array(out_obs).transpose(1, 0, 2), np.array(out_rew).T


@pytest.mark.parametrize("n", [1, 7, 64])
def test_each_sub_env_is_the_single_env_bit_for_bit(n):
    """Randomised plants, episodes of 58 steps, 130 steps: two autoresets per sub-env."""
    kwargs = {"duration": 0.02, "randomize": RANDOM}
    actions = np.random.default_rng(n).uniform(-20, 20, (130, n, 1))
    envs = gymnasium.make_vec("twin/Tracking-v0", num_envs=n,
                              vectorization_mode="vector_entry_point", **kwargs)  # fmt: skip
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=100)
    assert list(info["seed"]) == [100 + i for i in range(n)]
    vo, vr = [obs], []
    for a in actions:
        obs, reward, *_ = envs.step(a)
        vo.append(obs)
        vr.append(reward)
    so, sr = single_runs(n, actions, 100, **kwargs)
    np.testing.assert_array_equal(np.array(vo), so)
    np.testing.assert_array_equal(np.array(vr), sr)


def test_next_step_autoreset_and_redrawn_plants():
    envs = TwinVectorEnv(3, "tracking", duration=0.01, randomize=RANDOM)  # 29 steps
    _, first = envs.reset(seed=0)
    for _ in range(28):
        _, _, term, trunc, _ = envs.step(np.zeros((3, 1)))
        assert not (term | trunc).any()
    obs, reward, term, trunc, info = envs.step(np.zeros((3, 1)))
    assert trunc.all() and not term.any() and info["_result"].all()
    assert info["result"]["steps"].tolist() == [29] * 3
    obs, reward, term, trunc, info = envs.step(np.full((3, 1), 50.0))  # the action is ignored
    assert (reward == 0).all() and not (term | trunc).any() and info["_seed"].all()
    again = envs.twins.obs.copy()
    np.testing.assert_array_equal(obs, again)
    redrawn = info["values"]["payload_mass"]
    assert np.all(redrawn != first["values"]["payload_mass"])  # each sub-env drew again
    assert len(set(redrawn.tolist())) == 3  # and each from its own stream


def test_one_batch_step_per_vector_step(monkeypatch):
    envs = TwinVectorEnv(16, "tracking", duration=0.005)
    envs.reset(seed=0)
    calls = []
    batch = envs.twins.core.batch
    real = batch.step
    monkeypatch.setattr(batch, "step", lambda **kw: calls.append(kw["ids"].size) or real(**kw))
    for _ in range(20):  # through the autoreset at step 15
        envs.step(np.ones((16, 1)))
    assert calls[:14] == [16] * 14 and len(calls) == 20


def test_reset_mask_resets_only_the_masked_sub_envs():
    """disabled mode: the others go on as if nothing happened; the masked ones start anew."""
    n, steps = 5, 40
    actions = np.random.default_rng(3).uniform(-10, 10, (2 * steps, n, 1))
    ref = TwinVectorEnv(n, "tracking", duration=1.0, autoreset_mode="disabled")
    ref.reset(seed=7)
    ref_obs = [ref.step(a)[0] for a in actions]
    envs = TwinVectorEnv(n, "tracking", duration=1.0, autoreset_mode="disabled")
    envs.reset(seed=7)
    got = [envs.step(a)[0] for a in actions[:steps]]
    mask = np.array([False, True, False, True, False])
    obs, info = envs.reset(seed=[None, 50, None, 51, None], options={"reset_mask": mask})
    assert info["_seed"].tolist() == mask.tolist()
    got += [envs.step(a)[0] for a in actions[steps:]]
    got = np.array(got)
    np.testing.assert_array_equal(got[:, ~mask], np.array(ref_obs)[:, ~mask])
    for i, seed in ((1, 50), (3, 51)):
        single = TwinEnv("tracking", duration=1.0)
        o, _ = single.reset(seed=seed)
        np.testing.assert_array_equal(obs[i], o)
        for k, a in enumerate(actions[steps:, i]):
            np.testing.assert_array_equal(got[steps + k, i], single.step(a)[0])


def test_same_step_autoreset_reports_the_final_observation():
    envs = TwinVectorEnv(2, "tracking", duration=0.002, autoreset_mode="same_step")  # 6 steps
    envs.reset(seed=0)
    for _ in range(5):
        envs.step(np.zeros((2, 1)))
    obs, _, _, trunc, info = envs.step(np.zeros((2, 1)))
    assert trunc.all() and info["_final_obs"].all() and info["_seed"].all()
    # obs is the new episode's sample 0 (q_ref(0) = 0), final_obs the ended one's last
    assert (obs[:, 5] == 0.0).all() and all(f[5] < 0.0 for f in info["final_obs"])
    np.testing.assert_array_equal(obs, envs.twins.obs)


def test_success_is_the_scorecards_rule():
    """Zero torque: the elbow stays put while eq. (45) leaves 0 (0.55 deg at 0.05 s, 28 deg
    at 0.5 s): within the 1 deg RMS rule over 0.05 s, not over 0.5 s."""
    results = {}
    for duration in (0.05, 0.5):
        env = TwinEnv("tracking", duration=duration)
        _, _, info = drive(env, lambda t: 0.0, round(duration * RATE))
        results[duration] = info
        log = simulated(twin.PlantConfig(), lambda t: 0.0, duration, Goal(CosineTracking())).log
        rms = tracking_metrics(log)["rms_error_deg"]
        assert info["result"]["rms_error_deg"] == pytest.approx(rms, rel=1e-12)  # summing order
        assert info["result"]["stop_hits"] == 0 and not info["result"]["failed"]
    assert results[0.05]["success"] and results[0.05]["result"]["rms_error_deg"] < 1.0
    assert not results[0.5]["success"] and results[0.5]["result"]["rms_error_deg"] > 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": "walk"}, "unknown task 'walk'; known: tracking, step, position, paper-sim"),
        ({"values": {"payload_mas": 1.0}}, "unknown parameter 'payload_mas'"),
        ({"values": {"payload_mass": -1.0}}, "parameter payload_mass must be in"),
        ({"randomize": {"payload_mass": (1.0, 0.5)}}, "randomize payload_mass: expected"),
        ({"randomize": {"payload_mass": (0.0, 99.0)}}, "parameter payload_mass must be in"),
        ({"randomize": {"seed": (0, 3)}}, "randomize seed: give a list"),
        ({"duration": -1.0}, "duration must be finite and > 0 s"),
        ({"reward_weights": (1.0, 2.0)}, "reward_weights must be 3 finite numbers"),
        ({"faults": ["motorloss@1"]}, "unknown fault 'motorloss'"),
        ({"render_mode": "human"}, "render_mode: the twin's environments do not render"),
        ({"action": "volts"}, "action must be one of torque, normalized, dac"),
        ({"action": "dac", "randomize": {"converter_bits": [10, 12]}}, "randomize no conv"),
    ],
)
def test_bad_options_are_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message) as err:
        TwinEnv(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_vector_options_are_one_line():
    with pytest.raises(ValueError, match="autoreset_mode: one of next_step, same_step, disabled"):
        TwinVectorEnv(2, autoreset_mode="sometimes")
    envs = TwinVectorEnv(2, duration=0.01)
    with pytest.raises(ValueError, match="step before reset"):
        envs.step(np.zeros((2, 1)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"reset_mask: a numpy bool array of shape \(2,\)"):
        envs.reset(options={"reset_mask": [True, False]})
    with pytest.raises(ValueError, match="reset_mask: at least one True"):
        envs.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match=r"action: expected finite numbers of shape \(2, 1\)"):
        envs.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="with NaN or inf"):
        envs.step(np.full((2, 1), np.nan))
    with pytest.raises(ValueError, match=r"seed: one per sub-environment \(2\), got 3"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match=r"reset options: only reset_mask, got \['walk'\]"):
        envs.reset(options={"walk": 1})
    with pytest.raises(ValueError, match="reset options: this environment takes none"):
        TwinEnv(duration=0.01).reset(options={"reset_mask": np.ones(1, dtype=bool)})


def test_brake_slips_in_a_vector_env_after_a_partial_reset_equal_the_single_env():
    """Position, full torque square waves on the locked elbows: breakaways re-step periods of
    some rows of a cohort, and of two cohorts after a reset_mask split the batch."""
    n, steps = 3, 500
    torque = square(229.58517, 0.1)
    actions = np.zeros((2 * steps, n, 2))
    for k in range(2 * steps):
        t = k / RATE
        actions[k, :, 0] = [torque(t), -torque(t), 0.5 * torque(t)]
        actions[k, :, 1] = t >= 0.02
    envs = TwinVectorEnv(n, "position", duration=1.0, autoreset_mode="disabled")
    envs.reset(seed=2)
    got = [envs.step(a)[0] for a in actions[:steps]]
    envs.reset(seed=[None, 9, None], options={"reset_mask": np.array([False, True, False])})
    assert len(envs.twins.core.cohorts) == 2
    got = np.array(got + [envs.step(a)[0] for a in actions[steps:]])
    slips = [e for c in envs.twins.core.cohorts for ev in c.monitor.events for e in ev]
    assert sum(e.kind == "brake_slip" for e in slips) > 2
    for i, seed in enumerate((2, 9, 4)):
        single = TwinEnv("position", duration=1.0)
        single.reset(seed=seed)
        start = steps if i == 1 else 0
        if i != 1:
            mine = [single.step(a)[0] for a in actions[:, i]]
        else:
            mine = [single.step(a)[0] for a in actions[steps:, i]]
        np.testing.assert_array_equal(got[start:, i], np.array(mine))


def test_dac_and_normalized_actions_are_the_torque_action_in_other_units():
    """A D/A-code action k is the torque action k x torque per code, bit for bit, and the
    D/A converts it back to code k; a normalized action x is x times the rating."""
    steps = 400
    codes = np.rint(40.0 * np.sin(np.arange(steps) / 30.0))  # whole codes, +-40 (4.5 N m)
    dac, torque = TwinEnv("tracking", action="dac"), TwinEnv("tracking")
    lsb = dac.twins.torque_per_code[0]
    half = 2.0 ** (CONVERTER_BITS - 1)  # the paper's 12-bit D/A: 2048 codes a side
    assert (dac.action_space.low[0], dac.action_space.high[0]) == (-half, half - 1)
    assert lsb == RATED_TORQUE / half  # models/paper.toml's rated torque over 2^11 codes
    a, _, _ = drive(dac, lambda t: codes[round(t * RATE)] + 0.3, steps)  # rounded to codes
    b, _, _ = drive(torque, lambda t: codes[round(t * RATE)] * lsb, steps)
    assert a.tobytes() == b.tobytes()
    norm = TwinEnv("tracking", action="normalized")  # x rating, then the D/A's code again
    c, _, _ = drive(norm, lambda t: codes[round(t * RATE)] * lsb / RATED_TORQUE, steps)
    assert c.tobytes() == b.tobytes()


def test_dac_actions_take_the_d_a_of_the_fixed_values():
    """With ``values`` setting converter_bits (10 bits: 512 codes a side), a D/A-code
    action is in that D/A's codes and units: the torque action of k x its torque per code,
    bit for bit (the space and the unit were the 12-bit D/A's, a code applied as k / 4)."""
    steps, ten = 200, {"converter_bits": 10}
    codes = np.rint(10.0 * np.sin(np.arange(steps) / 30.0))  # whole codes, +-10 (4.5 N m)
    dac, torque = TwinEnv("tracking", action="dac", values=ten), TwinEnv("tracking", values=ten)
    lsb = dac.twins.torque_per_code[0]
    assert (dac.action_space.low[0], dac.action_space.high[0]) == (-512.0, 511.0)
    assert lsb == RATED_TORQUE / 512
    a, _, _ = drive(dac, lambda t: codes[round(t * RATE)], steps)
    b, _, _ = drive(torque, lambda t: codes[round(t * RATE)] * lsb, steps)
    assert a.tobytes() == b.tobytes()
