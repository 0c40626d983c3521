"""Builds the MuJoCo model of an arm for a :class:`PlantConfig`, and resolves names once.

The generator (``twin.plant.generate``: the description ``models/paper.toml`` for the paper's
arm, whose output is ``models/passive_arm.xml``) makes the model; this module only applies
the config's overrides (timestep, payload, friction, link factors) to its ``mujoco.MjSpec``
and looks up every element the twin uses by its name.
"""

from __future__ import annotations

import dataclasses
import warnings

import mujoco
import numpy as np

from twin.plant.arm import Arm, Joint, paper_arm
from twin.plant.config import PlantConfig
from twin.plant.generate import arm_spec
from twin.plant.params import ArmParams, combine_link


@dataclasses.dataclass(frozen=True)
class Handles:
    """Indices of the named elements of an arm's model, resolved once per model.

    Joints are in the arm's order (base outwards), motors and brakes in the order of their
    joints (``twin.plant.arm.Arm.motor_index`` and ``brake_index``).

    Attributes:
        qpos: (n,) qpos address of each joint.
        dof: (n,) dof address of each joint.
        motors: (r,) actuator id of each motor joint's motor.
        brakes: (nb,) equality id of each braked passive joint's brake.
        payload: Body id of ``payload``.
        gears: (r,) transmission gear of each motor (joint torque per unit ctrl).
        ctrl_maxes: (r,) upper end of each motor's ctrlrange [N m at the motor shaft].
        ranges: (n,) (lower, upper) limits of each joint [rad], or None (no stops).
        z_index: The joint the paper's ``z`` names (the first steering joint).
        q_index: The joint the paper's ``q`` names (the first passive joint).

    The paper's names (``z_qpos``, ``q_dof``, ``motor``, ``brake``, ``gear``, ...) are
    properties on these: the shoulder and the elbow on the paper's arm.
    """

    qpos: tuple[int, ...]
    dof: tuple[int, ...]
    motors: tuple[int, ...]
    brakes: tuple[int, ...]
    payload: int
    gears: tuple[float, ...]
    ctrl_maxes: tuple[float, ...]
    ranges: tuple[tuple[float, float] | None, ...]
    z_index: int = 0
    q_index: int = 1

    @property
    def z_qpos(self) -> int:
        """Qpos address of the paper's z joint (the shoulder)."""
        return self.qpos[self.z_index]

    @property
    def q_qpos(self) -> int:
        """Qpos address of the paper's q joint (the elbow)."""
        return self.qpos[self.q_index]

    @property
    def z_dof(self) -> int:
        """Dof address of the shoulder."""
        return self.dof[self.z_index]

    @property
    def q_dof(self) -> int:
        """Dof address of the elbow."""
        return self.dof[self.q_index]

    @property
    def motor(self) -> int:
        """Actuator id of the first motor (the paper's ``motor``)."""
        return self.motors[0]

    @property
    def brake(self) -> int:
        """Equality id of the first brake (the paper's ``brake``)."""
        return self.brakes[0]

    @property
    def gear(self) -> float:
        """Gear of the first motor."""
        return self.gears[0]

    @property
    def ctrl_max(self) -> float:
        """Ctrlrange end of the first motor [N m at the motor shaft]."""
        return self.ctrl_maxes[0]

    @property
    def z_range(self) -> tuple[float, float]:
        """(lower, upper) limits of the shoulder [rad] (infinite: no stops)."""
        return self.ranges[self.z_index] or (-np.inf, np.inf)

    @property
    def torque_max(self) -> float:
        """Rated torque at the shoulder, gear * ctrl_max [N m]."""
        return self.gear * self.ctrl_max

    @property
    def torque_maxes(self) -> tuple[float, ...]:
        """(r,) rated joint torque of each motor, gear * ctrl_max [N m]."""
        return tuple(g * c for g, c in zip(self.gears, self.ctrl_maxes, strict=True))


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise ValueError(f"model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return idx


def joint_address(model: mujoco.MjModel, name: str) -> tuple[int, int]:
    """(qpos address, dof address) of a joint given by name.

    Raises:
        ValueError: No joint has that name (lists the allowed names).
    """
    idx = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if idx < 0:
        known = ", ".join(model.joint(i).name for i in range(model.njnt))
        raise ValueError(f"unknown joint name {name!r}; allowed: {known}")
    return int(model.jnt_qposadr[idx]), int(model.jnt_dofadr[idx])


def resolve(model: mujoco.MjModel, arm: Arm | None = None) -> Handles:
    """Resolves the twin's named elements of ``arm`` (default: the paper's) in ``model``.

    Raises:
        ValueError: An element the twin needs is missing.
    """
    arm = arm or paper_arm()
    obj = mujoco.mjtObj
    address = [joint_address(model, name) for name in arm.names]
    ranges = []
    for name in arm.names:
        j = _id(model, obj.mjOBJ_JOINT, name)
        lo, hi = (float(x) for x in model.jnt_range[j])
        ranges.append((lo, hi) if lo < hi else None)  # as compiled, also with stops off
    joints = arm.joints
    motors = tuple(_id(model, obj.mjOBJ_ACTUATOR, joints[i].motor_name) for i in arm.motor_index)
    brakes = tuple(_id(model, obj.mjOBJ_EQUALITY, joints[i].brake_name) for i in arm.brake_index)
    return Handles(
        qpos=tuple(a for a, _ in address),
        dof=tuple(d for _, d in address),
        motors=motors,
        brakes=brakes,
        payload=_id(model, obj.mjOBJ_BODY, "payload"),
        gears=tuple(float(model.actuator_gear[m][0]) for m in motors),
        ctrl_maxes=tuple(float(model.actuator_ctrlrange[m][1]) for m in motors),
        ranges=tuple(ranges),
        z_index=arm.steer_index[0],
        q_index=arm.passive_index[0],
    )


def build_model(
    config: PlantConfig | None = None, *, arm: Arm | None = None, joint_limits: bool = True
) -> mujoco.MjModel:
    """Compiles an arm for ``config``: the generator's spec (one path for every arm), overridden.

    Applies: timestep = 1 / (sample_rate * substeps); the factors on link 1's and link 2's
    masses, inertias and centre-of-mass distances; payload mass and distance; every motor
    joint's friction (the description's values, the config's where set, or zero when
    friction is off).

    Args:
        config: Plant options (default: realistic ``PlantConfig()``).
        arm: The description (default: the paper's arm, ``models/paper.toml``).
        joint_limits: Keep the joints' stops (False: free rotation, for conservation tests
            that run longer than the sweep allows).

    Returns:
        The compiled model.

    Raises:
        ValueError: Invalid config values (MuJoCo warns or refuses to compile).
    """
    config = config or PlantConfig()
    arm = arm or paper_arm()
    spec = arm_spec(arm)
    spec.option.timestep = config.timestep
    _check_parts(config, arm)
    for joint in arm.joints:
        _override_joint(spec.joint(joint.name), joint, config, joint_limits)
    _scale_links(spec, config, arm.n)
    payload = spec.body("payload")
    if config.payload_distance is not None:
        payload.pos = [config.payload_distance, 0.0, payload.pos[2]]
    if config.payload_mass > 0.0:
        payload.explicitinertial = True
        payload.mass = config.payload_mass
        payload.ipos = [0.0, 0.0, 0.0]
        payload.inertia = [0.0, 0.0, 0.0]  # a point mass: Sec V.D gives no distribution
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = spec.compile()
        except Exception as exc:
            raise ValueError(f"arm {arm.name!r} does not compile: {exc}") from exc
    if caught:  # e.g. a singular inertia: the run would be nonsense, refuse the parameters
        text = str(caught[0].message).split(". Check model")[0]
        raise ValueError(
            f"the plant parameters make MuJoCo warn: {text} (payload "
            f"{config.payload_mass:g} kg, distance {config.payload_distance})"
        )
    return model


def _check_parts(config: PlantConfig, arm: Arm) -> None:
    """The config's per-link factors and per-joint frictions name links and motors of ``arm``.

    Raises:
        ValueError: ``parameter link4.mass_scale: arm 'paper' has links 1..2`` (one line).
    """
    for key, _ in config.link_scales:
        i = int(key.split(".")[0].removeprefix("link"))
        if i > arm.n:
            raise ValueError(f"parameter {key}: arm {arm.name!r} has links 1..{arm.n}")
    motors = [arm.names[i] for i in arm.motor_index]
    for key, _ in config.joint_friction:
        joint = key.split(".")[0]
        if joint not in motors:
            raise ValueError(
                f"parameter {key}: arm {arm.name!r} has no motor joint {joint!r} "
                f"(its motors: {', '.join(motors)}; a passive joint has no drive friction)"
            )


def _override_joint(
    hinge: mujoco.MjsJoint, joint: Joint, config: PlantConfig, joint_limits: bool
) -> None:
    """The config's changes to one joint: stops off, a motor joint's friction."""
    if not joint_limits:
        hinge.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    if not joint.is_motor:
        return
    if not config.use_friction:
        hinge.damping = [0.0, 0.0, 0.0]  # MuJoCo 4: damping is a polynomial (linear, ...)
        hinge.frictionloss = 0.0
    else:
        viscous = config.friction_of(joint.name, "friction_viscous")
        coulomb = config.friction_of(joint.name, "friction_coulomb")
        if viscous is not None:
            hinge.damping = [viscous, 0.0, 0.0]
        if coulomb is not None:
            hinge.frictionloss = coulomb


def shoulder_friction(config: PlantConfig | None = None) -> tuple[float, float]:
    """The shoulder's (viscous [N m s/rad], Coulomb [N m]) friction the model compiles with.

    The one reader of the MJCF's ``damping`` and ``frictionloss`` (after the config's
    overrides: its own values where set, zero with friction off).

    Args:
        config: Plant options (default: realistic ``PlantConfig()``, the MJCF's values).
    """
    model = build_model(config)
    dof = resolve(model).z_dof
    return float(model.dof_damping[dof]), float(model.dof_frictionloss[dof])


def _scale_links(spec: mujoco.MjSpec, config: PlantConfig, n_links: int) -> None:
    """Applies the config's factors on each link's mass, inertia and centre-of-mass distance."""
    for n in range(1, n_links + 1):
        name = f"link{n}"
        m, i, lc = (config.link_factor(n, kind) for kind in ("mass", "inertia", "com"))
        if (m, i, lc) == (1.0, 1.0, 1.0):
            continue
        body = spec.body(name)
        if body is None:
            raise ValueError(f"model has no body named {name!r}")
        body.mass = body.mass * m
        body.inertia = [x * i for x in body.inertia]
        body.ipos = [body.ipos[0] * lc, body.ipos[1], body.ipos[2]]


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
        model: The paper's compiled model (``build_model``, or ``models/passive_arm.xml``).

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
    c2_link = model.body_ipos[link2][:2]
    cp = model.body_pos[payload][:2] + model.body_ipos[payload][:2]
    if abs(c2_link[1]) > 1e-12 or abs(cp[1]) > 1e-12:
        raise ValueError("link-2 and payload centres of mass must lie on link 2's x axis")
    m2, lc2, i2 = combine_link(
        float(model.body_mass[link2]),
        float(c2_link[0]),
        _planar_izz(model, link2),
        float(model.body_mass[payload]),
        float(cp[0]),
        _planar_izz(model, payload),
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
