"""twin.plant.chain, the nominal dynamics of any described arm, against independent models.

- pinocchio (tests/pinocchio_arm.py, built from the description alone): H (crba) and C
  (rnea at zero acceleration) at 1,000 seeded random states of every shipped arm
  (``arm_names()``, so the arms of models/ join automatically) and of the fixtures in
  tests/arms/, without and with a payload; the brakes released, q'' = f + b u against
  pinocchio's forward dynamics (ABA).
- twin.plant.dynamics (the paper's eqs. (37)-(39)) on the paper's arm, to 1e-12.
- the paper's eqs. (8)-(9) written out, where H21 is regular.
- the twin's generated MuJoCo model (``mj_fullM``, ``mj_rne``) of every arm, against
  pinocchio and chain.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests import pinocchio_arm
from twin.plant import chain, dynamics
from twin.plant.arm import Arm, arm_names, load_arm
from twin.plant.nominal import NOMINAL
from twin.plant.params import combine_link

FIXTURES = Path(__file__).resolve().parent / "arms"
ARMS = [*arm_names(), *(str(p) for p in sorted(FIXTURES.glob("*.toml")))]
IDS = [Path(a).stem for a in ARMS]
PAYLOADS = (0.0, 0.75)  # kg: none, and a payload near link 2's own mass
STATES = 1000
SPEED = 5.0  # rad/s: joint rates drawn in [-SPEED, SPEED]

# Pinocchio's tolerance, relative to the norm of pinocchio's H or C at each state.  Both
# sides evaluate the same exact quantity in double precision by different routes (spatial
# recursions against sums over point masses): rounding gives about 1e-15 relative (measured
# worst 1.2e-13, on C of the horizontal paper arm, whose terms cancel near sin q = 0), while
# a modelling error is far larger: any one parameter 10 ppm off gives at least 9e-8 (link
# 6's inertia of vertical-6; test_a_ten_ppm_error_is_caught).  1e-9 sits between, with
# four orders of margin over rounding and two under the smallest error checked.
PIN_RTOL = 1e-9


def states(arm: Arm, seed: int, size: int = STATES) -> tuple[np.ndarray, np.ndarray]:
    """(theta, thetad) of shape (size, n): angles within each joint's range (or a full turn)."""
    rng = np.random.default_rng(seed)
    low = np.array([j.range[0] if j.range else -np.pi for j in arm.joints])
    high = np.array([j.range[1] if j.range else np.pi for j in arm.joints])
    return rng.uniform(low, high, (size, arm.n)), rng.uniform(-SPEED, SPEED, (size, arm.n))


def worst(mine: np.ndarray, ref: np.ndarray, scale: np.ndarray) -> float:
    """max over states of ||mine - ref|| / scale (norms over the trailing axes)."""
    axes = tuple(range(1, mine.ndim))
    return float(np.max(np.sqrt(np.sum((mine - ref) ** 2, axis=axes)) / scale))


def norm(x: np.ndarray) -> np.ndarray:
    """The Frobenius norm of each state's array (trailing axes), shape (B,)."""
    return np.sqrt(np.sum(x**2, axis=tuple(range(1, x.ndim))))


def pinocchio_error(arm: Arm, model_arm: Arm, payload: float, size: int = STATES) -> tuple:
    """Worst relative error of chain's H and C on ``arm`` against pinocchio on ``model_arm``."""
    theta, thetad = states(arm, seed=arm.n, size=size)
    h, c = pinocchio_arm.mass_and_bias(pinocchio_arm.build(model_arm, payload), theta, thetad)
    mine_h = chain.mass_matrix(arm, theta, payload)
    mine_c = chain.bias(arm, theta, thetad, payload)
    return worst(mine_h, h, norm(h)), worst(mine_c, c, norm(c))


@pytest.mark.parametrize("payload", PAYLOADS)
@pytest.mark.parametrize("name", ARMS, ids=IDS)
def test_mass_matrix_and_bias_equal_pinocchio(name: str, payload: float):
    arm = load_arm(name)
    error_h, error_c = pinocchio_error(arm, arm, payload)
    assert error_h <= PIN_RTOL, f"H: {error_h:.3g}"
    assert error_c <= PIN_RTOL, f"C: {error_c:.3g}"


def perturbed(arm: Arm) -> list[tuple[str, Arm]]:
    """The arm with one parameter off by 10 ppm (1e-5 absolute where it is 0), one by one."""
    out = [("plane", dataclasses.replace(arm, plane="horizontal"))]
    for i, link in enumerate(arm.links):
        for field in ("mass", "length", "com", "inertia", "tip_mass"):
            value = getattr(link, field)
            new = value * (1 + 1e-5) if value else 1e-5
            links = list(arm.links)
            links[i] = dataclasses.replace(link, **{field: new})
            out.append((f"link{i + 1}.{field}", dataclasses.replace(arm, links=tuple(links))))
    return out


def test_a_ten_ppm_error_is_caught():
    """The pinocchio comparison can fail: any one parameter 10 ppm off exceeds PIN_RTOL."""
    arm = load_arm(FIXTURES / "vertical-6.toml")
    for what, other in perturbed(arm):
        error_h, error_c = pinocchio_error(arm, other, payload=0.75, size=50)
        assert max(error_h, error_c) > PIN_RTOL, what


def scattered(arm: Arm, u: np.ndarray) -> np.ndarray:
    """The joint torques (B, n) [N m]: u on [z; q_act] (eq. (5)'s tau_1), 0 on q_pas."""
    tau = np.zeros((u.shape[0], arm.n))
    tau[:, list(arm.steer_index + arm.act_index)] = u
    return tau


@pytest.mark.parametrize("name", ARMS, ids=IDS)
def test_reduced_dynamics_equal_the_full_solve(name: str):
    """Brakes released: q'' = f + b u equals H^-1 (tau - C) and pinocchio's ABA, q rows.

    Tolerance 1e-9 of ||H^-1|| (||u|| + ||C||), the size of theta'' a solve can resolve:
    both sides solve H theta'' = tau - C (LU, ABA), whose rounding is about eps times that.
    """
    arm = load_arm(name)
    theta, thetad = states(arm, seed=10 + arm.n)
    u = np.random.default_rng(3).uniform(-20.0, 20.0, (STATES, arm.r))
    tau = scattered(arm, u)
    f, b = chain.reduced(arm, theta, thetad, 0.75)
    qdd = f + np.einsum("...ij,...j->...i", b, u)
    h, c = chain.mass_matrix(arm, theta, 0.75), chain.bias(arm, theta, thetad, 0.75)
    q_rows = list(arm.act_index + arm.passive_index)
    solve = np.linalg.solve(h, (tau - c)[..., None])[..., 0][:, q_rows]
    aba = pinocchio_arm.forward(pinocchio_arm.build(arm, 0.75), theta, thetad, tau)[:, q_rows]
    scale = np.linalg.norm(np.linalg.inv(h), 2, axis=(-2, -1)) * (norm(u) + norm(c))
    assert worst(qdd, solve, scale) <= 1e-9
    assert worst(qdd, aba, scale) <= 1e-9


@pytest.mark.parametrize("name", ARMS, ids=IDS)
def test_reduced_dynamics_are_eqs_8_to_10(name: str):
    """Where H21 is regular, b = H~^-1 and f = -b C~ with eq. (9) written out.

    States with sigma_min(H21) >= 1e-3 ||H|| (75 to 99 % of them); there eq. (9)'s H21
    solve loses at most a factor ||H|| / sigma_min = 1e3 of precision, about 1e-13: 1e-9
    relative to ||b|| (||b|| ||C~|| for f) keeps 4 orders of margin over that.
    """
    arm = load_arm(name)
    theta, thetad = states(arm, seed=20 + arm.n)
    h = chain.mass_matrix(arm, theta)
    keep = chain.h21_sigma_min(arm, theta) >= 1e-3 * np.linalg.norm(h, 2, axis=(-2, -1))
    assert keep.sum() >= STATES // 2
    blocks = chain.partition(arm, theta[keep], thetad[keep])
    h21_h22 = np.linalg.solve(blocks.h21, blocks.h22)
    h21_c2 = np.linalg.solve(blocks.h21, blocks.c2[..., None])[..., 0]
    h_tilde = blocks.h12 - blocks.h11 @ h21_h22  # eq. (9)
    c_tilde = blocks.c1 - np.einsum("...ij,...j->...i", blocks.h11, h21_c2)
    b_paper = np.linalg.inv(h_tilde)
    f_paper = -np.einsum("...ij,...j->...i", b_paper, c_tilde)
    f, b = chain.reduced(arm, theta[keep], thetad[keep])
    assert worst(b, b_paper, norm(b_paper)) <= 1e-9
    assert worst(f, f_paper, norm(b_paper) * norm(c_tilde)) <= 1e-9


@pytest.mark.parametrize("name", ARMS, ids=IDS)
def test_partition_shapes_and_order(name: str):
    """Eqs. (3)-(4): rows [z; q_act] then q_pas, columns z then [q_act; q_pas]."""
    arm = load_arm(name)
    n, r = arm.n, arm.r
    theta, thetad = states(arm, seed=1, size=7)
    blocks = chain.partition(arm, theta, thetad)
    shapes = [x.shape[1:] for x in blocks]
    assert shapes == [(r, n - r), (r, r), (n - r, n - r), (n - r, r), (r,), (n - r,)]
    h, c = chain.mass_matrix(arm, theta), chain.bias(arm, theta, thetad)
    rows, cols = arm.steer_index + arm.act_index, arm.act_index + arm.passive_index
    steer, passive = arm.steer_index, arm.passive_index
    assert np.array_equal(blocks.h11, h[:, rows][:, :, steer])
    assert np.array_equal(blocks.h12, h[:, rows][:, :, cols])
    assert np.array_equal(blocks.h21, h[:, passive][:, :, steer])
    assert np.array_equal(blocks.h22, h[:, passive][:, :, cols])
    assert np.array_equal(blocks.c1, c[:, rows])
    assert np.array_equal(blocks.c2, c[:, passive])
    assert chain.order(arm) == arm.steer_index + arm.act_index + arm.passive_index


# The paper's arm against twin.plant.dynamics, to 1e-12.  The scales: H relative to ||H||;
# C relative to ||H|| ||theta'||^2 (C is quadratic in the rates with H's derivatives as
# coefficients; the two-link formula computes h = m2 l1 lc2 sin q directly, the chain sums
# lever x force products that cancel near sin q = 0, so relative to ||C|| alone its error
# there is unbounded though both are right to eps of that scale); b relative to ||H^-1||
# and f to ||H^-1|| ||H|| ||theta'||^2 (blocks of H^-1 and of H^-1 C).  Measured: <= 2e-16.
PAPER_RTOL = 1e-12


def paper_params(payload: float):
    """NOMINAL with ``payload`` [kg] at link 2's tip, combined by the twin's one formula."""
    m2, lc2, i2 = combine_link(NOMINAL.m2, NOMINAL.lc2, NOMINAL.I2, payload, NOMINAL.l2, 0.0)
    return dataclasses.replace(NOMINAL, m2=m2, lc2=lc2, I2=i2)


@pytest.mark.parametrize("payload", PAYLOADS)
def test_paper_arm_equals_eqs_37_to_39(payload: float):
    arm, p = load_arm("paper"), paper_params(payload)
    theta, thetad = states(arm, seed=5)
    q, zd, qd = theta[:, 1], thetad[:, 0], thetad[:, 1]
    h = chain.mass_matrix(arm, theta, payload)
    h11, h12, h22 = dynamics.mass_matrix(p, q)
    h_ref = np.stack((np.stack((h11, h12), -1), np.stack((h12, h22), -1)), -2)
    h_norm = np.linalg.norm(h, 2, axis=(-2, -1))
    assert worst(h, h_ref, h_norm) <= PAPER_RTOL
    c_scale = h_norm * np.sum(thetad**2, axis=-1)
    c_ref = np.stack(dynamics.bias(p, q, zd, qd), -1)
    assert worst(chain.bias(arm, theta, thetad, payload), c_ref, c_scale) <= PAPER_RTOL
    f, b = chain.reduced(arm, theta, thetad, payload)
    f_ref, b_ref = dynamics.reduced(p, q, zd, qd)
    h_inv = np.linalg.norm(np.linalg.inv(h), 2, axis=(-2, -1))
    assert worst(b[:, 0, 0], b_ref, h_inv) <= PAPER_RTOL
    assert worst(f[:, 0], f_ref, h_inv * c_scale) <= PAPER_RTOL


def test_h21_singular_on_the_paper_arm():
    """At H21 = 0 (the elbow at NOMINAL.singular_angle) sigma_min is 0 and b = 0, finite."""
    arm = load_arm("paper")
    q = NOMINAL.singular_angle
    theta, thetad = np.array([[0.3, q], [0.3, -q]]), np.array([[2.0, -1.0], [0.5, 1.5]])
    sigma = chain.h21_sigma_min(arm, theta)
    assert np.all(sigma <= 1e-15)  # kg m^2: H21 = 0 to the rounding of cos(q) (~1e-17)
    f, b = chain.reduced(arm, theta, thetad)
    f_ref, b_ref = dynamics.reduced(NOMINAL, theta[:, 1], thetad[:, 0], thetad[:, 1])
    assert np.all(np.isfinite(f))
    np.testing.assert_allclose(b[:, 0, 0], b_ref, atol=1e-14)  # rounding (~4e-16); 4.7 at q = 0
    # -h z'^2 / H22, both routes: measured 1.3e-16 relative (a few roundings)
    np.testing.assert_allclose(f[:, 0], f_ref, rtol=1e-12)
    away = chain.h21_sigma_min(arm, np.array([0.0, 0.0]))
    # H21 = I2 + m2 lc2^2 + m2 l1 lc2 at q = 0: measured 1.8e-16 relative (1 ulp)
    assert away == pytest.approx(NOMINAL.coupling + NOMINAL.h22, rel=1e-14)


def test_gravity():
    """Zero for a horizontal arm; for a vertical one the bias at rest, m g x at theta = 0."""
    paper, pendubot = load_arm("paper"), load_arm(FIXTURES / "pendubot.toml")
    theta, _ = states(paper, seed=2, size=20)
    assert not np.any(chain.gravity(paper, theta, 0.5))
    rest = chain.bias(pendubot, theta, np.zeros_like(theta), 0.5)
    assert np.array_equal(chain.gravity(pendubot, theta, 0.5), rest)
    l1, l2 = (link.length for link in pendubot.links)
    (m1, m2), (c1, c2) = ((k.mass for k in pendubot.links), (k.com for k in pendubot.links))
    m3, g = pendubot.links[0].tip_mass, 9.81
    elbow = g * (m2 * c2 + 0.5 * l2)
    shoulder = g * (m1 * c1 + m3 * l1 + m2 * (l1 + c2) + 0.5 * (l1 + l2))
    at_zero = chain.gravity(pendubot, np.zeros(2), 0.5)
    # a few roundings: measured 1.7e-16 (shoulder) and 0 (elbow) relative
    np.testing.assert_allclose(at_zero, [shoulder, elbow], rtol=1e-14)


def test_batch_shapes_and_payload_arrays():
    """Any leading shape; a payload array per state equals one call per payload."""
    arm = load_arm(FIXTURES / "planar-3r-braked.toml")
    theta, thetad = states(arm, seed=4, size=6)
    payload = np.linspace(0.0, 1.0, 6)
    h = chain.mass_matrix(arm, theta.reshape(2, 3, 3), payload.reshape(2, 3))
    assert h.shape == (2, 3, 3, 3)
    f, b = chain.reduced(arm, theta.reshape(2, 3, 3), thetad.reshape(2, 3, 3))
    assert f.shape == (2, 3, 2) and b.shape == (2, 3, 2, 2)
    one = [chain.bias(arm, theta[k], thetad[k], payload[k]) for k in range(6)]
    # measured bit-identical (difference 0); 1e-15 leaves a batched product's summation
    # order its few ulps
    np.testing.assert_allclose(chain.bias(arm, theta, thetad, payload), one, rtol=1e-15)
    single = chain.mass_matrix(arm, theta[0])
    assert single.shape == (3, 3) and chain.h21_sigma_min(arm, theta[0]).shape == ()


def test_wrong_joint_count_is_one_line():
    with pytest.raises(ValueError, match=r"^arm 'paper': joint arrays need a last axis of n = 2"):
        chain.mass_matrix(load_arm("paper"), np.zeros((4, 3)))


@pytest.mark.parametrize("payload", PAYLOADS)
@pytest.mark.parametrize("name", ARMS, ids=IDS)
def test_generated_model_equals_pinocchio(name: str, payload: float):
    """The twin's generated MuJoCo model (``mj_fullM``, ``mj_rne``) against pinocchio, and chain.

    Issue 18's independent check of the generator: the model compiled for the description
    (with the payload, through ``build_model``) has pinocchio's H and C at 1,000 random
    states, to PIN_RTOL (same reason: rounding is near 1e-15, the smallest modelling error
    checked gives 9e-8).
    """
    import mujoco

    import twin
    from twin.plant.mjcf import joint_address

    arm = load_arm(name)
    model = twin.build_model(twin.ideal_config(payload_mass=payload), arm=arm)
    data = mujoco.MjData(model)
    assert [joint_address(model, j) for j in arm.names] == [(i, i) for i in range(arm.n)]
    theta, thetad = states(arm, seed=6)
    h, c = np.empty((STATES, arm.n, arm.n)), np.empty((STATES, arm.n))
    for k in range(STATES):
        data.qpos[:], data.qvel[:] = theta[k], thetad[k]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, h[k])
        mujoco.mj_rne(model, data, 0, c[k])
    pin_h, pin_c = pinocchio_arm.mass_and_bias(pinocchio_arm.build(arm, payload), theta, thetad)
    assert worst(h, pin_h, norm(pin_h)) <= PIN_RTOL
    assert worst(c, pin_c, norm(pin_c)) <= PIN_RTOL
    assert worst(chain.mass_matrix(arm, theta, payload), h, norm(h)) <= PIN_RTOL
    assert worst(chain.bias(arm, theta, thetad, payload), c, norm(c)) <= PIN_RTOL


def test_imports_without_mujoco():
    """Controllers may import it: numpy only."""
    code = "import sys, twin.plant.chain; print('mujoco' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
