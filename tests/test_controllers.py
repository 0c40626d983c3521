"""Controllers: formulas, theory guarantees, batching, singularity, import hygiene."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import twin
from twin.controllers.active import JointPD
from twin.controllers.base import Observation
from twin.controllers.passive import ComputedTorque, SlidingMode
from twin.controllers.references import CosineTracking, MinimumJerk, Step
from twin.plant import dynamics as dyn
from twin.scenarios.metrics import reach_time, reach_time_bound
from twin.sim.goal import Goal


def obs_of(t, z, q, zd, qd, brake=False, ref=None):
    """An observation; ``ref`` (a reference) fills q_ref, qd_ref, qdd_ref at ``t``."""
    o = Observation.zeros(np.size(t))
    o.t[:], o.z[:], o.q[:], o.zd[:], o.qd[:] = t, z, q, zd, qd
    o.brake[:] = brake
    if ref is not None:
        ref(o.t, o.q_ref, o.qd_ref, o.qdd_ref)
    return o


def test_controllers_and_analytic_model_import_without_mujoco():
    code = (
        "import sys, twin.controllers.passive, twin.controllers.active, twin.controllers.position, "
        "twin.controllers.references, twin.controllers.open_loop, twin.plant.dynamics, "
        "twin.plant.nominal, twin.scenarios.metrics; "
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(
    ("ref", "kinks"),
    [(CosineTracking(), ()), (MinimumJerk(0.3, -0.9, 1.7, t0=0.2), (0.2, 1.9)), (Step(1.0), ())],
)
def test_reference_derivatives_are_exact(ref, kinks):
    t = np.linspace(0.0, 2.5, 2001)
    q, qd, qdd = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    ref(t, q, qd, qdd)
    dt = t[1] - t[0]
    # Central differences are O(dt^2): ~2e-6 of the derivative's scale here (seen 1.8e-6,
    # 2.3e-6); bound 1e-5.  A minimum-jerk profile has a jerk step where it starts and
    # stops, so stencils straddling those instants are O(dt) and are left out.
    smooth = np.ones(t.size, dtype=bool)
    for tk in kinks:
        smooth &= np.abs(t - tk) > 1.5 * dt
    inner = smooth[1:-1]
    np.testing.assert_allclose(
        np.gradient(q, dt)[1:-1][inner], qd[1:-1][inner], atol=1e-5 * (1 + np.abs(qd).max())
    )
    np.testing.assert_allclose(
        np.gradient(qd, dt)[1:-1][inner], qdd[1:-1][inner], atol=1e-5 * (1 + np.abs(qdd).max())
    )


def test_cosine_reference_is_eq45():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    q, qd, qdd = np.zeros(4), np.zeros(4), np.zeros(4)
    CosineTracking()(t, q, qd, qdd)
    np.testing.assert_allclose(q, -(np.pi / 4) * (1 - np.cos(np.pi * t)), atol=1e-15)
    assert q[2] == pytest.approx(-np.pi / 2)  # max displacement pi/2 (Sec V.C)
    assert np.abs(qd).max() <= np.pi**2 / 4 + 1e-12  # max rate pi^2/4 (Sec V.C)


def test_sliding_mode_matches_eq48_49(nominal_params):
    p = nominal_params
    rng = np.random.default_rng(0)
    n = 50
    t, z, q = rng.uniform(0, 2, n), rng.uniform(-1, 0.5, n), rng.uniform(-1.5, 1.5, n)
    zd, qd = rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)
    smc = SlidingMode(p)
    u = smc(obs_of(t, z, q, zd, qd, ref=CosineTracking())).copy()
    qr, qdr, qddr = np.zeros(n), np.zeros(n), np.zeros(n)
    CosineTracking()(t, qr, qdr, qddr)
    e, ed = q - qr, qd - qdr
    f, b = dyn.reduced(p, q, zd, qd)
    s = ed + 10 * e
    k = (0.5 * abs(f) + 0.2 * abs(b) * np.abs((-f + qddr - 10 * ed) / b) + 40) / (1 - 0.2)
    expect = (-f + qddr - 10 * ed - k * np.clip(s / 2.0, -1, 1)) / b
    np.testing.assert_allclose(u, expect, rtol=1e-12)
    np.testing.assert_allclose(smc.telemetry["s"], s, rtol=1e-12)


def test_computed_torque_formula_and_default_gains(nominal_params):
    p = nominal_params
    o = obs_of(np.array([0.3]), 0.0, np.array([-0.2]), np.array([0.5]), np.array([-1.0]),
               ref=CosineTracking())  # fmt: skip
    ctc = ComputedTorque(p)
    u = ctc(o)[0]
    qr, qdr, qddr = np.zeros(1), np.zeros(1), np.zeros(1)
    CosineTracking()(o.t, qr, qdr, qddr)
    f, b = dyn.reduced(p, -0.2, 0.5, -1.0)
    assert u == pytest.approx(
        ((-f + qddr - 20 * (-1.0 - qdr) - 100 * (-0.2 - qr)) / b)[0], rel=1e-12
    )


def test_batch_equals_single(nominal_params):
    rng = np.random.default_rng(1)
    n = 7
    args = (
        rng.uniform(0, 2, n),
        rng.uniform(-1, 0.5, n),
        rng.uniform(-1.5, 1.5, n),
        rng.uniform(-2, 2, n),
        rng.uniform(-3, 3, n),
    )
    for law in (SlidingMode, ComputedTorque):
        ref = CosineTracking()
        batch = law(nominal_params)(obs_of(*args, ref=ref)).copy()
        for i in range(n):
            single = law(nominal_params)(obs_of(*(a[i : i + 1] for a in args), ref=ref))
            assert single[0] == batch[i]


def test_singularity_gives_finite_torque_and_is_counted(nominal_params):
    qs = nominal_params.singular_angle
    smc = SlidingMode(nominal_params)
    u = smc(obs_of(np.zeros(3), 0.0, np.array([qs, -qs, 0.1]), 1.0, 0.5, ref=Step(0.0)))
    assert np.all(np.isfinite(u))
    np.testing.assert_array_equal(smc.singular_samples, [1, 1, 0])


def test_ideal_step_reaches_within_eta_bound_and_stays():
    """Exact model, no uncertainty: |s| falls at >= eta outside the layer, never leaves it."""
    p = twin.arm_params(twin.build_model(twin.ideal_config()))
    r = twin.simulate(
        controller=SlidingMode(p),
        duration=2.0,
        config=twin.ideal_config(),
        goal=Goal(Step(math.pi / 3), q_target=math.pi / 3),
    )
    L = r.log
    reach, stays = reach_time(L.t, L.s, 2.0)
    bound = reach_time_bound(L.s[0], 2.0, 40.0)  # (|s0| - Phi) / eta = 0.212 s
    assert reach is not None and reach <= bound + 1 / 2900  # one sample of slack: sampling
    assert stays
    assert abs(L.q[-1] - math.pi / 3) < 1e-4 and abs(L.qd[-1]) < 1e-3


def test_sliding_mode_is_robust_to_the_sec4_uncertainty():
    """With the bounds of eq. (49) covering eqs. (41)-(42), s stays in the layer."""
    p = twin.arm_params(twin.build_model(twin.ideal_config()))
    r = twin.simulate(
        controller=SlidingMode(p),
        duration=4.0,
        config=twin.ideal_config(uncertainty=True),
        goal=Goal(CosineTracking()),
    )
    assert np.abs(r.log.s).max() <= 2.0
    # inside the layer the error is bounded by Phi / lambda = 0.2 rad (Slotine's bound)
    assert np.abs(r.log.q - r.log.q_ref).max() <= 2.0 / 10.0


def test_joint_pd_moves_locked_arm(nominal_params):
    r = twin.simulate(
        controller=JointPD(nominal_params, move_time=1.0),
        duration=2.0,
        config=twin.ideal_config(),
        goal=Goal(z_target=0.5),
    )
    assert r.log.brake.all()  # JointPD declares elbow_locked_at_start
    assert abs(r.log.z[-1] - 0.5) < 1e-3
    assert np.abs(r.log.z - r.log.z_ref).max() < 1e-3  # exact model: tracking to 1 mrad


def test_bad_gains_rejected(nominal_params):
    with pytest.raises(ValueError, match="lambda"):
        SlidingMode(nominal_params, lam=0.0)
    with pytest.raises(ValueError, match="upsilon_b"):
        SlidingMode(nominal_params, upsilon_b=1.0)
    with pytest.raises(ValueError, match="duration"):
        MinimumJerk(0, 1, 0.0)
