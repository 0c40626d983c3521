"""Physical parameters of the arm in the paper's notation (numpy only, no mujoco).

The analytic model (``twin.plant.dynamics``) and every controller take an :class:`ArmParams`.
Nobody types Table 1 a second time: it is in ``models/paper.toml`` only;
``twin.plant.mjcf.arm_params`` reads masses, inertias and lengths from the model compiled
from it, by element name, and ``twin.plant.nominal`` from the description itself.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np


@dataclasses.dataclass(frozen=True)
class ArmParams:
    """Planar two-link parameters in the notation of Table 1 (SI units).

    Fields are floats for one arm, or arrays of shape (B,) for a batch (``stack_params``).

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
            value = np.asarray(getattr(self, field.name))
            if not np.all(np.isfinite(value)) or np.any(value < 0.0):
                raise ValueError(f"ArmParams.{field.name} must be finite and >= 0, got {value!r}")

    @functools.cached_property
    def coupling(self) -> float:
        """m2 l1 lc2, the amplitude of the cos q / sin q coupling terms [kg m^2]."""
        return self.m2 * self.l1 * self.lc2

    @functools.cached_property
    def h22(self) -> float:
        """H22 = m2 lc2^2 + I2, constant [kg m^2]."""
        return self.m2 * self.lc2**2 + self.I2

    @functools.cached_property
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
        """|q| [rad] where H21 = 0 and the elbow loses controllability (b -> 0).

        Returns ``nan`` if H21 never vanishes (coupling smaller than H22).
        """
        ratio = -self.h22 / self.coupling if self.coupling > 0 else -np.inf
        return float(np.arccos(ratio)) if -1.0 <= ratio <= 1.0 else float("nan")


def stack_params(params: list[ArmParams]) -> ArmParams:
    """One ArmParams whose fields are arrays of shape (B,): a batch of arms.

    Every function of ``twin.plant.dynamics`` broadcasts over it, variant by variant.
    """
    names = [f.name for f in dataclasses.fields(ArmParams)]
    return ArmParams(**{n: np.array([getattr(p, n) for p in params]) for n in names})


def combine_link(
    m_link: float,
    c_link: float,
    i_link: float,
    m_payload: float,
    c_payload: float,
    i_payload: float,
) -> tuple[float, float, float]:
    """Link 2 and its payload as one rigid link: (mass [kg], lc2 [m], I2 about its CoM [kg m^2]).

    The two centres of mass lie on link 2's axis at ``c_link`` and ``c_payload`` [m] from the
    elbow; ``i_*`` are the inertias about each body's own centre of mass (vertical axis).
    Both readers of Table 1 (the compiled model and the description) use this one formula,
    so they agree to the last bit.
    """
    m = m_link + m_payload
    lc = (m_link * c_link + m_payload * c_payload) / m
    inertia = i_link + m_link * (c_link - lc) ** 2 + i_payload + m_payload * (c_payload - lc) ** 2
    return m, lc, inertia
