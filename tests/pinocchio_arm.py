"""An independent rigid-body model of a described arm: pinocchio (``pin`` on PyPI, test extra).

Built from the :class:`twin.plant.arm.Arm` alone, with none of ``twin.plant.chain``'s
formulas: one revolute-Z joint per joint, each placed at the previous link's far end
(l_{i-1} along its x axis); link i's body appended to joint i as a spatial inertia
(mass, centre of mass at (com, 0, 0), rotational inertia about it with ``inertia`` about z);
the tip mass, and the payload on the payload link, as point masses (zero rotational inertia)
at (length, 0, 0).  Gravity (0, -9.81, 0) for a vertical arm; a horizontal arm keeps
pinocchio's (0, 0, -9.81), normal to the plane, which no hinge about z feels.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from twin.plant.arm import GRAVITY, Arm


def _point(mass: float, x: float) -> pin.Inertia:
    """A point mass [kg] at (x, 0, 0) [m] of its joint's frame."""
    return pin.Inertia(mass, np.array([x, 0.0, 0.0]), np.zeros((3, 3)))


def build(arm: Arm, payload_mass: float = 0.0) -> pin.Model:
    """The pinocchio model of ``arm`` with ``payload_mass`` [kg] at the payload link's tip."""
    model = pin.Model()
    parent, offset = 0, 0.0
    for i, (joint, link) in enumerate(zip(arm.joints, arm.links, strict=True)):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, joint.name)
        # A thin plate in the plane: Ixx + Iyy = Izz (physically consistent); only Izz acts.
        rotational = np.diag([link.inertia / 2, link.inertia / 2, link.inertia])
        com = np.array([link.com, 0.0, 0.0])
        model.appendBodyToJoint(parent, pin.Inertia(link.mass, com, rotational), pin.SE3.Identity())
        tip = link.tip_mass + (payload_mass if i == arm.payload_link else 0.0)
        model.appendBodyToJoint(parent, _point(tip, link.length), pin.SE3.Identity())
        offset = link.length
    if arm.plane == "vertical":
        model.gravity.linear = np.array([0.0, -GRAVITY, 0.0])
    return model


def mass_and_bias(model: pin.Model, theta: np.ndarray, thetad: np.ndarray) -> tuple:
    """Pinocchio's H (crba, symmetrised) (B, n, n) and C (rnea at zero acceleration) (B, n).

    Args:
        model: From :func:`build`.
        theta: Joint angles [rad], shape (B, n).
        thetad: Joint rates [rad/s], shape (B, n).
    """
    data = model.createData()
    zero = np.zeros(model.nv)
    h, c = np.empty((*theta.shape, model.nv)), np.empty(theta.shape)
    for k in range(theta.shape[0]):
        upper = np.triu(pin.crba(model, data, theta[k]))
        h[k] = upper + np.triu(upper, 1).T
        c[k] = pin.rnea(model, data, theta[k], thetad[k], zero)
    return h, c


def forward(model: pin.Model, theta: np.ndarray, thetad: np.ndarray, tau: np.ndarray):
    """Pinocchio's forward dynamics (ABA) theta'' [rad/s^2], shape (B, n), for tau (B, n)."""
    data = model.createData()
    return np.array(
        [pin.aba(model, data, theta[k], thetad[k], tau[k]) for k in range(theta.shape[0])]
    )
