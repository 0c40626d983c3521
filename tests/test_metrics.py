"""Metrics on hand-made signals, where the answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.scenarios import metrics


def test_rms_and_max_of_a_sine():
    t = np.linspace(0, 1, 10001)[:-1]
    x = 3.0 * np.sin(2 * np.pi * 5 * t)
    assert metrics.rms(x) == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    assert metrics.max_abs(x) == pytest.approx(3.0, rel=1e-6)
    assert metrics.rms([]) == 0.0 and metrics.max_abs([]) == 0.0


def test_reach_time_enter_and_stay():
    t = np.arange(10) * 0.1
    s = np.array([5, 4, 3, 2, 1, 0.5, 0, -1, -1.5, -2.0])
    assert metrics.reach_time(t, s, 2.0) == (pytest.approx(0.3), True)
    s2 = s.copy()
    s2[8] = -2.5  # leaves the layer once
    assert metrics.reach_time(t, s2, 2.0) == (pytest.approx(0.3), False)
    assert metrics.reach_time(t, s + 10, 2.0) == (None, False)


def test_reach_time_bound():
    assert metrics.reach_time_bound(-10.0, 2.0, 40.0) == pytest.approx(0.2)
    assert metrics.reach_time_bound(1.0, 2.0, 40.0) == 0.0


def test_settle_time():
    t = np.arange(6) * 1.0
    assert metrics.settle_time(t, [3, 2, 0.5, 2, 0.1, 0.0], 1.0) == 4.0
    assert metrics.settle_time(t, [0, 0, 0, 0, 0, 0], 1.0) == 0.0
    assert metrics.settle_time(t, [0, 0, 0, 0, 0, 5], 1.0) is None


def test_error_change_and_reduction():
    a = np.array([1.0, 2.0, 3.0])
    assert metrics.error_change(a + 0.5, a) == pytest.approx(0.5)
    assert metrics.reduction(0.5, 1.0) == pytest.approx(50.0)
    assert metrics.reduction(1.5, 1.0) == pytest.approx(-50.0)
    assert math.isnan(metrics.reduction(1.0, 0.0))


class FakeLog:
    def __init__(self, **arrays):
        self.arrays = arrays
        self.length = len(arrays["t"])
        for k, v in arrays.items():
            setattr(self, k, v)


def test_tracking_metrics_block():
    t = np.arange(4) * 0.5
    log = FakeLog(
        t=t,
        q=np.radians([0.0, 1.0, -2.0, 0.5]),
        q_ref=np.zeros(4),
        u_applied=np.array([1.0, -1.0, 1.0, -1.0]),
        z=np.radians([-10.0, 0, 5, 20]),
        s=np.array([3.0, 1.0, 0.5, 0.0]),
        dac_saturated=np.zeros(4, bool),
        tach_saturated=np.array([0, 1, 1, 0], bool),
    )
    assert metrics.tracking_metrics(log)["reach_time_s"] is None  # no phi: not a layer law
    log = FakeLog(**log.arrays, phi=np.full(4, 2.0))  # a boundary-layer law logs its Phi
    m = metrics.tracking_metrics(log)
    assert m["max_error_deg"] == pytest.approx(2.0)
    assert m["final_error_deg"] == pytest.approx(0.5)
    assert m["rms_torque_nm"] == pytest.approx(1.0)
    assert m["shoulder_range_deg"] == [pytest.approx(-10.0), pytest.approx(20.0)]
    assert m["reach_time_s"] == pytest.approx(0.5) and m["stays_in_layer"]
    assert m["tach_saturated_samples"] == 2
    no_ref = FakeLog(**{**log.arrays, "q_ref": np.full(4, np.nan)})
    m = metrics.tracking_metrics(no_ref)  # an open-loop run: no error metrics, never NaN
    assert m["rms_error_deg"] is None and m["max_error_deg"] is None
    assert m["rms_torque_nm"] == pytest.approx(1.0)


def test_catch_metrics():
    """Engage at sample 1 slipping, hold from sample 4 on: times and angles from the log."""
    t = np.arange(7) * 0.01
    kw = dict(
        t=t,
        q=np.radians([0.0, 1.0, 2.5, 3.5, 4.0, 4.0, 4.01]),
        qd=np.array([2.0, 2.0, 1.5, 1.0, 0.0, 0.0, 0.0]),
        brake=np.array([0, 1, 1, 1, 1, 1, 1], bool),
        brake_slip=np.array([0, 1, 1, 1, 0, 0, 0], bool),
        brake_torque=np.array([0.0, -12.0, -12.0, -12.0, 3.0, 0.5, 0.1]),
    )
    m = metrics.catch_metrics(FakeLog(**kw))
    assert m["engage_rate_rad_s"] == 2.0
    assert m["stop_time_s"] == pytest.approx(0.03)  # t[4] - t[1]
    assert m["slip_angle_deg"] == pytest.approx(3.0)  # q[4] - q[1]
    assert m["peak_brake_torque_nm"] == 12.0
    assert m["holds"] and m["hold_drift_deg"] == pytest.approx(0.01)
    slips_again = FakeLog(**{**kw, "brake_slip": np.array([0, 1, 1, 1, 0, 1, 0], bool)})
    assert not metrics.catch_metrics(slips_again)["holds"]
    never = FakeLog(**{**kw, "brake": np.zeros(7, bool), "brake_slip": np.zeros(7, bool)})
    m = metrics.catch_metrics(never)
    assert m["stop_time_s"] is None and m["engage_rate_rad_s"] is None and not m["holds"]
