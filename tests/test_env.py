"""The dm_control environments pass dm_env's interface tests and behave like the twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import twin
from twin.plant.config import SAMPLE_RATE_HZ as RATE
from twin.scenarios import env as twin_env


class TrackingEnvTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return twin_env.load("tracking", time_limit=0.01)  # 29 steps: episodes end in the test

    def make_action_sequence(self):
        for _ in range(70):  # more than two episodes
            yield np.array([0.5])


class PositionEnvTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return twin_env.load("position", time_limit=0.01)

    def make_action_sequence(self):
        for i in range(70):
            yield np.array([0.5, float(i > 10)])


def test_step_is_one_control_period_and_episode_length():
    env = twin_env.load("tracking", time_limit=0.05)
    ts = env.reset()
    steps = 0
    while not ts.last():
        ts = env.step(np.array([0.0]))
        steps += 1
    assert steps == 145  # 0.05 s at 2.9 kHz
    assert ts.observation["time"][0] == pytest.approx(0.05)
    assert env.physics.data.time == pytest.approx(0.05, abs=1e-12)
    assert env.control_timestep() == pytest.approx(1 / RATE)


def test_an_observation_is_a_copy_not_a_view_of_the_rig():
    """An observation kept from reset still holds its values after the episode moves on
    (the reference was a view into the rig's frame: it changed under the caller)."""
    env = twin_env.load("tracking", time_limit=0.05)
    first = env.reset().observation
    kept = {name: np.array(value, copy=True) for name, value in first.items()}
    for _ in range(100):
        env.step(np.array([1.0]))
    for name, value in first.items():
        np.testing.assert_array_equal(value, kept[name], err_msg=name)


def test_action_spec_is_the_motor_rating_and_named_access():
    env = twin_env.load("position")
    spec = env.action_spec()
    assert spec.shape == (2,)
    assert spec.maximum[0] == pytest.approx(64 * 508 * 7.0615518e-3, rel=1e-7)
    assert (spec.minimum[1], spec.maximum[1]) == (0.0, 1.0)
    env.reset()
    assert env.physics.named.data.qpos["elbow"][0] == 0.0


def env_and_simulate(task, cfg, torque, duration, brake_at=None, seed=5, faults=()):
    """The env driven by torque(t) (and a brake command from ``brake_at``) vs twin.simulate.

    With faults the simulation's brake command comes from the controller at every sample,
    as the env's action gives it (a schedule commands once: a lost command stays lost).
    """
    env = twin_env.load(task, config=cfg, time_limit=duration, seed=seed, faults=faults)
    ts = env.reset()
    states, obs = [], []
    k = 0
    while not ts.last():
        t = k / RATE
        action = [torque(t)] if task == "tracking" else [torque(t), float(t >= brake_at)]
        ts = env.step(np.array(action))
        d = env.physics.named.data
        states.append([d.qpos["shoulder"][0], d.qpos["elbow"][0], d.qvel["shoulder"][0],
                       d.qvel["elbow"][0]])  # fmt: skip
        obs.append([*ts.observation["encoders"], ts.observation["tachometer"][0],
                    ts.observation["elbow_rate"][0], ts.observation["brake"][0]])  # fmt: skip
        k += 1

    class Open:
        def reset(self):
            pass

        def __call__(self, o):
            return np.array([torque(float(o.t[0]))])

    class OpenWithBrake(Open):
        def brake_command(self, o):
            return o.t >= brake_at

    by_controller = brake_at is not None and bool(faults)
    schedule = [] if brake_at is None or by_controller else [(brake_at, True)]
    r = twin.simulate(controller=OpenWithBrake() if by_controller else Open(), duration=duration,
                      config=cfg, seed=seed, brake_schedule=schedule, faults=faults)  # fmt: skip
    return np.array(states), np.array(obs), r, env.task.events


@pytest.mark.parametrize(
    "cfg",
    [twin.PlantConfig(), twin.ideal_config(uncertainty=True), twin.PlantConfig(uncertainty=True)],
    ids=["realistic", "paper-sim", "realistic+uncertainty"],
)
def test_env_is_bit_identical_to_simulate(cfg):
    """Same rig component, same seed: the env's states and observations equal the log's."""
    states, obs, r, _ = env_and_simulate("tracking", cfg, lambda t: 3.0 * math.sin(5 * t), 0.3)
    log = r.log
    # the log holds the state at the start of each period; the env reports it at the end
    true = np.column_stack([log.z, log.q, log.zd, log.qd])[1:]
    np.testing.assert_array_equal(states[:-1], true)
    meas = np.column_stack([log.z_meas, log.q_meas, log.zd_meas, log.qd_meas, log.brake])[1:]
    np.testing.assert_array_equal(obs[:-1], meas)
    if cfg.uncertainty:
        assert np.abs(log.tau_dist).max() > 0.1  # the Sec IV torque acted in both


def test_env_brake_is_bit_identical_to_simulate():
    cfg = twin.PlantConfig()
    states, obs, r, _ = env_and_simulate("position", cfg, lambda t: 2.0, 0.3, brake_at=0.1)
    true = np.column_stack([r.log.z, r.log.q, r.log.zd, r.log.qd])[1:]
    np.testing.assert_array_equal(states[:-1], true)
    np.testing.assert_array_equal(obs[:-1, 4], r.log.brake[1:])
    assert r.log.brake.any()


TIMING = twin.PlantConfig(
    compute_delay=2, elbow_encoder_delay=3, tach_delay=1, overrun_probability=0.05
)
#: The scorecard's effects (twin.rig.disturbances), all on at once, with a link factor.
EFFECTS = twin.PlantConfig(
    torque_response=0.4, torque_noise_std=0.5, elbow_rate_noise_std=0.2,
    perturbation_torque=0.3, perturbation_rate=20.0, m2_scale=1.1,
)  # fmt: skip
FAULTS = ("tach_bias@0.05+0.1", "encoder_glitch:elbow=2@0.1", "motor_loss@0.2+0.03",
          "loop_overrun@0.25+0.02", "encoder_stuck:shoulder@0.12+0.05")  # fmt: skip


@pytest.mark.parametrize(
    ("cfg", "faults"),
    [
        (TIMING, ()),
        (twin.PlantConfig(), FAULTS),
        (TIMING, FAULTS),
        (twin.ideal_config(uncertainty=True, compute_delay=1), FAULTS),
        (EFFECTS, ()),
        (EFFECTS.replace(uncertainty=True), FAULTS),
    ],
    ids=["delays+overruns", "faults", "both", "paper-sim+both", "effects", "effects+faults"],
)
def test_env_with_delays_and_faults_is_bit_identical_to_simulate(cfg, faults):
    """Delays, overruns and faults live in the rig: the env and the simulation agree exactly."""
    states, obs, r, events = env_and_simulate(
        "tracking", cfg, lambda t: 3.0 * math.sin(5 * t), 0.3, faults=faults
    )
    true = np.column_stack([r.log.z, r.log.q, r.log.zd, r.log.qd])[1:]
    np.testing.assert_array_equal(states[:-1], true)
    meas = np.column_stack([r.log.z_meas, r.log.q_meas, r.log.zd_meas, r.log.qd_meas])[1:]
    np.testing.assert_array_equal(obs[:-1, :4], meas)
    if faults:
        assert np.all(r.log.u_applied[(r.log.t >= 0.2) & (r.log.t < 0.23)] == 0.0)  # motor_loss
        assert len(r.events_of("fault_start")) == len(faults)
    assert events == r.events  # the env's monitor saw the same events, faults included
    if cfg.overrun_probability or faults:
        assert r.missed_samples > 0


def test_env_brake_no_engage_is_bit_identical_to_simulate():
    faults = ("brake_no_engage@0.05+0.1",)
    states, obs, r, events = env_and_simulate(
        "position", twin.PlantConfig(), lambda t: 2.0, 0.3, brake_at=0.1, faults=faults
    )
    assert events == r.events
    true = np.column_stack([r.log.z, r.log.q, r.log.zd, r.log.qd])[1:]
    np.testing.assert_array_equal(states[:-1], true)
    np.testing.assert_array_equal(obs[:-1, 4], r.log.brake[1:])
    # commanded from 0.1 s on, lost until 0.15 s, then engaged after the 20 ms latency
    engaged = r.log.t[r.log.brake]
    assert engaged[0] == pytest.approx(0.17, abs=0.5 / RATE)


def test_env_events_include_faults():
    env = twin_env.load("tracking", time_limit=0.1, faults=["tach_dropout@0.02+0.03"])
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.array([1.0]))
    kinds = [(e.kind, round(e.t, 6)) for e in env.task.events if e.kind.startswith("fault")]
    assert kinds == [("fault_start", 0.02), ("fault_end", 0.05)]
    with pytest.raises(ValueError, match="unknown fault 'motorloss'"):
        twin_env.load("tracking", faults=["motorloss@1"])


def test_env_brake_slip_is_bit_identical_to_simulate():
    """Full torque square wave on the locked elbow: breakaways repeat periods in both."""
    from .conftest import square

    cfg = twin.PlantConfig()
    states, obs, r, _ = env_and_simulate(
        "position", cfg, square(229.58517, 0.1), 0.4, brake_at=0.05
    )
    true = np.column_stack([r.log.z, r.log.q, r.log.zd, r.log.qd])[1:]
    np.testing.assert_array_equal(states[:-1], true)
    np.testing.assert_array_equal(obs[:-1, 4], r.log.brake[1:])
    assert len(r.events_of("brake_slip")) > 2 and r.log.brake_slip.any()


def test_env_monitor_ends_a_diverged_episode():
    env = twin_env.load("tracking", config=twin.ideal_config(), time_limit=0.5)
    env.reset()
    ts = env.step(np.array([0.0]))
    env.physics.named.data.qvel["elbow"] = 5e3  # beyond the monitor's 1000 rad/s
    ts = env.step(np.array([0.0]))
    assert ts.last() and ts.discount == 0.0
    assert env.task.monitor.failures[0].reason == "simulation diverged"


def test_brake_is_part_of_the_position_action():
    cfg = twin.PlantConfig(brake_engage_latency=0.02)
    env = twin_env.load("position", time_limit=0.2, config=cfg)
    env.reset()
    engaged = []
    for _ in range(80):
        ts = env.step(np.array([3.0, 1.0]))
        engaged.append(ts.observation["brake"][0])
    first = engaged.index(1.0) + 1  # steps until the brake reports engaged
    assert first == round(0.02 * RATE)  # the 20 ms latency, in control periods
    assert all(engaged[first - 1 :])


def test_unknown_task():
    with pytest.raises(ValueError, match="unknown task 'walk'; known: tracking, step, position"):
        twin_env.load("walk")


class StepEnvTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return twin_env.load("step", time_limit=0.01)

    def make_action_sequence(self):
        for _ in range(70):
            yield np.array([0.5])


def test_step_task_is_the_step_scenario():
    """load("step"): the 60 deg elbow step as the reference, 3 s, the tracking's action."""
    env = twin_env.load("step")
    ts = env.reset()
    np.testing.assert_array_equal(ts.observation["reference"], [math.pi / 3, 0.0, 0.0])
    assert env.action_spec().shape == (1,)
    assert env.action_spec().name == "shoulder_torque"
    assert math.ceil(env._step_limit) == round(3.0 * RATE)  # the scenario's 3 s


def tolerance(err_deg: float) -> float:
    """docs/learning.md's reward of one joint: 1 within 0.5 deg, 0.1 ** (d / 5 deg) ** 2."""
    beyond = max(abs(err_deg) - 0.5, 0.0)
    return 0.1 ** ((beyond / 5.0) ** 2)


@pytest.mark.parametrize("task", ["tracking", "step", "position"])
@pytest.mark.parametrize("off_deg", [0.0, 0.3, -1.5, 4.0, 12.0])
def test_rewards_are_the_documented_ones(task: str, off_deg: float):
    """Each task's reward is docs/learning.md's: the tolerance of the elbow's error to its
    reference (tracking, step), the product of both joints' to their targets (position)."""
    env = twin_env.load(task)
    ts = env.reset()
    d = env.physics.named.data
    if task == "position":
        q_star, z_star = ts.observation["targets"]
        d.qpos["elbow"] = q_star + math.radians(off_deg)
        d.qpos["shoulder"] = z_star - math.radians(2 * off_deg)
        expected = tolerance(off_deg) * tolerance(2 * off_deg)
    else:
        d.qpos["elbow"] = ts.observation["reference"][0] + math.radians(off_deg)
        d.qpos["shoulder"] = 0.7  # no part of the reward
        expected = tolerance(off_deg)
    assert env.task.get_reward(env.physics) == pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_the_docs_give_each_tasks_reward():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "learning.md").read_text()
    section = text.split("## The dm_control environment", 1)[1].split("\n## ", 1)[0]
    for task in twin_env.TASKS:
        assert f"| `{task}` |" in section
    assert "0.1 ** (d / 5 deg) ** 2" in section


@pytest.mark.parametrize("arm_name", ["planar-3r", "planar-4r"])
def test_env_of_another_arm_is_bit_identical_to_the_engine(arm_name):
    """load(task, arm=...): the r motor torques, then one brake command per brake; the
    observations (encoders (n,), rates (n,), brakes (nb,)) equal the engine's log."""
    from twin.plant.arm import load_arm
    from twin.rig.layout import layout_of
    from twin.sim.engine import run_batch, variant_result

    arm = load_arm(arm_name)
    r, nb, n = arm.r, len(arm.brake_index), arm.n
    env = twin_env.load("position", time_limit=0.3, seed=4, arm=arm_name)
    assert env.action_spec().shape == (r + nb,)
    ts, obs = env.reset(), []
    for k in range(round(0.3 * RATE)):
        t = k / RATE
        torques = [3.0 * math.sin(5 * t + j) for j in range(r)]
        ts = env.step(np.array([*torques, *[float(t >= 0.1)] * nb]))
        o = ts.observation
        obs.append([*o["encoders"], *o["rates"], *o["brakes"]])
    assert ts.last()

    class Open:
        def reset(self):
            pass

        def __call__(self, o):
            return np.column_stack([3.0 * np.sin(5 * o.t + j) for j in range(r)])

        def brake_command(self, o):
            out = np.repeat((o.t >= 0.1)[:, None], nb, axis=1)
            return out[:, 0] if nb == 1 else out

    result = run_batch(controller=Open(), configs=[twin.PlantConfig()], duration=0.3,
                       initial_states=np.zeros((1, 2 * n)), brake_engaged=np.zeros(1, bool),
                       seeds=[4], arm=arm)  # fmt: skip
    log = variant_result(result, 0).log
    layout = layout_of(arm)
    meas = [f"{s}_meas" for s in arm.symbols] + [f"{s}d_meas" for s in arm.symbols]
    cols = [log.arrays[c] for c in meas] + [log.arrays[c] for c in layout.group("brake")]
    # the log holds each sample at the start of its period; the env reports it after
    np.testing.assert_array_equal(np.array(obs)[:-1], np.column_stack(cols)[1:])
    assert np.array(obs)[-1, -nb:].all()  # every brake engaged
