"""Analytic dynamics of the paper, eqs. (37)-(39), as pure functions of numpy arrays.

Notation: z is the active (shoulder) angle, q the passive (elbow) angle, u = tau_1 the
shoulder torque.  Every function takes arrays of any common broadcast shape (a leading
batch axis is the usual case) and returns arrays of that shape; nothing assumes a scalar.

    [H11 H12] [z'']   [C1]   [tau_1]
    [H21 H22] [q''] + [C2] = [  0  ]                                      (37)

    H11 = m1 lc1^2 + I1 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q) + I2 + m3 l1^2
    H22 = m2 lc2^2 + I2,   H12 = H21 = m2 l1 lc2 cos q + m2 lc2^2 + I2
    h = m2 l1 lc2 sin q,   C1 = -2 h z' q' - h q'^2,   C2 = h z'^2

    z'' = -(H22 / H21) q'' - (h / H21) z'^2                                (38)
    q'' = f + b u,  b = [H12 - H11 H22 / H21]^-1,
          f = b (H11 h z'^2 / H21 + 2 h z' q' + h q'^2)                    (39)

b -> 0 where H21 -> 0 (|q| near 120.8 deg for Table 1): there the elbow cannot be
steered.  :func:`reduced` is written over the common denominator H21 H12 - H11 H22 (= -det H,
never zero), so at H21 = 0 it returns b = 0 and the finite f = -h z'^2 / H22 instead of a NaN.

Eq. (39) is evaluated per sample by the controllers and the Sec IV disturbance, so it is a
compiled kernel (``twin.kernel``): :func:`reduced1` at one state, :func:`reduced_into` and
:func:`torque_per_b_into` over (B,) arrays; :func:`reduced` and :func:`torque_per_b` call the
same kernels for inputs of any shape.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kernel import kernel
from twin.plant.params import ArmParams

Array = NDArray[np.float64]


def mass_matrix(p: ArmParams, q: ArrayLike) -> tuple[Array, Array, Array]:
    """Entries of H(q), eq. (37).

    Args:
        p: Arm parameters.
        q: Passive angle [rad], shape (...).

    Returns:
        (H11, H12, H22) [kg m^2], each of shape (...); H21 = H12.
    """
    c = np.cos(q)
    h22 = np.full_like(c, p.h22)
    h12 = p.coupling * c + p.h22
    h11 = p.h11_const + 2.0 * p.coupling * c
    return h11, h12, h22


def bias(p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike) -> tuple[Array, Array]:
    """Coriolis and centripetal terms (C1, C2) of eq. (37) [N m], shape (...)."""
    h = p.coupling * np.sin(q)
    zd = np.asarray(zd, dtype=float)
    qd = np.asarray(qd, dtype=float)
    return -2.0 * h * zd * qd - h * qd**2, h * zd**2


@kernel
def entries1(a: float, h22: float, h11c: float, q: float) -> tuple:
    """(H21, H11, h) of eq. (37) at one elbow angle; the kernels of eq. (39) share them.

    The arm is the coupling a = m2 l1 lc2, H22 and H11's constant part.
    """
    ac = a * math.cos(q)
    return ac + h22, h11c + 2.0 * ac, a * math.sin(q)


@kernel
def reduced1(a: float, h22: float, h11c: float, q: float, zd: float, qd: float) -> tuple:
    """Eq. (39) at one state: (f, b) from the arm as in :func:`entries1`."""
    h21, h11, h = entries1(a, h22, h11c, q)
    den = h21 * h21 - h11 * h22  # H21 * (H12 - H11 H22 / H21) = -det H, never 0
    return h * (h11 * zd * zd + h21 * (2.0 * zd + qd) * qd) / den, h21 / den


@kernel
def reduced_into(arm: Array, q: Array, zd: Array, qd: Array, f: Array, b: Array) -> None:
    """:func:`reduced` over (B,) arrays into ``f`` and ``b`` (``arm``: (3, B), :func:`arm_rows`)."""
    for i in range(q.shape[0]):
        f[i], b[i] = reduced1(arm[0, i], arm[1, i], arm[2, i], q[i], zd[i], qd[i])


@kernel
def torque_per_b1(a: float, h22: float, h11c: float, q: float, zd: float, qd: float) -> float:
    """:func:`torque_per_b` at one state (the arm as in :func:`entries1`)."""
    h21, h11, h = entries1(a, h22, h11c, q)
    return h * (h11 * zd * zd / h21 + (2.0 * zd + qd) * qd)


@kernel
def torque_per_b_into(arm: Array, q: Array, zd: Array, qd: Array, out: Array) -> None:
    """:func:`torque_per_b` over (B,) arrays into ``out`` (``arm``: (3, B), :func:`arm_rows`)."""
    for i in range(q.shape[0]):
        out[i] = torque_per_b1(arm[0, i], arm[1, i], arm[2, i], q[i], zd[i], qd[i])


def arm_rows(p: ArmParams, size: int) -> Array:
    """The (3, B) rows (coupling m2 l1 lc2, H22, H11's constant part) the kernels read."""
    rows = [
        np.broadcast_to(np.asarray(x, dtype=float), (size,))
        for x in (p.coupling, p.h22, p.h11_const)
    ]
    return np.array(rows)


def flat_inputs(p: ArmParams, *states: ArrayLike) -> tuple[tuple[int, ...], Array, list[Array]]:
    """The broadcast shape, the (3, n) arm rows and the n-long inputs, for a kernel.

    The kernels loop over one axis; this broadcasts the arm and inputs of any shape
    together and flattens them (the caller reshapes the kernel's output to ``shape``).
    """
    arrays = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (p.coupling, p.h22, p.h11_const, *states))
    )
    flat = [np.ascontiguousarray(x).reshape(-1) for x in arrays]
    return arrays[0].shape, np.array(flat[:3]), flat[3:]


def reduced(p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike) -> tuple[Array, Array]:
    """Reduced passive-joint dynamics q'' = f + b u, eq. (39).

    Computed as b = H21 / (H21 H12 - H11 H22) and f = b * g with
    g = H11 h z'^2 / H21 + 2 h z' q' + h q'^2 written over the common denominator, so the
    result is finite at H21 = 0 (where b = 0 and f = -h z'^2 / H22).  One kernel
    (:func:`reduced1`) evaluates it, here and in the controllers' per-sample loops.

    Args:
        p: Arm parameters (floats, or (B,) arrays for a batch).
        q: Passive angle [rad], shape (...).
        zd: Active rate [rad/s], shape (...).
        qd: Passive rate [rad/s], shape (...).

    Returns:
        (f [rad/s^2], b [rad/(s^2 N m)]), each of the broadcast shape (numpy floats for
        scalar inputs).
    """
    shape, arm, (q1, zd1, qd1) = flat_inputs(p, q, zd, qd)
    f, b = np.empty(q1.size), np.empty(q1.size)
    reduced_into(arm, q1, zd1, qd1, f, b)
    return f.reshape(shape)[()], b.reshape(shape)[()]


def torque_per_b(p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike) -> Array:
    """The ratio f / b = H11 h z'^2 / H21 + 2 h z' q' + h q'^2 [N m], shape (...).

    Undefined (infinite) where H21 = 0; used by the Sec IV uncertainty torque.
    """
    shape, arm, (q1, zd1, qd1) = flat_inputs(p, q, zd, qd)
    out = np.empty(q1.size)
    torque_per_b_into(arm, q1, zd1, qd1, out)
    return out.reshape(shape)[()]


def accelerations(
    p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike, u: ArrayLike
) -> tuple[Array, Array]:
    """Solves eq. (37) with the elbow free: (z'', q'') [rad/s^2] for shoulder torque u [N m].

    Uses the 2x2 inverse of H directly (valid at H21 = 0 too).
    """
    h11, h12, h22 = mass_matrix(p, q)
    c1, c2 = bias(p, q, zd, qd)
    det = h11 * h22 - h12 * h12
    r1 = np.asarray(u, dtype=float) - c1
    r2 = -c2
    return (h22 * r1 - h12 * r2) / det, (h11 * r2 - h12 * r1) / det


def active_accel(p: ArmParams, q: ArrayLike, zd: ArrayLike, qdd: ArrayLike) -> Array:
    """Eq. (38): z'' from q'' [rad/s^2]; singular where H21 = 0."""
    _, h21, h22 = mass_matrix(p, q)
    h = p.coupling * np.sin(q)
    return -(h22 / h21) * np.asarray(qdd) - (h / h21) * np.asarray(zd) ** 2


def kinetic_energy(p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike) -> Array:
    """T = 1/2 [z' q'] H [z' q']^T [J], shape (...)."""
    h11, h12, h22 = mass_matrix(p, q)
    zd = np.asarray(zd, dtype=float)
    qd = np.asarray(qd, dtype=float)
    return 0.5 * (h11 * zd**2 + 2.0 * h12 * zd * qd + h22 * qd**2)


def shoulder_momentum(p: ArmParams, q: ArrayLike, zd: ArrayLike, qd: ArrayLike) -> Array:
    """Angular momentum about the shoulder axis, H11 z' + H12 q' [kg m^2/s], shape (...)."""
    h11, h12, _ = mass_matrix(p, q)
    return h11 * np.asarray(zd) + h12 * np.asarray(qd)


def elbow_inertia(p: ArmParams, q: ArrayLike) -> Array:
    """Inertia the elbow presents to a torque on it alone, the shoulder free [kg m^2].

    A torque T between the links (the brake's) and no shoulder torque: eliminating z''
    from eq. (37) (H11 z'' + H12 q'' + C1 = 0, H21 z'' + H22 q'' + C2 = T) gives
    (H22 - H21^2 / H11) q'' = T - C2 + (H21 / H11) C1.  The velocity terms C vanish at
    rest; the factor is det H / H11 = H22 - H21^2 / H11, less than H22 because the free
    shoulder turns back as the elbow is braked.

    Args:
        p: Arm parameters.
        q: Elbow angle [rad], shape (...).

    Returns:
        H22 - H21^2 / H11, shape (...).
    """
    h11, h12, h22 = mass_matrix(p, q)
    return h22 - h12 * h12 / h11
