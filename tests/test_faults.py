"""Scheduled faults: each one's signature in the log, inside its window and not outside.

Every test runs the same open-loop torque with and without the fault (same seed): before
the window both logs are equal bit for bit, inside it the fault's signature shows, and a
sensor fault leaves the trajectory itself untouched.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import twin
from twin.plant.arm import paper_arm
from twin.rig.faults import FAULTS, Fault, as_faults, first_sample, parse_fault

from .conftest import FnController

ENC = 2 * math.pi / 1000  # encoder resolution [rad]
TACH = 0.0005411  # tachometer A/D resolution [rad/s]


def torque(t: float) -> float:
    """Nonzero everywhere, slow enough to keep the tachometer inside its range."""
    return 1.5 + math.sin(10.0 * t)


def alternating(t: float) -> float:
    """1.5 N m +- 0.5 N m, the sign flipping every sample: every D/A update shows."""
    return 1.5 + 0.5 * (-1) ** round(t * 2900)


def pair(faults, duration=0.3, config=None, fn=torque, **kwargs):
    """(clean, faulted) runs of the same torque ``fn``, seed and plant."""
    kw = dict(duration=duration, config=config or twin.PlantConfig(), seed=3, **kwargs)
    clean = twin.simulate(controller=FnController(fn), **kw)
    hit = twin.simulate(controller=FnController(fn), faults=faults, **kw)
    return clean, hit


def window(log, start, end=math.inf):
    """Samples t_k in [start, end): the fault's window at sample resolution."""
    return (log.t >= start - 1e-12) & (log.t < end - 1e-12)


def same_trajectory(a, b):
    for ch in ("z", "q", "zd", "qd"):
        np.testing.assert_array_equal(getattr(a.log, ch), getattr(b.log, ch), err_msg=ch)


def test_motor_loss_zero_torque_from_its_start_on_and_not_before():
    clean, hit = pair(["motor_loss@0.1"])
    on = window(hit.log, 0.1)
    assert on.sum() == 580  # 0.1 .. 0.3 s at 2.9 kHz
    assert np.all(hit.log.u_applied[on] == 0.0)
    np.testing.assert_array_equal(hit.log.u_applied[~on], clean.log.u_applied[~on])
    assert np.all(clean.log.u_applied[on] != 0.0)
    np.testing.assert_array_equal(hit.log.u_cmd, clean.log.u_cmd)  # the controller still asks
    np.testing.assert_array_equal(hit.log.z[: 290 + 1], clean.log.z[: 290 + 1])
    assert hit.events_of("fault_start") == [twin.Event(0.1, "fault_start", "motor_loss@0.1")]
    assert not hit.events_of("fault_end")  # no DURATION: to the end


def test_dac_stuck_holds_the_first_value_of_its_window_then_converts_again():
    clean, hit = pair(["dac_stuck@0.1+0.05"])
    on = window(hit.log, 0.1, 0.15)
    k0 = int(np.flatnonzero(on)[0])
    assert np.all(hit.log.u_applied[on] == clean.log.u_applied[k0])
    assert np.ptp(clean.log.u_applied[on]) > 0.1  # the command moved meanwhile
    np.testing.assert_array_equal(hit.log.u_applied[~on], clean.log.u_applied[~on])


@pytest.mark.parametrize(("joint", "channel"), [("shoulder", "z_meas"), ("elbow", "q_meas")])
def test_encoder_stuck_freezes_the_reading_in_its_window(joint, channel):
    clean, hit = pair([f"encoder_stuck:{joint}@0.1+0.1"])
    on = window(hit.log, 0.1, 0.2)
    a, b = getattr(clean.log, channel), getattr(hit.log, channel)
    assert np.all(b[on] == a[on][0])
    assert np.ptp(a[on]) > 0  # the true reading moved in the window
    np.testing.assert_array_equal(a[~on], b[~on])
    same_trajectory(clean, hit)  # a sensor fault, open-loop torque: the arm moves the same
    other = "q_meas" if channel == "z_meas" else "z_meas"
    np.testing.assert_array_equal(getattr(clean.log, other), getattr(hit.log, other))
    if joint == "elbow":  # the rate estimate is differentiated from the stuck encoder
        before = hit.log.t < 0.1 - 1e-12
        np.testing.assert_array_equal(hit.log.qd_meas[before], clean.log.qd_meas[before])
        assert abs(hit.log.qd_meas[on][-1]) < abs(clean.log.qd_meas[on][-1])


@pytest.mark.parametrize(("joint", "channel"), [("shoulder", "z_meas"), ("elbow", "q_meas")])
def test_encoder_glitch_reads_counts_low_in_its_window(joint, channel):
    clean, hit = pair([f"encoder_glitch:{joint}=3@0.1+0.1"])
    on = window(hit.log, 0.1, 0.2)
    a, b = getattr(clean.log, channel), getattr(hit.log, channel)
    np.testing.assert_array_equal(b[on], a[on] - 3 * ENC)  # 3 lost counts, exactly
    np.testing.assert_array_equal(b[~on], a[~on])
    same_trajectory(clean, hit)


def test_encoder_glitch_default_is_one_count_to_the_end():
    clean, hit = pair(["encoder_glitch:elbow@0.1"])
    on = window(hit.log, 0.1)
    np.testing.assert_array_equal(hit.log.q_meas[on], clean.log.q_meas[on] - ENC)


def test_tach_dropout_reads_zero_inside_its_window_and_not_outside():
    clean, hit = pair(["tach_dropout@0.1+0.05"])
    on = window(hit.log, 0.1, 0.15)
    assert np.all(hit.log.zd_meas[on] == 0.0)
    assert np.all(clean.log.zd_meas[on] != 0.0)
    np.testing.assert_array_equal(hit.log.zd_meas[~on], clean.log.zd_meas[~on])  # same noise
    same_trajectory(clean, hit)


@pytest.mark.parametrize(
    ("spec", "bias"), [("tach_bias@0.1+0.05", 0.05), ("tach_bias=-0.2@0.1+0.05", -0.2)]
)
def test_tach_bias_shifts_the_reading_inside_its_window(spec, bias):
    clean, hit = pair([spec])
    on = window(hit.log, 0.1, 0.15)
    diff = hit.log.zd_meas[on] - clean.log.zd_meas[on]
    # the bias is added before the A/D: both readings round to whole counts separately, so
    # their difference is the bias rounded up or down to whole counts (< one count off)
    assert np.all(np.abs(diff - bias) < TACH)
    assert abs(diff.mean() - bias) < TACH / 2
    np.testing.assert_array_equal(hit.log.zd_meas[~on], clean.log.zd_meas[~on])


def test_brake_no_engage_loses_engage_commands_in_its_window_only():
    schedule = [(0.1, True), (0.2, False), (0.25, True)]
    clean, hit = pair(["brake_no_engage@0.05+0.1"], brake_schedule=schedule)
    t = hit.log.t
    # clean: engaged 0.12 .. 0.21 s and from 0.27 s (20 ms engage, 10 ms release latency)
    assert clean.log.brake[window(clean.log, 0.12, 0.21)].all()
    assert not clean.log.brake[window(clean.log, 0.0, 0.12)].any()
    # faulted: the 0.1 s engage is lost; the 0.25 s one (after the window) works
    assert not hit.log.brake[t < 0.27 - 1e-12].any()
    assert hit.log.brake[window(hit.log, 0.27)].all()
    assert [e.t for e in hit.events_of("brake_engage")] == [pytest.approx(0.27)]


def test_brake_no_engage_loses_a_pending_engage_and_keeps_an_engaged_brake():
    # engage commanded at 0.04 s, due at 0.06 s inside the window: lost
    _, hit = pair(["brake_no_engage@0.05+0.1"], brake_schedule=[(0.04, True)])
    assert not hit.log.brake.any()
    # an engaged brake is not released by the fault
    _, held = pair(["brake_no_engage@0.05"], brake_engaged=True)
    assert held.log.brake.all()


def test_brake_slip_lowers_the_holding_torque_in_its_window_only():
    """Elbow locked, +-100 N m at the shoulder: the lock needs about 9 N m (rating 16 N m).
    With the rating at 0.25 x (4 N m) the brake slips against 0.75 x 4 = 3 N m."""

    def square(t):
        return 100.0 * float(np.sign(np.cos(2.0 * np.pi * t / 0.1)))

    clean, hit = pair(["brake_slip@0.1+0.1"], fn=square, brake_engaged=True)
    on = window(hit.log, 0.1, 0.2)
    before = hit.log.t < 0.1 - 1e-12
    assert not clean.log.brake_slip.any() and np.abs(clean.log.brake_torque).max() > 8.0
    np.testing.assert_array_equal(hit.log.q[before], clean.log.q[before])
    assert hit.log.brake_slip[on].any()
    # the channel never exceeds the reduced rating inside the window (0.25 x 16 N m)
    assert np.abs(hit.log.brake_torque[on]).max() <= 0.25 * 16.0 + 1e-9
    late = window(hit.log, 0.25)  # the rating is back: no slip once re-locked
    assert not hit.log.brake_slip[late].any()
    assert np.abs(hit.log.brake_torque[late]).max() > 4.0
    kinds = [e.kind for e in hit.events]
    assert kinds.count("fault_start") == 1 and "brake_slip" in kinds


def test_loop_overrun_holds_the_previous_command_on_every_other_sample():
    clean, hit = pair(["loop_overrun@0.1+0.05"], fn=alternating)
    on = window(hit.log, 0.1, 0.15)
    ks = np.flatnonzero(on)
    missed, done = ks[::2], ks[1::2]  # k0, k0 + 2, ... are missed
    np.testing.assert_array_equal(hit.log.u_applied[missed], hit.log.u_applied[missed - 1])
    np.testing.assert_array_equal(hit.log.u_applied[done], clean.log.u_applied[done])
    assert np.all(clean.log.u_applied[missed] != clean.log.u_applied[missed - 1])
    np.testing.assert_array_equal(hit.log.u_applied[~on], clean.log.u_applied[~on])
    assert hit.missed_samples == len(missed) == 73


def test_every_fault_has_a_signature_test():
    names = {n for n in globals() if n.startswith("test_")}
    for fault in FAULTS:
        assert any(fault in n for n in names), fault


def test_faults_in_ideal_sensors_act_on_the_true_state():
    cfg = twin.ideal_config()
    clean, hit = pair(["encoder_stuck:elbow@0.1+0.1", "tach_dropout@0.1+0.1"], config=cfg)
    on = window(hit.log, 0.1, 0.2)
    assert np.all(hit.log.q_meas[on] == clean.log.q[on][0])
    assert np.all(hit.log.zd_meas[on] == 0.0)
    np.testing.assert_array_equal(hit.log.qd_meas, clean.log.qd)  # ideal: the true rate


def test_mixed_batch_with_faults_equals_single_runs():
    from twin.sim.engine import run_batch, variant_result

    configs = [twin.PlantConfig(), twin.ideal_config(), twin.PlantConfig(compute_delay=2)]
    faults = [
        as_faults(["encoder_glitch:elbow=2@0.05", "motor_loss@0.1+0.02"]),
        as_faults(["encoder_stuck:elbow@0.02+0.05", "tach_bias@0.03"]),
        (),
    ]

    class Open:
        def reset(self):
            pass

        def __call__(self, obs):
            return 1.5 + np.sin(10.0 * obs.t)

    batch = run_batch(
        controller=Open(),
        configs=configs,
        duration=0.2,
        initial_states=np.zeros((3, 4)),
        brake_engaged=np.zeros(3, bool),
        seeds=[0, 1, 2],
        faults=faults,
    )
    for i, cfg in enumerate(configs):
        alone = twin.simulate(
            controller=FnController(torque), duration=0.2, config=cfg, seed=i, faults=faults[i]
        )
        mine = variant_result(batch, i)
        for key, value in alone.log.as_dict().items():
            np.testing.assert_array_equal(mine.log.as_dict()[key], value, err_msg=f"{i} {key}")
        assert mine.events == alone.events


def test_windows_are_at_sample_resolution():
    rate = 2900.0
    assert first_sample(0.1, rate) == 290  # 0.1 * 2900 = 290.00000000000006
    assert first_sample(0.0, rate) == 0
    assert first_sample(1 / rate + 1e-9, rate) == 2  # between samples: the next one
    clean, one = pair(["tach_dropout@0.1+0.0001"])  # 0.1 s .. 0.1001 s holds sample 290 only
    assert one.log.zd_meas[290] == 0.0 != clean.log.zd_meas[290]
    others = np.arange(one.log.length) != 290
    np.testing.assert_array_equal(one.log.zd_meas[others], clean.log.zd_meas[others])
    _, empty = pair(["tach_dropout@0.1001+0.0001"])  # between samples 290 and 291: none
    np.testing.assert_array_equal(empty.log.zd_meas, clean.log.zd_meas)
    assert [(e.kind, e.t) for e in empty.events if e.kind.startswith("fault")] == [
        ("fault_start", 291 / rate),
        ("fault_end", 291 / rate),
    ]


def test_parse_and_text_round_trip():
    f = parse_fault("encoder_glitch:elbow=3@1.5+0.25")
    assert f == Fault("encoder_glitch", 1.5, 0.25, "elbow", 3.0)
    assert str(f) == "encoder_glitch:elbow=3@1.5+0.25"
    assert parse_fault(str(f)) == f
    assert parse_fault("motor_loss@1e+0").start == 1.0  # an exponent's '+' is not a duration
    assert parse_fault("tach_bias@2").amount == 0.05


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("motorloss@1", "unknown fault 'motorloss'"),
        ("motor_loss", "expected NAME[:JOINT][=VALUE]@START[+DURATION]"),
        ("motor_loss@abc", "expected NAME"),
        ("motor_loss@-1", "START must be a finite time >= 0 s"),
        ("motor_loss@1+0", "DURATION must be a finite time > 0 s"),
        ("encoder_stuck@1", "needs a joint: encoder_stuck:shoulder or encoder_stuck:elbow"),
        ("encoder_stuck:wrist@1", "needs a joint"),
        ("motor_loss:elbow@1", "needs a joint: motor_loss:shoulder, got 'elbow'"),
        ("brake_slip:shoulder@1", "needs a joint: brake_slip:elbow, got 'shoulder'"),
        ("loop_overrun:shoulder@1", "takes no joint"),
        ("motor_loss=2@1", "takes no =VALUE"),
        ("encoder_glitch:elbow=1.5@1", "whole number of counts"),
    ],
)
def test_bad_faults_are_named_in_one_line(text, needle):
    """Read as a fault of the paper's arm (a joint's name is checked against the arm's)."""
    with pytest.raises(ValueError, match=None) as info:
        as_faults([text], arm=paper_arm())
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_overlapping_faults_of_one_slot_are_refused():
    with pytest.raises(ValueError, match="overlap"):
        as_faults(["tach_bias@1+1", "tach_bias=0.1@1.5"])
    assert len(as_faults(["tach_bias@1+0.5", "tach_bias@1.5"])) == 2  # adjacent is fine
    assert len(as_faults(["encoder_stuck:elbow@1", "encoder_stuck:shoulder@1"])) == 2
    with pytest.raises(ValueError, match="a fault is a text"):
        twin.simulate(controller=FnController(torque), duration=0.1, faults=[3.0])
