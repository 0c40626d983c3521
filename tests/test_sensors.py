"""Encoders, tachometer A/D, passive-velocity filter, D/A: resolution, range, lag, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

import twin
from twin.rig.actuator import CommandPath
from twin.rig.sensors import Sensors, filter_lag

from .conftest import FnController

RES = 2 * np.pi / 1000


def feed(sensors: Sensors, z, q, zd, qd):
    n = len(z)
    out = np.zeros((4, n))
    true, meas = np.zeros((4, 1)), np.zeros((4, 1))
    sat = np.zeros(n, dtype=bool)
    for k in range(n):
        true[:, 0] = z[k], q[k], zd[k], qd[k]
        sat[k] = sensors.read(k, true, meas)[0]
        out[:, k] = meas[:, 0]
    return out, sat


def test_encoder_step_is_2pi_over_1000():
    s = Sensors([twin.PlantConfig(tach_noise_std=0.0)], [np.random.default_rng(0)])
    x = np.linspace(-1.0, 1.0, 20001)
    out, _ = feed(s, x, x, np.zeros_like(x), np.zeros_like(x))
    steps = np.unique(np.round(np.diff(out[0]), 15))
    np.testing.assert_allclose(steps[steps > 0], [RES], rtol=1e-12)
    assert np.all(out[0] <= x) and np.all(x - out[0] < RES)  # floor: whole counts


def test_sample_count_and_period_exact():
    r = twin.simulate(controller=FnController(lambda t: 0.0), duration=10.0)
    t = r.log.t
    assert len(t) == 29000
    np.testing.assert_array_equal(t, np.arange(29000) / 2900.0)  # no accumulated drift


def test_tachometer_resolution_range_and_saturation_count():
    cfg = twin.PlantConfig(tach_noise_std=0.0)
    s = Sensors([cfg.replace(tach_noise_std=0.0)], [np.random.default_rng(0)])
    zd = np.linspace(-2.0, 2.0, 4001)
    out, sat = feed(s, np.zeros_like(zd), np.zeros_like(zd), zd, np.zeros_like(zd))
    top, bottom = 2047 * 0.0005411, -2048 * 0.0005411  # 12-bit A/D: +1.1076 / -1.1082 rad/s
    assert out[2].max() == pytest.approx(top) and out[2].min() == pytest.approx(bottom)
    inside = (zd < top + 0.0005411 / 2) & (zd > bottom - 0.0005411 / 2)
    assert np.abs(out[2][inside] - zd[inside]).max() <= 0.0005411 / 2 + 1e-15
    assert sat.sum() == (~inside).sum() == s.tach_saturated[0]


def test_dac_quantizes_and_counts_saturation():
    full = 229.58517  # 64 x 508 oz-in: +-5 V on the 12-bit D/A
    path = CommandPath([twin.PlantConfig()], full)
    lsb = full / 2048
    assert path.resolution == pytest.approx(0.112102, rel=1e-5)
    out = np.zeros((1, 1))  # (r, B): one motor, one variant
    commands = np.linspace(-300.0, 300.0, 6001)
    for u in commands:
        path.apply(np.array([[u]]), out)
        if -2048 * lsb <= u <= 2047 * lsb:
            assert abs(out[0, 0] - u) <= lsb / 2 + 1e-12
        else:
            assert out[0, 0] in (-2048 * lsb, 2047 * lsb)
    codes = np.rint(commands / lsb)
    assert path.saturated[0] == np.sum((codes > 2047) | (codes < -2048))


def test_saturations_counted_in_the_loop():
    r = twin.simulate(
        controller=FnController(lambda t: 300.0 if t < 0.05 else 0.0),
        duration=0.2,
        brake_engaged=True,
        initial_state=(-2.0, 0.0, 0.0, 0.0),
    )
    assert r.dac_saturated == int(np.ceil(0.05 * 2900)) == r.log.dac_saturated.sum()
    assert r.tach_saturated == r.log.tach_saturated.sum() > 0  # 270 rad/s^2 exceeds 1.1 rad/s fast
    assert r.events_of("dac_saturation") and r.events_of("tach_saturation")


@pytest.mark.parametrize("cutoff", [25.0, 50.0])
def test_velocity_filter_lag_and_noise(cutoff):
    """A 1 Hz, 0.5 rad sine on the elbow: the estimate is the true rate delayed by the lag."""
    cfg = twin.PlantConfig(velocity_filter_hz=cutoff)
    s = Sensors([cfg.replace(tach_noise_std=0.0)], [np.random.default_rng(0)])
    fs, w, a = 2900.0, 2 * np.pi * 1.0, 0.5
    t = np.arange(int(3 * fs)) / fs
    q = a * np.sin(w * t)
    s.reset(np.array([[0.0], [q[0]]]), np.array([[0.0], [a * w]]))  # (n, B): the elbow's
    out, _ = feed(s, np.zeros_like(t), q, np.zeros_like(t), np.zeros_like(t))
    est = out[3][int(fs) :]  # after the start-up second
    tt = t[int(fs) :]
    # least-squares phase of the estimate at w -> delay
    c, d = est @ np.cos(w * tt), est @ np.sin(w * tt)
    delay = np.arctan2(d, c) / w  # est ~ a w cos(w (t - delay))
    lag = filter_lag(cutoff, fs)
    # within 5 % of sqrt(2)/wc + T/2: that formula is the DC group delay; at 1 Hz << fc the
    # Butterworth's delay differs from it by (w/wc)^2 terms, < 0.5 %.
    assert delay == pytest.approx(lag, rel=0.05)
    residual = est - a * w * np.cos(w * (tt - lag))
    # noise: one count (6.3 mrad) differentiated at 2.9 kHz is 18 rad/s; the low-pass keeps
    # a band of width ~fc of that derivative's spectrum, so rms noise grows as fc^1.5.
    # Measured 0.037 rad/s at 25 Hz and 0.12 at 50 Hz; bound: twice the 25 Hz value, scaled.
    assert math.sqrt(np.mean(residual**2)) < 2 * 0.037 * (cutoff / 25.0) ** 1.5


def test_ideal_switch_gives_true_states_and_exact_torque():
    cfg = twin.ideal_config()
    r = twin.simulate(
        controller=FnController(lambda t: 1.234567 * np.sin(5 * t)), duration=0.5, config=cfg
    )
    L = r.log
    for true, meas in [("z", "z_meas"), ("q", "q_meas"), ("zd", "zd_meas"), ("qd", "qd_meas")]:
        np.testing.assert_array_equal(getattr(L, true), getattr(L, meas))
    np.testing.assert_array_equal(L.u_cmd, L.u_applied)
    model = twin.build_model(cfg)
    assert model.dof_damping.max() == 0 and model.dof_frictionloss.max() == 0


def test_realistic_readings_are_quantized():
    r = twin.simulate(controller=FnController(lambda t: 2.0 * np.sin(3 * t)), duration=0.5)
    L = r.log
    counts = L.q_meas / RES
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    codes = L.u_applied / (229.58517 / 2048)
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
