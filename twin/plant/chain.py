"""Rigid-body dynamics of any described planar arm, eqs. (1)-(10) of Sec II (numpy only).

The arm is a :class:`twin.plant.arm.Arm` (format ``twin arm v1``): n hinges with parallel
axes (normal to the plane), joints from the base outwards, link i along its own x axis at the
absolute angle phi_i = theta_1 + ... + theta_i.  Each link is two point masses on its axis
and a rotational inertia: its mass at ``com`` from its joint, its inertia about the centre
of mass, and ``tip_mass`` (plus the payload on the payload link) at ``length``.  A vertical
arm feels gravity g = (0, -9.81) m/s^2 in its plane; a horizontal one none.

    H(theta) theta'' + C(theta, theta') = tau                                      (1)

- :func:`mass_matrix`: H = sum_points m J_v^T J_v + sum_links I J_w^T J_w, in closed form.
  Column j of a point's J_v is z x (x - p_j) for the joints j at or inboard of its link
  (p_j: joint j's position), so H_jk = sum_points m (x - p_j).(x - p_k) + sum_links I over
  the points and links carried by both joints j and k (links i >= max(j, k)).
- :func:`bias`: C, Coriolis, centripetal and gravity, by a recursive Newton-Euler pass at
  zero joint acceleration (C = tau at theta'' = 0): a forward pass gives every point's
  acceleration, which at theta'' = 0 is centripetal only, a = -sum_segments l phi'^2 e(phi);
  each point then needs the force m (a - g), and joint j carries the moment of every such
  force outboard of it (the backward pass, summed directly).  The links' rotational terms
  vanish (I alpha = 0 at zero acceleration, omega x I omega = 0 in the plane).  Chosen over
  the Christoffel symbols because it needs no derivative of H and takes gravity in the same
  pass (as a base acceleration -g); both cost O(n^2) per state.
- :func:`gravity`: the gravity part of C (:func:`bias` at theta' = 0).
- :func:`partition`, eqs. (2)-(4): H and C with rows and columns in the order
  theta = [z; q_act; q_pas] (:func:`order`), cut into H11, H12, H21, H22, C1, C2.
- :func:`reduced`, eqs. (5)-(10): the passive joints free (tau_2 = 0),
  q'' = f + b u with q = [q_act; q_pas] and u = tau_1 = the torques of [z; q_act].
- :func:`h21_sigma_min`: the smallest singular value of H21 (zero where the passive
  joints cannot be steered).

Every function takes a leading batch shape (...) and loops only over the n joints.

Example::

    import numpy as np
    from twin.plant.arm import load_arm
    from twin.plant import chain

    arm = load_arm("paper")
    theta = np.array([[0.3, -1.2]])                      # (B, n) [rad], base outwards
    thetad = np.array([[1.0, 0.5]])                      # (B, n) [rad/s]
    h = chain.mass_matrix(arm, theta)                    # (B, n, n) [kg m^2]
    f, b = chain.reduced(arm, theta, thetad)             # (B, r), (B, r, r)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.plant.arm import GRAVITY, Arm

Array = NDArray[np.float64]


class Blocks(NamedTuple):
    """The partition of eqs. (3)-(4) in the order theta = [z; q_act; q_pas].

    Rows: the r motor joints [z; q_act] (torques tau_1), then the n - r passive joints
    (tau_2).  Columns: the n - r steering joints z, then the r joints q = [q_act; q_pas].

    Attributes:
        h11: (..., r, n - r) [kg m^2].
        h12: (..., r, r) [kg m^2].
        h21: (..., n - r, n - r) [kg m^2]: the coupling of z into the passive joints.
        h22: (..., n - r, r) [kg m^2].
        c1: (..., r) [N m].
        c2: (..., n - r) [N m].
    """

    h11: Array
    h12: Array
    h21: Array
    h22: Array
    c1: Array
    c2: Array


def order(arm: Arm) -> tuple[int, ...]:
    """The joints' indices in the order of eq. (2): ``steer_index + act_index + passive_index``."""
    return arm.steer_index + arm.act_index + arm.passive_index


def _angles(arm: Arm, theta: ArrayLike) -> Array:
    """``theta`` as a float array (..., n).

    Raises:
        ValueError: The last axis is not the arm's n joints.
    """
    out = np.asarray(theta, dtype=float)
    if out.ndim == 0 or out.shape[-1] != arm.n:
        raise ValueError(
            f"arm {arm.name!r}: joint arrays need a last axis of n = {arm.n}, got {out.shape}"
        )
    return out


def _point_masses(arm: Arm, payload_mass: ArrayLike) -> list[tuple[int, float, Array]]:
    """Every point mass as (link, distance from its joint along the link [m], mass [kg]).

    The mass is a float array of the payload's shape (() or (...)): the link's own mass at
    its ``com``, then its tip (``tip_mass``, plus ``payload_mass`` on the payload link).
    """
    payload = np.asarray(payload_mass, dtype=float)
    out = []
    for i, link in enumerate(arm.links):
        out.append((i, link.com, np.asarray(link.mass, dtype=float)))
        tip = link.tip_mass + (payload if i == arm.payload_link else 0.0)
        out.append((i, link.length, np.asarray(tip, dtype=float)))
    return out


def _chain(arm: Arm, theta: Array) -> tuple[Array, Array]:
    """The joints' positions p (..., n, 2) [m] and the links' unit vectors e (..., n, 2)."""
    phi = np.cumsum(theta, axis=-1)
    e = np.stack((np.cos(phi), np.sin(phi)), axis=-1)
    steps = np.array([link.length for link in arm.links])[:, None] * e
    return _inboard_sum(steps), e


def _inboard_sum(steps: Array) -> Array:
    """Row i = the sum of rows 0 .. i-1 of ``steps`` (..., n, 2); row 0 is zero."""
    zero = np.zeros((*steps.shape[:-2], 1, 2))
    return np.concatenate((zero, np.cumsum(steps[..., :-1, :], axis=-2)), axis=-2)


def _levers(p: Array, e: Array, link: int, s: float) -> Array:
    """Levers x - p_j (..., link + 1, 2) [m], j <= link, of the point x at ``s`` on ``link``."""
    x = p[..., link, :] + s * e[..., link, :]
    return x[..., None, :] - p[..., : link + 1, :]


def mass_matrix(arm: Arm, theta: ArrayLike, payload_mass: ArrayLike = 0.0) -> Array:
    """H(theta) of eq. (1), joints base outwards.

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n).
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).

    Returns:
        H [kg m^2], shape (..., n, n), symmetric positive definite.
    """
    theta = _angles(arm, theta)
    p, e = _chain(arm, theta)
    h = np.zeros((*theta.shape, arm.n))
    for i, s, m in _point_masses(arm, payload_mass):
        d = _levers(p, e, i, s)
        h[..., : i + 1, : i + 1] += m[..., None, None] * (d @ np.swapaxes(d, -1, -2))
    for i, link in enumerate(arm.links):
        h[..., : i + 1, : i + 1] += link.inertia
    return h


def bias(arm: Arm, theta: ArrayLike, thetad: ArrayLike, payload_mass: ArrayLike = 0.0) -> Array:
    """C(theta, theta') of eq. (1): Coriolis, centripetal and (vertical arm) gravity.

    Newton-Euler at theta'' = 0 (module docstring): a point on link i at s from its joint
    accelerates by a = -sum_{k<i} l_k phi_k'^2 e_k - s phi_i'^2 e_i and needs the force
    m (a - g); joint j carries the moment (x - p_j) x m (a - g) of each point outboard.

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n).
        thetad: Joint rates [rad/s], shape (..., n) (broadcast with ``theta``).
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).

    Returns:
        C [N m], shape (..., n): H theta'' + C = tau.
    """
    theta, thetad = np.broadcast_arrays(_angles(arm, theta), _angles(arm, thetad))
    p, e = _chain(arm, theta)
    spin2 = np.cumsum(thetad, axis=-1)[..., None] ** 2  # phi'^2, (..., n, 1)
    lengths = np.array([link.length for link in arm.links])[:, None]
    joint_acc = _inboard_sum(-lengths * spin2 * e)  # the joints' accelerations (..., n, 2)
    g = np.array([0.0, -GRAVITY if arm.plane == "vertical" else 0.0])
    c = np.zeros(theta.shape)
    for i, s, m in _point_masses(arm, payload_mass):
        acc = joint_acc[..., i, :] - s * spin2[..., i, :] * e[..., i, :]
        force = m[..., None] * (acc - g)  # (..., 2) [N]
        d = _levers(p, e, i, s)
        c[..., : i + 1] += d[..., 0] * force[..., None, 1] - d[..., 1] * force[..., None, 0]
    return c


def gravity(arm: Arm, theta: ArrayLike, payload_mass: ArrayLike = 0.0) -> Array:
    """The gravity torques of eq. (1)'s C [N m], shape (..., n): zero for a horizontal arm.

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n).
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).
    """
    theta = _angles(arm, theta)
    return bias(arm, theta, np.zeros_like(theta), payload_mass)


def _permuted(arm: Arm, h: Array, c: Array) -> tuple[Array, Array]:
    """H (..., n, n) and C (..., n) with rows and columns in :func:`order`."""
    index = np.array(order(arm))
    return h[..., index[:, None], index[None, :]], c[..., index]


def partition(
    arm: Arm, theta: ArrayLike, thetad: ArrayLike, payload_mass: ArrayLike = 0.0
) -> Blocks:
    """H11, H12, H21, H22, C1, C2 of eqs. (3)-(4) (:class:`Blocks`), theta = [z; q_act; q_pas].

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n), base outwards.
        thetad: Joint rates [rad/s], shape (..., n), base outwards.
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).
    """
    h, c = _permuted(
        arm, mass_matrix(arm, theta, payload_mass), bias(arm, theta, thetad, payload_mass)
    )
    r, k = arm.r, arm.n - arm.r
    return Blocks(
        h[..., :r, :k], h[..., :r, k:], h[..., r:, :k], h[..., r:, k:], c[..., :r], c[..., r:]
    )


def reduced(
    arm: Arm, theta: ArrayLike, thetad: ArrayLike, payload_mass: ArrayLike = 0.0
) -> tuple[Array, Array]:
    """The passive joints released, eqs. (5)-(10): q'' = f + b u.

    q = [q_act; q_pas] (``arm.act_index + arm.passive_index``) and u = tau_1, the torques
    of the motor joints [z; q_act] (``arm.steer_index + arm.act_index``); the passive
    joints' torques are zero (brakes released, eq. (5)).  Eq. (10) has b = H~^-1 and
    f = -H~^-1 C~ with H~ = H12 - H11 H21^-1 H22 and C~ = C1 - H11 H21^-1 C2 (eq. (9)).

    Computed without inverting H21: H [z''; q''] = [u; 0] - C is solved (in eq. (2)'s
    order) for u = the unit vectors and for u = 0, and b, f are the q rows.  By the Schur
    complement this is H~^-1 and -H~^-1 C~ exactly where H21 is non-singular, and
    |det b| = |det H21| / det H, so b is singular exactly where H21 is: there the passive
    joints cannot be steered in some direction, and b, f stay finite (H is positive
    definite) as ``twin.plant.dynamics.reduced`` gives b = 0 for the paper's arm at H21 = 0
    (|q_pas| about 120.8 deg for Table 1).  :func:`h21_sigma_min` measures the distance.

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n), base outwards.
        thetad: Joint rates [rad/s], shape (..., n), base outwards.
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).

    Returns:
        (f [rad/s^2] of shape (..., r), b [rad/(s^2 N m)] of shape (..., r, r)).
    """
    h, c = _permuted(
        arm, mass_matrix(arm, theta, payload_mass), bias(arm, theta, thetad, payload_mass)
    )
    n, r = arm.n, arm.r
    units = np.broadcast_to(np.eye(n, r), (*h.shape[:-1], r))
    x = np.linalg.solve(h, np.concatenate((units, -c[..., None]), axis=-1))
    return x[..., n - r :, r], x[..., n - r :, :r]


def h21_sigma_min(arm: Arm, theta: ArrayLike, payload_mass: ArrayLike = 0.0) -> Array:
    """The smallest singular value of H21 [kg m^2], shape (...): 0 where it is singular.

    For the paper's arm |H21| = |m2 l1 lc2 cos q + m2 lc2^2 + I2|.

    Args:
        arm: The description.
        theta: Joint angles [rad], shape (..., n), base outwards.
        payload_mass: Payload at the payload link's tip [kg], a float or shape (...).
    """
    index = np.array(order(arm))
    rows, cols = index[arm.r :, None], index[None, : arm.n - arm.r]
    h21 = mass_matrix(arm, theta, payload_mass)[..., rows, cols]
    return np.linalg.svd(h21, compute_uv=False)[..., -1]
