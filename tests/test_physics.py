"""Conservation, brake lock, and the Sec IV uncertainty realized in MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import twin
from twin.controllers.base import NoControl
from twin.plant import dynamics as dyn
from twin.rig.uncertainty import uncertain_reduced, uncertainty_torque

from .conftest import FnController, square


@pytest.mark.parametrize("state", [(0.0, 0.5, 1.5, -4.0), (1.0, -2.0, -3.0, 6.0)])
def test_energy_and_momentum_conserved(state):
    """Zero torque, friction off, sweep limit off: T and H11 z' + H12 q' are invariants."""
    cfg = twin.ideal_config()
    model = twin.build_model(cfg, joint_limits=False)
    r = twin.simulate(
        controller=NoControl(), duration=5.0, config=cfg, model=model, initial_state=state
    )
    p = twin.arm_params(model)
    L = r.log
    energy = dyn.kinetic_energy(p, L.q, L.zd, L.qd)
    momentum = dyn.shoulder_momentum(p, L.q, L.zd, L.qd)
    # Bound 1e-6 relative over 5 s: a drift that small is invisible next to the rig's
    # friction (0.1 N m s/rad dissipates ~1e-2 of the energy per second); RK4 at 4
    # substeps gives ~1e-14 (Euler: ~1e-4, which this bound would catch).
    assert np.abs(energy - energy[0]).max() / energy[0] <= 1e-6
    assert np.abs(momentum - momentum[0]).max() / abs(momentum[0]) <= 1e-6


@pytest.mark.parametrize(
    ("amp", "bound"),
    [
        (25.0, 1e-4),  # issue: <= 1e-4 rad at 25 N m
        (229.58517, 2 * np.pi / 1000),  # issue: below one encoder count at full torque
    ],
)
def test_brake_holds_and_arm_turns_as_one_body(amp, bound):
    q_lock = 0.7
    cfg = twin.ideal_config()
    r = twin.simulate(
        controller=FnController(square(amp, 0.1)),
        duration=2.0,
        config=cfg,
        initial_state=(0.0, q_lock, 0.0, 0.0),
        brake_engaged=True,
    )
    L = r.log
    assert L.brake.all() and r.limit_hits == 0
    assert np.abs(L.q - q_lock).max() <= bound
    # z'' = tau / H11(q_lock) on every period whose torque equals the next one's
    p = twin.arm_params(twin.build_model(cfg))
    h11 = dyn.mass_matrix(p, q_lock)[0]
    zdd = np.diff(L.zd) * 2900.0
    steady = np.diff(L.u_applied) == 0.0
    rel = np.abs(zdd[steady] - L.u_applied[:-1][steady] / h11) / (amp / h11)
    # Bound 1e-3 relative: a 0.1 % error in the locked arm's inertia is below Table 1's
    # 3-4 significant digits; seen 4.4e-5 (the soft lock lets the elbow move ~1e-7 rad).
    assert rel.max() <= 1e-3
    # the holding torque is logged every sample and equals the elbow's share H21 z''
    h21 = dyn.mass_matrix(p, q_lock)[1]
    hold = np.abs(L.brake_torque[:-1][steady])
    assert np.median(hold) == pytest.approx(h21 * amp / h11, rel=1e-2)  # 1 %: soft lock


def test_brake_locks_at_engagement_angle_and_releases():
    cfg = twin.ideal_config()
    r = twin.simulate(
        controller=FnController(lambda t: 3.0 * np.sin(2 * np.pi * t)),
        duration=1.5,
        config=cfg,
        brake_schedule=[(0.5, True), (1.0, False)],
    )
    L = r.log
    k_on = int(np.argmax(L.brake))
    assert L.t[k_on] == pytest.approx(0.5, abs=1e-12)
    q_lock = L.q[k_on]
    locked = L.brake & (L.t > 0.6)  # after the stopping transient of ~0.1 s
    # the elbow was moving at engagement; the lock angle is where it was then (+ stop travel)
    assert np.abs(L.q[locked] - q_lock).max() < 0.05
    assert np.ptp(L.q[locked]) < 1e-4
    assert not L.brake[L.t >= 1.0].any()
    assert np.ptp(L.q[L.t > 1.1]) > 1e-3  # free again: the elbow moves
    kinds = [e.kind for e in r.events]
    assert kinds.count("brake_engage") == 1 and kinds.count("brake_release") == 1


def test_brake_latency():
    cfg = twin.PlantConfig(brake_engage_latency=0.02, brake_release_latency=0.01)
    r = twin.simulate(
        controller=NoControl(), duration=1.0, config=cfg, brake_schedule=[(0.5, True), (0.8, False)]
    )
    t_on = r.events_of("brake_engage")[0].t
    t_off = r.events_of("brake_release")[0].t
    period = 1 / 2900
    assert 0.52 <= t_on < 0.52 + period
    assert 0.81 <= t_off < 0.81 + period


def test_uncertainty_torque_realizes_eqs_41_42(ideal_model, nominal_params):
    model, p = ideal_model, nominal_params
    h = twin.resolve(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(500):
        t = rng.uniform(0, 10)
        z, q = rng.uniform(-1.4, 0.4), rng.uniform(-1.8, 1.8)  # away from H21 = 0
        zd, qd, u = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-20, 20)
        data.qpos[h.z_qpos], data.qpos[h.q_qpos] = z, q
        data.qvel[h.z_dof], data.qvel[h.q_dof] = zd, qd
        data.ctrl[h.motor] = u / h.gear
        data.qfrc_applied[h.z_dof] = uncertainty_torque(p, t, q, zd, qd, u, 0.5, 0.2, 3.0)
        mujoco.mj_forward(model, data)
        fu, bu = uncertain_reduced(p, t, q, zd, qd)
        qdd = fu + bu * u
        zdd = dyn.active_accel(p, q, zd, qdd)
        worst = max(
            worst,
            abs(data.qacc[h.q_dof] - qdd) / (1 + abs(qdd)),
            abs(data.qacc[h.z_dof] - zdd) / (1 + abs(zdd)),
        )
    assert worst <= 1e-9  # exact algebra, as for eq. (39)


def test_uncertainty_is_applied_in_the_loop():
    cfg = twin.ideal_config(uncertainty=True)
    r = twin.simulate(controller=FnController(lambda t: 2.0), duration=0.5, config=cfg)
    p = twin.arm_params(twin.build_model(cfg))
    L = r.log
    expect = [
        uncertainty_torque(p, t, q, zd, qd, 2.0, 0.5, 0.2, 3.0)
        for t, q, zd, qd in zip(L.t, L.q, L.zd, L.qd, strict=True)
    ]
    np.testing.assert_allclose(L.tau_dist, expect, rtol=1e-12, atol=1e-12)
    assert np.abs(L.tau_dist).max() > 0.1
