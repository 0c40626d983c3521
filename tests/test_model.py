"""The MJCF against Table 1 and eq. (37); names; package data; model lint."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import models
import twin
from twin.plant import dynamics as dyn

from .conftest import FnController

# Table 1 of the paper, typed here once as the *reference* the MJCF is checked against.
TABLE1 = dict(
    m1=0.874, m2=0.836, m3=2.857, I1=0.1148, I2=0.0065, l1=0.397, lc1=0.1985, l2=0.305, lc2=0.1525
)


def random_states(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, (n, 2)),
        rng.uniform(-10.0, 10.0, (n, 2)),
        rng.uniform(-200.0, 200.0, n),
    )


def test_params_read_from_mjcf_equal_table1(nominal_params):
    for name, value in TABLE1.items():
        # 1e-12: the MJCF stores the same decimals; only float parsing can differ.
        assert getattr(nominal_params, name) == pytest.approx(value, abs=1e-12), name


def test_singular_angle_is_120_8_deg(nominal_params):
    # H21 = 0 where cos q = -H22 / (m2 l1 lc2); the issue quotes 120.8 deg (1 decimal).
    assert np.degrees(nominal_params.singular_angle) == pytest.approx(120.8, abs=0.05)


@pytest.mark.parametrize("payload", [0.0, 0.90288])
def test_mass_matrix_and_bias_match_eq37(payload):
    model = twin.build_model(twin.ideal_config(payload_mass=payload))
    p = twin.arm_params(model)
    h = twin.resolve(model)
    data = mujoco.MjData(model)
    qpos, qvel, _ = random_states(1000)
    M = np.zeros((2, 2))
    worst_m = worst_c = 0.0
    for (z, q), (zd, qd) in zip(qpos, qvel, strict=True):
        data.qpos[h.z_qpos], data.qpos[h.q_qpos] = z, q
        data.qvel[h.z_dof], data.qvel[h.q_dof] = zd, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M)
        h11, h12, h22 = dyn.mass_matrix(p, q)
        c1, c2 = dyn.bias(p, q, zd, qd)
        ix = [h.z_dof, h.q_dof]
        expect = np.array([[h11, h12], [h12, h22]])
        worst_m = max(worst_m, np.abs(M[np.ix_(ix, ix)] - expect).max())
        worst_c = max(worst_c, abs(data.qfrc_bias[h.z_dof] - c1), abs(data.qfrc_bias[h.q_dof] - c2))
    # Bound 1e-9: both sides are exact rigid-body algebra, so only round-off separates
    # them (seen ~1e-15); a wrong term of any Table 1 size would be >= 1e-4.
    assert worst_m <= 1e-9
    assert worst_c <= 1e-9


def test_accelerations_match_reduced_dynamics(ideal_model, nominal_params):
    """MuJoCo's qacc under random torque equals q'' = f + b u (39) and z'' from (38)."""
    model, p = ideal_model, nominal_params
    h = twin.resolve(model)
    data = mujoco.MjData(model)
    qpos, qvel, u = random_states(1000, seed=2)
    # keep away from H21 = 0, where eq. (38) divides by zero
    keep = np.abs(np.abs(qpos[:, 1]) - p.singular_angle) > 0.05
    worst_q = worst_z = 0.0
    for (z, q), (zd, qd), tau in zip(qpos[keep], qvel[keep], u[keep], strict=True):
        data.qpos[h.z_qpos], data.qpos[h.q_qpos] = 0.3 * z - 0.5, q  # inside the sweep
        data.qvel[h.z_dof], data.qvel[h.q_dof] = zd, qd
        data.ctrl[h.motor] = tau / h.gear
        mujoco.mj_forward(model, data)
        f, b = dyn.reduced(p, q, zd, qd)
        qdd = f + b * tau
        zdd = dyn.active_accel(p, q, zd, qdd)
        worst_q = max(worst_q, abs(data.qacc[h.q_dof] - qdd) / (1.0 + abs(qdd)))
        worst_z = max(worst_z, abs(data.qacc[h.z_dof] - zdd) / (1.0 + abs(zdd)))
    # 1e-9 relative: a 2x2 solve; the (38) form loses ~|H22/H21| digits near the singularity.
    assert worst_q <= 1e-9
    assert worst_z <= 1e-9


def test_reduced_is_finite_at_singularity(nominal_params):
    p = nominal_params
    f, b = dyn.reduced(p, np.array([p.singular_angle, -p.singular_angle]), 2.0, 1.0)
    assert np.all(np.isfinite(f)) and np.all(np.abs(b) < 1e-12)


def test_dynamics_accept_batches(nominal_params):
    q = np.linspace(-1, 1, 12).reshape(3, 4)
    f, b = dyn.reduced(nominal_params, q, np.ones((3, 4)), 0.5)
    assert f.shape == b.shape == (3, 4)
    # each batch element equals its scalar evaluation exactly
    f0, b0 = dyn.reduced(nominal_params, q[1, 2], 1.0, 0.5)
    assert f[1, 2] == f0 and b[1, 2] == b0


def test_every_element_is_named():
    model = mujoco.MjModel.from_xml_path(str(models.PAPER_XML))
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: model.nsite,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_EQUALITY: model.neq,
        mujoco.mjtObj.mjOBJ_CAMERA: model.ncam,
        mujoco.mjtObj.mjOBJ_LIGHT: model.nlight,
        mujoco.mjtObj.mjOBJ_MATERIAL: model.nmat,
        mujoco.mjtObj.mjOBJ_TEXTURE: model.ntex,
    }
    for kind, count in kinds.items():
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(start, count):
            assert mujoco.mj_id2name(model, kind, i), f"unnamed {kind.name} {i}"
    for name, kind in [
        ("shoulder", mujoco.mjtObj.mjOBJ_JOINT),
        ("elbow", mujoco.mjtObj.mjOBJ_JOINT),
        ("motor", mujoco.mjtObj.mjOBJ_ACTUATOR),
        ("brake", mujoco.mjtObj.mjOBJ_EQUALITY),
        ("payload", mujoco.mjtObj.mjOBJ_BODY),
        ("top", mujoco.mjtObj.mjOBJ_CAMERA),
        ("perspective", mujoco.mjtObj.mjOBJ_CAMERA),
    ]:
        assert mujoco.mj_name2id(model, kind, name) >= 0, name


def test_generated_file_is_self_contained_and_axes_vertical():
    model = mujoco.MjModel.from_xml_path(str(models.PAPER_XML))
    assert model.ncam == 2 and model.nlight == 1
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    np.testing.assert_array_equal(model.jnt_axis, [[0, 0, 1], [0, 0, 1]])


def test_motor_gear_and_rating():
    h = twin.resolve(twin.build_model())
    assert h.gear == 64.0
    # 508 oz-in at the motor shaft (Sec V.A); 1 oz-in = 7.0615518e-3 N m
    assert h.ctrl_max == pytest.approx(508 * 7.0615518e-3, rel=1e-7)
    assert h.torque_max == pytest.approx(229.58517, rel=1e-6)


def test_sweep_is_210_deg():
    lo, hi = twin.resolve(twin.build_model()).z_range
    assert np.degrees(hi - lo) == pytest.approx(210.0, abs=1e-9)


def test_timestep_divides_period():
    for n in (1, 3, 4, 7):
        m = twin.build_model(twin.PlantConfig(substeps=n))
        assert m.opt.timestep * n * 2900 == pytest.approx(1.0, rel=1e-15)
        assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_no_mujoco_warning_under_random_commands():
    rng = np.random.default_rng(5)
    levels = rng.uniform(-30.0, 30.0, 200)
    r = twin.simulate(
        controller=FnController(lambda t: levels[int(t * 100) % 200]),
        duration=2.0,
        brake_schedule=[(0.7, True), (1.4, False)],
    )
    assert r.log.length == 5800
    assert r.mujoco_warnings == {}
    assert all(np.isfinite(r.final_state))


def test_payload_folds_into_link2():
    p = twin.arm_params(twin.build_model(twin.PlantConfig(payload_mass=1.0)))
    assert p.m2 == pytest.approx(1.836)
    assert p.lc2 == pytest.approx((0.836 * 0.1525 + 1.0 * 0.305) / 1.836)
    assert p.I2 == pytest.approx(
        0.0065 + 0.836 * (0.1525 - p.lc2) ** 2 + 1.0 * (0.305 - p.lc2) ** 2
    )


def test_mjcf_ships_as_package_data(tmp_path: Path):
    """A non-editable install carries the XML files next to the models package."""
    import shutil

    # a copy of the tree: pip builds in place, and a build/ folder left in the repository
    # could carry files that were deleted since
    root = tmp_path / "src"
    shutil.copytree(
        Path(__file__).resolve().parents[1],
        root,
        ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", "out"),
    )
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            "--target",
            str(target),
            str(root),
        ],
        check=True,
    )
    assert (target / "twin" / "models" / "paper.toml").is_file()
    assert (target / "twin" / "models" / "passive_arm.xml").is_file()
    assert (target / "twin" / "controllers" / "passive.py").is_file()
    # one import name only: no generic top-level packages that collide with other projects
    assert sorted(
        p.name
        for p in target.iterdir()
        if p.name not in ("bin",) and not p.name.endswith(".dist-info")
    ) == ["twin"]
    code = (
        "import mujoco\n"
        "from twin.models import PAPER_XML as SCENE_XML\n"
        "import importlib.util as u\n"
        "assert u.find_spec('controllers') is None and u.find_spec('models') is None\n"
        "m = mujoco.MjModel.from_xml_path(str(SCENE_XML)); print(SCENE_XML)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        check=True,
        text=True,
        capture_output=True,
        env={"PYTHONPATH": str(target)},
    ).stdout
    assert str(target) in out


def test_parameters_that_make_mujoco_warn_are_refused():
    """A singular inertia (here an absurd payload) is a ValueError, not a frozen, silent run."""
    with pytest.raises(ValueError, match="Inertia matrix is too close to singular"):
        twin.build_model(twin.PlantConfig(payload_mass=1e30))


def test_shoulder_range_and_rated_torque_without_mujoco_are_the_compiled_ones():
    from twin.plant.nominal import SHOULDER_RANGE

    assert SHOULDER_RANGE == twin.resolve(twin.build_model()).z_range
    from twin.plant.config import RATED_TORQUE

    assert RATED_TORQUE == twin.resolve(twin.build_model()).torque_max  # the MJCF's, to the bit
