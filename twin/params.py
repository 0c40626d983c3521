"""Physical parameters of the arm, read from the compiled MJCF (the one source of truth).

The analytic model (``twin.dynamics``) and every controller take an :class:`ArmParams`.
Nobody types Table 1 a second time: :func:`arm_params` reads masses, inertias and lengths
from an ``mujoco.MjModel`` by element name.  A payload body attached to link 2 is folded
into effective link-2 parameters (mass, centre of mass, inertia about it), so eq. (37)
keeps its form with a payload on.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

RAD_PER_S_TO_RPM = 60.0 / (2.0 * np.pi)


@dataclasses.dataclass(frozen=True)
class ArmParams:
    """Planar two-link parameters in the notation of Table 1 (SI units).

    Attributes:
        m1: Link-1 mass [kg].
        m2: Link-2 mass [kg] (effective: includes any payload).
        m3: Brake mass at the elbow, carried by link 1 [kg].
        I1: Link-1 inertia about its centre of mass, vertical axis [kg m^2].
        I2: Link-2 inertia about its centre of mass [kg m^2] (effective, with payload).
        l1: Link-1 length, shoulder to elbow [m].
        lc1: Shoulder to link-1 centre of mass [m].
        l2: Link-2 length, elbow to tip [m].
        lc2: Elbow to link-2 centre of mass [m] (effective, with payload).
    """

    m1: float
    m2: float
    m3: float
    I1: float
    I2: float
    l1: float
    lc1: float
    l2: float
    lc2: float

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"ArmParams.{field.name} must be finite and >= 0, got {value!r}")

    @property
    def coupling(self) -> float:
        """m2 l1 lc2, the amplitude of the cos q / sin q coupling terms [kg m^2]."""
        return self.m2 * self.l1 * self.lc2

    @property
    def h22(self) -> float:
        """H22 = m2 lc2^2 + I2, constant [kg m^2]."""
        return self.m2 * self.lc2**2 + self.I2

    @property
    def h11_const(self) -> float:
        """The q-independent part of H11 [kg m^2]."""
        return (
            self.m1 * self.lc1**2
            + self.I1
            + self.m2 * (self.l1**2 + self.lc2**2)
            + self.I2
            + self.m3 * self.l1**2
        )

    @property
    def singular_angle(self) -> float:
        """|q| [rad] where H21 = 0 and the passive joint loses controllability (b -> 0).

        Returns ``nan`` if H21 never vanishes (coupling smaller than H22).
        """
        ratio = -self.h22 / self.coupling if self.coupling > 0 else -np.inf
        return float(np.arccos(ratio)) if -1.0 <= ratio <= 1.0 else float("nan")


def _planar_izz(model: mujoco.MjModel, body_id: int) -> float:
    """Inertia of a body about the vertical axis through its centre of mass [kg m^2]."""
    quat = model.body_iquat[body_id]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    inertia = rot @ np.diag(model.body_inertia[body_id]) @ rot.T
    return float(inertia[2, 2])


def arm_params(model: mujoco.MjModel) -> ArmParams:
    """Reads :class:`ArmParams` from a compiled arm model by element name.

    Link 2 and the ``payload`` body (welded to link 2) are combined into one effective
    rigid link: mass m2 + mp, centre of mass on the link axis, inertia by the parallel-axis
    theorem.  With the default payload of 0 kg this returns Table 1 exactly.

    Args:
        model: A model compiled from ``models/passive_arm.xml`` (or the scene).

    Returns:
        The arm's parameters.

    Raises:
        ValueError: The model lacks one of the named elements, or the payload sits off
            link 2's axis (the planar model of eq. (37) needs it on the axis).
    """

    def body(name: str) -> int:
        idx = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if idx < 0:
            raise ValueError(f"model has no body named {name!r}")
        return idx

    link1, brake, link2, payload = (
        body("link1"),
        body("brake_housing"),
        body("link2"),
        body("payload"),
    )
    l1 = float(np.hypot(*model.body_pos[link2][:2]))
    m2_link = float(model.body_mass[link2])
    c2_link = model.body_ipos[link2][:2]
    mp = float(model.body_mass[payload])
    cp = model.body_pos[payload][:2] + model.body_ipos[payload][:2]
    if abs(c2_link[1]) > 1e-12 or abs(cp[1]) > 1e-12:
        raise ValueError("link-2 and payload centres of mass must lie on link 2's x axis")
    m2 = m2_link + mp
    lc2 = float((m2_link * c2_link[0] + mp * cp[0]) / m2)
    i2 = (
        _planar_izz(model, link2)
        + m2_link * (c2_link[0] - lc2) ** 2
        + _planar_izz(model, payload)
        + mp * (cp[0] - lc2) ** 2
    )
    return ArmParams(
        m1=float(model.body_mass[link1]),
        m2=m2,
        m3=float(model.body_mass[brake]),
        I1=_planar_izz(model, link1),
        I2=float(i2),
        l1=l1,
        lc1=float(model.body_ipos[link1][0]),
        l2=float(model.body_pos[payload][0]),
        lc2=lc2,
    )
