"""The scorecard's plant options: link factors, motor response, noises and torque pulses.

Each is off by default (the paper's runs are unchanged: tests/test_reproduce.py holds their
numbers) and acts as its docstring says, checked on the logs of real runs.
"""

import math

import numpy as np
import pytest

import twin
from twin.plant.mjcf import arm_params, build_model
from twin.rig.disturbances import TorquePulses, effect_generators
from twin.sim.log import CHANNELS


class Wave:
    """Open loop: a smooth torque [N m] that moves the arm without hitting a stop."""

    def reset(self):
        pass

    def __call__(self, obs):
        return 2.0 * np.sin(7.0 * obs.t)


def run(duration=0.5, **options):
    cfg = twin.ideal_config(**options)
    return twin.simulate(controller=Wave(), duration=duration, config=cfg, seed=3)


@pytest.mark.parametrize(
    ("option", "field"),
    [("m1_scale", "m1"), ("m2_scale", "m2"), ("I1_scale", "I1"), ("I2_scale", "I2"),
     ("lc1_scale", "lc1"), ("lc2_scale", "lc2")],
)  # fmt: skip
def test_link_factor_scales_exactly_its_parameter(option, field):
    nominal = arm_params(build_model(twin.PlantConfig()))
    scaled = arm_params(build_model(twin.PlantConfig(**{option: 1.2})))
    for name in ("m1", "m2", "m3", "I1", "I2", "l1", "lc1", "l2", "lc2"):
        want = getattr(nominal, name) * (1.2 if name == field else 1.0)
        assert getattr(scaled, name) == pytest.approx(want, rel=1e-12)  # float products only


def test_defaults_build_the_table1_model_bit_for_bit():
    a, b = build_model(twin.PlantConfig()), build_model(twin.PlantConfig(m1_scale=1.0))
    np.testing.assert_array_equal(a.body_mass, b.body_mass)
    np.testing.assert_array_equal(a.body_inertia, b.body_inertia)


def test_motor_response_follows_its_recursion():
    """Ideal plant (no D/A): applied_k = applied_k-1 + k (clip(cmd_k) - applied_k-1)."""
    k = 0.3
    log = run(torque_response=k).log
    applied, cmd = log.u_applied, log.u_cmd
    want = np.empty_like(applied)
    prev = 0.0
    for i, c in enumerate(cmd):
        prev = prev + k * (c - prev)
        want[i] = prev
    np.testing.assert_allclose(applied, want, rtol=0, atol=1e-12)  # the same float operations
    assert np.abs(applied - cmd).max() > 0.01  # and the lag is visible


def test_torque_noise_is_white_with_its_std():
    sigma = 0.8
    log = run(duration=2.0, torque_noise_std=sigma).log
    noise = log.u_applied - log.u_cmd
    n = noise.size  # 5800 samples: the std's standard error is sigma / sqrt(2 n) ~ 1 %
    assert np.std(noise) == pytest.approx(sigma, rel=0.05)
    assert abs(np.mean(noise)) < 4 * sigma / math.sqrt(n)
    assert abs(np.corrcoef(noise[:-1], noise[1:])[0, 1]) < 0.05  # white (4 sigma of 1/sqrt n)


def test_elbow_rate_noise_adds_to_the_estimate_only():
    sigma = 0.2
    quiet, noisy = run(duration=2.0).log, run(duration=2.0, elbow_rate_noise_std=sigma).log
    np.testing.assert_array_equal(quiet.zd_meas, noisy.zd_meas)  # the tachometer untouched
    diff = noisy.qd_meas - noisy.qd  # ideal sensors: the estimate is the truth plus noise
    assert np.std(diff) == pytest.approx(sigma, rel=0.05)  # 5800 samples, ~1 % standard error


def test_effects_draw_from_their_own_streams():
    """Torque noise, elbow-rate noise and pulses: three streams, none the tachometer's [seed]
    or the overruns' [seed, 1], so turning one on leaves the others' numbers alone."""
    firsts = [g.standard_normal(4) for g in effect_generators(3)]
    firsts += [np.random.default_rng(3).standard_normal(4)]
    firsts += [np.random.default_rng([3, 1]).standard_normal(4)]
    assert len({tuple(f) for f in firsts}) == 5
    pulsed = run(duration=1.0, perturbation_torque=0.2, perturbation_rate=10.0).log
    both = run(
        duration=1.0, perturbation_torque=0.2, perturbation_rate=10.0, elbow_rate_noise_std=0.1
    ).log
    np.testing.assert_array_equal(pulsed.q, both.q)  # open loop: the rate noise moves nothing


def pulse_table(config, seconds):
    pulses = TorquePulses([config], [effect_generators(5)])
    return np.array([pulses.torques(k)[:, 0].copy() for k in range(round(seconds * 2900))])


def test_pulses_have_their_peak_rate_and_width():
    cfg = twin.PlantConfig(perturbation_torque=0.5, perturbation_rate=2.0, perturbation_width=0.02)
    tau = pulse_table(cfg, 30.0)
    assert tau.shape == (87000, 2)
    for j in (0, 1):
        peaks = np.flatnonzero(
            (np.abs(tau[1:-1, j]) > np.abs(tau[:-2, j]))
            & (np.abs(tau[1:-1, j]) >= np.abs(tau[2:, j]))
            & (np.abs(tau[1:-1, j]) > 0.25)
        )
        # about 60 pulses in 30 s at 2 per s (Poisson: +-4 sigma = +-31); overlapping ones merge
        assert 30 <= peaks.size <= 90
        assert np.abs(tau[:, j]).max() <= 0.5 * 3  # at most a few pulses overlap
    # impulse of one pulse = A sqrt(2 pi) w; the mean |impulse| per second ~ rate times it
    impulse = np.abs(tau).sum(axis=0) / 2900 / 30
    assert np.all(impulse < 2.0 * 0.5 * math.sqrt(2 * math.pi) * 0.02 * 1.6)


def test_pulses_are_the_same_in_a_batch_as_alone():
    cfgs = [twin.PlantConfig(perturbation_torque=a) for a in (0.0, 0.4, 0.7)]
    pulses = TorquePulses(cfgs, [effect_generators(s) for s in (1, 2, 3)])
    batch = np.array([pulses.torques(k).copy() for k in range(6000)])
    alone = pulse_table(cfgs[1].replace(), 6000 / 2900)
    assert np.all(batch[:, :, 0] == 0.0)
    np.testing.assert_array_equal(batch[:, :, 1], pulse_table_seeded(cfgs[1], 2, 6000))
    assert alone.shape == (6000, 2)


def pulse_table_seeded(config, seed, samples):
    pulses = TorquePulses([config], [effect_generators(seed)])
    return np.array([pulses.torques(k)[:, 0].copy() for k in range(samples)])


def test_pulses_push_the_free_elbow():
    quiet = run(duration=1.0).log
    pushed = run(duration=1.0, perturbation_torque=0.5, perturbation_rate=5.0).log
    assert np.abs(pushed.q - quiet.q).max() > math.radians(1.0)


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [("torque_response", 0.0, "> 0"), ("torque_response", 2.5, "(0, 2]"),
     ("torque_noise_std", -1.0, ">= 0"), ("perturbation_width", 0.0, "> 0"),
     ("m2_scale", 0.0, "> 0")],
)  # fmt: skip
def test_bad_option_values_are_refused_in_one_line(option, value, words):
    with pytest.raises(ValueError, match=f"PlantConfig.{option}") as err:
        twin.PlantConfig(**{option: value})
    assert words in str(err.value) and "\n" not in str(err.value)


def test_no_new_log_channel():
    assert "tau_pulse" not in CHANNELS  # pulses are not logged (see docs/assumptions.md)
