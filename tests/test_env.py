"""The dm_control environments pass dm_env's interface tests and behave like the twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import twin
from twin.sim import env as twin_env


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
    assert env.control_timestep() == pytest.approx(1 / 2900)


def test_action_spec_is_the_motor_rating_and_named_access():
    env = twin_env.load("position")
    spec = env.action_spec()
    assert spec.shape == (2,)
    assert spec.maximum[0] == pytest.approx(64 * 508 * 7.0615518e-3, rel=1e-7)
    assert (spec.minimum[1], spec.maximum[1]) == (0.0, 1.0)
    env.reset()
    assert env.physics.named.data.qpos["elbow"][0] == 0.0


def test_env_matches_simulate_for_the_same_torques():
    """Same plant, same D/A, same sensors: the env's trajectory equals twin.simulate's."""
    cfg = twin.PlantConfig(tach_noise_std=0.0)
    env = twin_env.load("tracking", config=cfg, time_limit=0.2)
    ts = env.reset()
    qs = []
    k = 0
    while not ts.last():
        ts = env.step(np.array([2.0 * math.sin(5 * k / 2900)]))
        qs.append(env.physics.named.data.qpos["elbow"][0])
        k += 1

    class Sine:
        out = np.zeros(1)

        def reset(self):
            pass

        def __call__(self, obs):
            self.out[0] = 2.0 * math.sin(5 * obs.t[0])
            return self.out

    r = twin.simulate(controller=Sine(), duration=0.2, config=cfg)
    # the log holds the state at the start of each period; the env reports it at the end
    np.testing.assert_allclose(qs[:-1], r.log.q[1:], atol=1e-12)


def test_brake_is_part_of_the_position_action():
    cfg = twin.PlantConfig(brake_engage_latency=0.02)
    env = twin_env.load("position", time_limit=0.2, config=cfg)
    env.reset()
    engaged = []
    for _ in range(80):
        ts = env.step(np.array([3.0, 1.0]))
        engaged.append(ts.observation["brake"][0])
    first = engaged.index(1.0) + 1  # steps until the brake reports engaged
    assert first == round(0.02 * 2900)  # the 20 ms latency, in control periods
    assert all(engaged[first - 1 :])


def test_unknown_task():
    with pytest.raises(ValueError, match="unknown task 'walk'; known: tracking, position"):
        twin_env.load("walk")
