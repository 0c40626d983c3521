"""The controllers' nominal model, Table 1, without MuJoCo: ``NOMINAL`` (numpy only).

A controller designed on the paper's model needs Table 1 and eqs. (37)-(39), not the
simulator.  This module reads Table 1 from the paper's arm description ``models/paper.toml``
(the one source of every number: ``twin.plant.arm.paper_arm``, no MuJoCo, no XML), and
combines link 2 with its (empty) payload by the same formula as
``twin.plant.mjcf.arm_params`` on the compiled model, so both readers agree to the last bit
(tested).  The payload is never part of the nominal model: the payload scenario tests a
plant the controller was not designed for.

Example (inside a controller; ``obs`` is the :class:`twin.controllers.base.Observation`)::

    from twin.plant.dynamics import mass_matrix, reduced
    from twin.plant.nominal import NOMINAL

    f, b = reduced(NOMINAL, obs.q, obs.zd, obs.qd)   # eq. (39): q'' = f + b u
    h11, h12, h22 = mass_matrix(NOMINAL, obs.q)      # eq. (37)
"""

from __future__ import annotations

import functools

from twin.plant.arm import Arm, paper_arm
from twin.plant.params import ArmParams, combine_link


def read_params(arm: Arm | None = None) -> ArmParams:
    """Table 1 as written in a two-link description (no payload), without MuJoCo.

    Args:
        arm: A two-link description (default: the paper's arm).

    Raises:
        ValueError: The arm does not have two links.
    """
    arm = arm or paper_arm()
    if arm.n != 2:
        raise ValueError(f"arm {arm.name!r}: the nominal model takes two links, not {arm.n}")
    one, two = arm.links
    m2, lc2, i2 = combine_link(two.mass, two.com, two.inertia, 0.0, two.length, 0.0)
    return ArmParams(
        m1=one.mass,
        m2=m2,
        m3=one.tip_mass,
        I1=one.inertia,
        I2=i2,
        l1=one.length,
        lc1=one.com,
        l2=two.length,
        lc2=lc2,
    )


def read_shoulder_range() -> tuple[float, float]:
    """The shoulder's sweep (the paper's joint ``shoulder``'s range) [rad], without MuJoCo."""
    low, high = paper_arm().joints[0].range
    return low, high


def read_rated_torque() -> float:
    """The paper's motor's rated joint torque (the description's ``rated_torque``) [N m]."""
    return paper_arm().joints[0].rated_torque


@functools.cache
def nominal_params() -> ArmParams:
    """The nominal parameters (read once per process)."""
    return read_params()


#: The controllers' model: Table 1 exactly (m1, m2, m3, I1, I2, l1, lc1, l2, lc2).
NOMINAL: ArmParams = nominal_params()
#: The shoulder's sweep (lower, upper) [rad], Sec V.A's "approximately 210 deg".
SHOULDER_RANGE: tuple[float, float] = read_shoulder_range()
