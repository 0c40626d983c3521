"""Loop timing: computation delay, sensor delays and overruns, each exactly as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

import twin

from .conftest import FnController


def torque(t: float) -> float:
    return 1.5 + math.sin(10.0 * t)


def alternating(t: float) -> float:
    """The sign flips every sample: every D/A update shows in the applied torque."""
    return 1.5 + 0.5 * (-1) ** round(t * 2900)


def run(config, fn=torque, duration=0.3, seed=3):
    return twin.simulate(controller=FnController(fn), duration=duration, config=config, seed=seed)


@pytest.mark.parametrize("d", [1, 3, 29])
def test_compute_delay_applies_the_command_of_sample_k_at_k_plus_d(d):
    clean, late = run(twin.PlantConfig()), run(twin.PlantConfig(compute_delay=d))
    np.testing.assert_array_equal(late.log.u_cmd, clean.log.u_cmd)  # open loop: same commands
    np.testing.assert_array_equal(late.log.u_applied[d:], clean.log.u_applied[:-d])
    assert np.all(late.log.u_applied[:d] == 0.0)  # nothing has arrived yet: the D/A gives 0


def test_compute_delay_in_the_ideal_configuration():
    late = run(twin.ideal_config(compute_delay=2))
    np.testing.assert_array_equal(late.log.u_applied[2:], late.log.u_cmd[:-2])  # exact torque


def test_sensor_delays_shift_each_reading_by_its_samples():
    cfg = twin.PlantConfig(shoulder_encoder_delay=2, elbow_encoder_delay=5, tach_delay=1)
    clean, late = run(twin.PlantConfig()), run(cfg)
    for ch in ("z", "q", "zd", "qd", "u_applied"):  # the readings do not act on an open loop
        np.testing.assert_array_equal(getattr(late.log, ch), getattr(clean.log, ch), err_msg=ch)
    for ch, d in (("z_meas", 2), ("q_meas", 5), ("qd_meas", 5), ("zd_meas", 1)):
        a, b = getattr(clean.log, ch), getattr(late.log, ch)
        np.testing.assert_array_equal(b[d:], a[:-d], err_msg=ch)  # same noise numbers, later
        assert np.all(b[:d] == a[0]), ch  # before the first reading arrives: sample 0's


def test_sensor_delay_in_the_ideal_configuration():
    late = run(twin.ideal_config(tach_delay=4))
    np.testing.assert_array_equal(late.log.zd_meas[4:], late.log.zd[:-4])


def test_delay_and_controller_in_closed_loop_are_deterministic():
    from twin.controllers.passive import SlidingMode
    from twin.controllers.references import CosineTracking
    from twin.sim.goal import Goal

    def go():
        return twin.simulate(
            controller=SlidingMode(),
            duration=0.3,
            config=twin.PlantConfig(compute_delay=3, elbow_encoder_delay=2),
            goal=Goal(CosineTracking()),
        )

    a, b = go(), go()
    for key, value in a.log.as_dict().items():
        np.testing.assert_array_equal(value, b.log.as_dict()[key], err_msg=key)


def test_overruns_hold_the_previous_command_at_the_drawn_samples():
    p, seed = 0.2, 3
    clean = run(twin.PlantConfig(), fn=alternating, seed=seed)
    hit = run(twin.PlantConfig(overrun_probability=p), fn=alternating, seed=seed)
    n = hit.log.length
    # the overruns' own generator, one simulated second (2900 draws) at a time
    missed = (np.random.default_rng([seed, 1]).random(2900) < p)[:n]
    ks = np.flatnonzero(missed)
    ks = ks[ks > 0]
    held = np.array([hit.log.u_applied[k - 1] for k in ks])
    np.testing.assert_array_equal(hit.log.u_applied[ks], held)
    np.testing.assert_array_equal(hit.log.u_applied[~missed], clean.log.u_applied[~missed])
    assert hit.missed_samples == missed.sum()


def test_overruns_do_not_change_the_tachometer_noise():
    """Zero torque: a held command changes nothing, so every reading equals the p = 0 run."""
    clean = run(twin.PlantConfig(), fn=lambda t: 0.0)
    hit = run(twin.PlantConfig(overrun_probability=0.5), fn=lambda t: 0.0)
    assert hit.missed_samples > 300  # about 435 of 870
    for key, value in clean.log.as_dict().items():
        np.testing.assert_array_equal(hit.log.as_dict()[key], value, err_msg=key)


def test_overruns_are_deterministic_in_the_seed():
    a = run(twin.PlantConfig(overrun_probability=0.1), fn=alternating, seed=4)
    b = run(twin.PlantConfig(overrun_probability=0.1), fn=alternating, seed=4)
    c = run(twin.PlantConfig(overrun_probability=0.1), fn=alternating, seed=5)
    np.testing.assert_array_equal(a.log.u_applied, b.log.u_applied)
    assert not np.array_equal(a.log.u_applied, c.log.u_applied)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (dict(compute_delay=-1), "compute_delay must be a whole number of samples in [0, 1000]"),
        (dict(tach_delay=1.5), "tach_delay"),
        (dict(elbow_encoder_delay=True), "elbow_encoder_delay"),
        (dict(shoulder_encoder_delay=1001), "shoulder_encoder_delay"),
        (dict(overrun_probability=1.5), "overrun_probability must be in [0, 1]"),
        (dict(overrun_probability=-0.1), "overrun_probability"),
    ],
)
def test_bad_timing_config_names_the_field(kwargs, needle):
    with pytest.raises(ValueError) as info:
        twin.PlantConfig(**kwargs)
    assert needle in str(info.value)


def test_defaults_are_todays_loop():
    cfg = twin.PlantConfig()
    assert (cfg.compute_delay, cfg.shoulder_encoder_delay, cfg.elbow_encoder_delay) == (0, 0, 0)
    assert (cfg.tach_delay, cfg.overrun_probability) == (0, 0.0)
