"""The controllers' nominal model, Table 1, without MuJoCo: ``NOMINAL`` (numpy only).

A controller designed on the paper's model needs Table 1 and eqs. (37)-(39), not the
simulator.  This module reads the same numbers as ``twin.plant.mjcf.arm_params`` from the
text of ``models/passive_arm.xml`` (the one source of every physical parameter) with the
standard library's XML parser, and combines link 2 with its (empty) payload by the same
formula, so both readers agree to the last bit (tested).  The payload is never part of
the nominal model: the payload scenario tests a plant the controller was not designed for.

Example (inside a controller; ``obs`` is the :class:`twin.controllers.base.Observation`)::

    from twin.plant.dynamics import mass_matrix, reduced
    from twin.plant.nominal import NOMINAL

    f, b = reduced(NOMINAL, obs.q, obs.zd, obs.qd)   # eq. (39): q'' = f + b u
    h11, h12, h22 = mass_matrix(NOMINAL, obs.q)      # eq. (37)
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

from twin.models import ROBOT_XML
from twin.plant.params import ArmParams, combine_link

_UNSUPPORTED = ("quat", "euler", "axisangle", "xyaxes", "zaxis", "fullinertia")


def _vector(element: ET.Element, attr: str, default: str) -> list[float]:
    return [float(x) for x in element.get(attr, default).split()]


def _body(root: ET.Element, name: str) -> ET.Element:
    for body in root.iter("body"):
        if body.get("name") == name:
            return body
    raise ValueError(f"{ROBOT_XML.name} has no body named {name!r}")


def _inertial(root: ET.Element, name: str) -> tuple[float, list[float], float]:
    """(mass [kg], centre of mass in the body frame [m], vertical inertia [kg m^2])."""
    inertial = _body(root, name).find("inertial")
    if inertial is None:
        return 0.0, [0.0, 0.0, 0.0], 0.0
    odd = [a for a in _UNSUPPORTED if a in inertial.attrib]
    if odd:
        raise ValueError(f"body {name!r}: the nominal reader takes diaginertia only, not {odd}")
    return (
        float(inertial.get("mass", "0")),
        _vector(inertial, "pos", "0 0 0"),
        _vector(inertial, "diaginertia", "0 0 0")[2],
    )


def read_params(path: Path = ROBOT_XML) -> ArmParams:
    """Table 1 as written in the robot MJCF (no payload), without MuJoCo.

    Raises:
        ValueError: A named body is missing or its inertial is not axis-aligned.
    """
    root = ET.parse(path).getroot()
    m1, c1, i1 = _inertial(root, "link1")
    m3, _, _ = _inertial(root, "brake_housing")
    m2_link, c2, i2_link = _inertial(root, "link2")
    elbow = _vector(_body(root, "link2"), "pos", "0 0 0")
    tip = _vector(_body(root, "payload"), "pos", "0 0 0")
    mp, cp, ip = _inertial(root, "payload")
    m2, lc2, i2 = combine_link(m2_link, c2[0], i2_link, mp, tip[0] + cp[0], ip)
    return ArmParams(
        m1=m1, m2=m2, m3=m3, I1=i1, I2=i2, l1=float(elbow[0]), lc1=c1[0], l2=tip[0], lc2=lc2
    )


def read_shoulder_range(path: Path = ROBOT_XML) -> tuple[float, float]:
    """The shoulder's sweep (the joint ``shoulder``'s range) [rad], without MuJoCo."""
    for joint in ET.parse(path).getroot().iter("joint"):
        if joint.get("name") == "shoulder":
            low, high = _vector(joint, "range", "nan nan")
            return low, high
    raise ValueError(f"{path.name} has no joint named 'shoulder'")


def read_rated_torque(path: Path = ROBOT_XML) -> float:
    """The motor's rated joint torque, gear x ctrlrange's end [N m], without MuJoCo."""
    for motor in ET.parse(path).getroot().iter("motor"):
        if motor.get("name") == "motor":
            return _vector(motor, "gear", "1")[0] * _vector(motor, "ctrlrange", "nan nan")[1]
    raise ValueError(f"{path.name} has no motor named 'motor'")


@functools.cache
def nominal_params() -> ArmParams:
    """The nominal parameters (read once per process)."""
    return read_params()


#: The controllers' model: Table 1 exactly (m1, m2, m3, I1, I2, l1, lc1, l2, lc2).
NOMINAL: ArmParams = nominal_params()
#: The shoulder's sweep (lower, upper) [rad], Sec V.A's "approximately 210 deg".
SHOULDER_RANGE: tuple[float, float] = read_shoulder_range()
