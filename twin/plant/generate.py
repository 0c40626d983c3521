"""The MuJoCo model of an arm description: ``mujoco.MjSpec`` builds robot and scene from an Arm.

One generator for every arm (docs/arms.md): the paper's ``models/passive_arm.xml`` is its
output for ``models/paper.toml`` (``twin arm paper --mjcf models/passive_arm.xml``), and the
twin's ``build_model`` compiles the paper's arm through it.  Source of every number: the
description (``twin.plant.arm``); the choices below are where the paper is silent
(docs/assumptions.md), each applied to every arm the same way.

Naming (the twin finds every element by name): bodies ``base``, ``link1`` .. ``linkN`` (link i
carried by joint i), a tip-mass body ``tip_name`` at the far end of a link with
``tip_mass > 0``, ``payload`` at the payload link's tip with the site ``end_effector``; the
joints by the description's names; one ``<motor>`` per motor joint (``motor_name``); one
joint equality per braked passive joint (``brake_name``); geoms ``base_hub``,
``link<i>_geom``, ``<brake>_geom`` (a tip mass at a braked joint: its housing, drawn red) or
``<tip>_geom``, ``payload_geom``; cameras ``top`` and ``perspective``, light ``sun``, geom
``floor``.

Choices (from the hand-written MJCF of the paper's arm, kept for every arm):

* Planar dynamics: every hinge axis is z.  ``plane = "horizontal"``: gravity (0, 0, -9.81)
  is normal to the arm's plane and does no work.  ``plane = "vertical"``: gravity
  (0, -9.81, 0) lies in the arm's plane, toward -y (the scene stays as drawn: the floor is
  then the wall behind the arm).
* Links: the inertial of link i sits at (com, 0, 0) in its joint's frame with diaginertia
  (1e-6, I, I) (min(1e-6, I) first for a link lighter than that): MuJoCo needs the triangle
  inequality; only the z (normal) component enters
  the planar dynamics.  I is taken to INCLUDE a motor rotor's reflected inertia (the paper
  lists no separate rotor term), so no armature is added.  A tip mass is a point mass
  (diaginertia 0) at the link's far end.  Link i's capsule is drawn 0.04 m above link
  i - 1's (the bodies' frames all lie in the plane z = 0.5 m).
* Stops (a joint with ``range_deg``; the paper gives none): a stiff, critically damped hard
  stop, solreflimit = (timeconst 0.0004 s, dampratio 1), solimplimit =
  (0.99, 0.99, 0.001, 0.5, 2).  0.0004 s is 4.6 physics steps of 1/11600 s (MuJoCo needs
  timeconst >= 2 timesteps: with substeps = 1 it silently uses 2 x 1/2900 s).  MuJoCo
  scales the stiffness by the effective inertia: on the paper's shoulder about
  m_eff / timeconst^2 = 4.0e6 N m/rad with the elbow free (m_eff = 0.633 kg m^2), 5.4e6 with
  it locked.  Measured at the fastest hit the motor can make (full torque from the far
  stop, 43.5 rad/s, 841 J): 0.32 deg penetration, peak stop torque 1.15e5 N m, 20 % of the
  kinetic energy kept (elbow free; 1.4 % locked), no bad-qacc warning.  MuJoCo's default
  (0.02 s, 0.9/0.95) let the shoulder 16 deg through.
* Motor joints: the drive's friction is the joint's damping (viscous [N m s/rad]) and
  frictionloss (Coulomb [N m]); on the paper's arm 0.1 and 0.5 (assumptions; the twin's
  ideal configuration zeroes them).  The ``<motor>``'s ctrl is the motor-shaft torque
  [N m]: gear = the description's gear, ctrlrange = +-rated_torque / gear (the paper's
  508 oz-in = 3.5872683 N m at the shaft, x 64 = 229.5851712 N m at the joint).
* Brakes: a joint equality on the passive joint, inactive at start (polycoef 0: the twin
  writes the lock angle into its data at engagement); solref (0.002, 1) and solimp
  (0.9999, 0.9999, 0.001, 0.5, 2) make it stiff.  While the brake slips (above its holding
  torque) the twin switches the equality off and sets the joint's frictionloss to the
  kinetic torque; the joint's solreffriction (0.002, 1) / solimpfriction (0.9999, 0.9999,
  0.001, 0.5, 2) make that friction as stiff as the lock.  frictionloss is 0 otherwise: no
  friction row, so these settings change nothing while the brake holds or is released.
* Payload: a body at the payload link's tip, 0 kg by default (the paper's Sec V.D raises
  it; ``PlantConfig.payload_mass``).
* Scene: RK4 at 1/(2900 x 4) s, four physics steps per 2.9 kHz control period (Sec V.A's
  sampling rate; the twin's ``build_model`` sets 1 / (sample_rate x substeps) from its
  PlantConfig, so this value is what a plain MuJoCo viewer uses); contact off (every geom is
  visual, contype 0: nothing in the twin collides, and collision detection would cost 20 %
  of each step for no effect); a checkered floor, a directional light, cameras ``top`` and
  ``perspective``, 640 x 480 offscreen buffer.

Example::

    from twin.plant.arm import load_arm
    from twin.plant.generate import arm_model

    model = arm_model(load_arm("planar-3r"))
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.plant import chain
from twin.plant.arm import GRAVITY, Arm, Joint, Link, arm_error
from twin.plant.config import PlantConfig

BASE_HEIGHT = 0.5  # m: the arm's plane above the floor
LINK_RISE = 0.04  # m: link i's capsule drawn this far above link i - 1's
#: kg m^2: a link's inertia about its own axis (or its planar inertia, if that is smaller):
#: MuJoCo needs the triangle inequality of the principal inertias.
AXIS_INERTIA = 1e-6
STOP_SOLREF = (0.0004, 1.0)  # s, -: a stiff, critically damped hard stop
STOP_SOLIMP = (0.99, 0.99, 0.001, 0.5, 2.0)
BRAKE_SOLREF = (0.002, 1.0)  # s, -: the brake's lock and its slip friction
BRAKE_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
#: s: Sec V.A's 2.9 kHz, four RK4 steps per period (the twin's default PlantConfig).
TIMESTEP = PlantConfig().timestep
#: Smallest singular value of H21 (rows q_pas, columns z of the mass matrix, from
#: ``twin.plant.chain``) relative to the mass matrix's largest below which the passive
#: joints cannot be steered: b of eq. (10) then amplifies a rounding error of the torque by
#: more than 1e6.
H21_SINGULAR = 1e-6

LINK_RGBA = (0.55, 0.6, 0.7, 1.0)
HUB_RGBA = (0.25, 0.25, 0.3, 1.0)
BRAKE_RGBA = (0.75, 0.2, 0.2, 1.0)
PAYLOAD_RGBA = (0.9, 0.7, 0.1, 1.0)


def arm_spec(arm: Arm) -> mujoco.MjSpec:
    """The robot and its scene for a description, as an uncompiled spec.

    Args:
        arm: The description (``twin.plant.arm.load_arm``).

    Returns:
        The spec: compiler, defaults, the arm's bodies, joints, motors and brakes, the scene.
    """
    spec = mujoco.MjSpec()
    spec.modelname = arm.model_name
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True
    _defaults(spec)
    _scene(spec, arm)
    _robot(spec, arm)
    return spec


def arm_model(arm: Arm) -> mujoco.MjModel:
    """The compiled model of a description, at the default timestep :data:`TIMESTEP`.

    Raises:
        ValueError: One line naming the file and the key: MuJoCo refuses the model, or H21
            is singular at the start state (:func:`check_start`).
    """
    try:
        model = arm_spec(arm).compile()
    except Exception as exc:  # mujoco raises a plain ValueError/Exception with a long text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise arm_error(arm, "joint", f"MuJoCo does not compile the model: {first}") from None
    check_start(arm)
    return model


def _defaults(spec: mujoco.MjSpec) -> None:
    """Classes ``arm`` (visual geoms, z hinges), ``link`` (capsules), ``hub`` (cylinders)."""
    arm = spec.add_default("arm", spec.default)
    arm.geom.contype, arm.geom.conaffinity, arm.geom.group = 0, 0, 1
    arm.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    arm.joint.axis = [0.0, 0.0, 1.0]
    arm.joint.armature, arm.joint.damping, arm.joint.frictionloss = 0.0, [0.0, 0.0, 0.0], 0.0
    link = spec.add_default("link", arm)
    link.geom.type, link.geom.size = mujoco.mjtGeom.mjGEOM_CAPSULE, [0.02, 0.0, 0.0]
    link.geom.rgba = LINK_RGBA
    hub = spec.add_default("hub", arm)
    hub.geom.type, hub.geom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [0.045, 0.035, 0.0]
    hub.geom.rgba = HUB_RGBA


def _scene(spec: mujoco.MjSpec, arm: Arm) -> None:
    """Integrator, gravity, contact off, floor, light and the two cameras."""
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.gravity = [0.0, -GRAVITY, 0.0] if arm.plane == "vertical" else [0.0, 0.0, -GRAVITY]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 640, 480
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.1, 0.2, 0.3],
        width=512,
        height=512,
    )
    material = spec.add_material(name="grid", texrepeat=[8.0, 8.0], reflectance=0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    world = spec.worldbody
    world.add_light(
        name="sun", pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2, 2, 0.05],
        material="grid",
        contype=0,
        conaffinity=0,
    )
    for name, pos, axes in (
        ("top", [0.2, 0, 2.2], [1, 0, 0, 0, 1, 0]),
        ("perspective", [1.3, -1.3, 1.4], [0.707, 0.707, 0, -0.4, 0.4, 0.82]),
    ):
        camera = world.add_camera(name=name, pos=pos, fovy=45)
        camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        camera.alt.xyaxes = axes


def _robot(spec: mujoco.MjSpec, arm: Arm) -> None:
    """The chain of links from ``base``, then the motors and the brakes."""
    classes = {name: spec.find_default(name) for name in ("arm", "link", "hub")}
    parent = spec.worldbody.add_body(name="base", pos=[0, 0, BASE_HEIGHT], childclass="arm")
    parent.add_geom(name="base_hub", default=classes["hub"])
    pos = [0.0, 0.0, 0.0]
    for i, (joint, link) in enumerate(zip(arm.joints, arm.links, strict=True)):
        body = parent.add_body(name=f"link{i + 1}", pos=pos)
        _joint(body, joint, classes["arm"])
        body.explicitinertial = True
        body.mass, body.ipos = link.mass, [link.com, 0.0, 0.0]
        body.inertia = [min(AXIS_INERTIA, link.inertia), link.inertia, link.inertia]
        rise = LINK_RISE * i
        body.add_geom(
            name=f"link{i + 1}_geom",
            default=classes["link"],
            fromto=[0.0, 0.0, rise, link.length, 0.0, rise],
        )
        following = arm.joints[i + 1] if i + 1 < arm.n else None
        if link.tip_mass > 0:
            _tip(body, link, following, classes["hub"])
        if link.payload:
            _payload(body, [link.length, 0.0, rise], classes["arm"])
        parent, pos = body, [link.length, 0.0, 0.0]
    for joint in arm.joints:
        if joint.is_motor:
            _motor(spec, joint)
        elif joint.has_brake:
            _brake(spec, joint)


def _joint(body: mujoco.MjsBody, joint: Joint, default: mujoco.MjsDefault) -> None:
    """The hinge: stops, a motor's drive friction, a brake's slip-friction stiffness."""
    hinge = body.add_joint(name=joint.name, default=default)
    if joint.range is not None:
        hinge.range = list(joint.range)
        hinge.solref_limit, hinge.solimp_limit = STOP_SOLREF, STOP_SOLIMP
    if joint.is_motor:
        hinge.damping = [joint.friction_viscous, 0.0, 0.0]
        hinge.frictionloss = joint.friction_coulomb
    elif joint.has_brake:
        hinge.solref_friction, hinge.solimp_friction = BRAKE_SOLREF, BRAKE_SOLIMP


def _tip(body: mujoco.MjsBody, link: Link, following: Joint | None, hub: mujoco.MjsDefault) -> None:
    """The point mass at a link's far end: a brake's housing (red) or a plain hub."""
    tip = body.add_body(name=link.tip_name, pos=[link.length, 0.0, 0.0])
    tip.explicitinertial = True
    tip.mass, tip.ipos, tip.inertia = link.tip_mass, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    braked = following is not None and following.has_brake
    name = f"{following.brake_name}_geom" if braked else f"{link.tip_name}_geom"
    tip.add_geom(name=name, default=hub, rgba=BRAKE_RGBA if braked else HUB_RGBA)


def _payload(body: mujoco.MjsBody, pos: list[float], default: mujoco.MjsDefault) -> None:
    """The ``payload`` body (massless until ``PlantConfig.payload_mass``) and its site."""
    payload = body.add_body(name="payload", pos=pos)
    payload.add_geom(
        name="payload_geom",
        default=default,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.03, 0, 0],
        rgba=PAYLOAD_RGBA,
    )
    payload.add_site(name="end_effector", size=[0.01, 0.005, 0.005])


def _motor(spec: mujoco.MjSpec, joint: Joint) -> None:
    """One ``<motor>``: ctrl = motor-shaft torque, gear to the joint, rated torque's range."""
    top = joint.rated_torque / joint.gear
    spec.add_actuator(
        name=joint.motor_name,
        target=joint.name,
        trntype=mujoco.mjtTrn.mjTRN_JOINT,
        gear=[joint.gear, 0, 0, 0, 0, 0],
        ctrlrange=[-top, top],
    )


def _brake(spec: mujoco.MjSpec, joint: Joint) -> None:
    """The brake: an inactive, stiff joint equality (polycoef 0; the twin sets the lock)."""
    spec.add_equality(
        name=joint.brake_name,
        type=mujoco.mjtEq.mjEQ_JOINT,
        name1=joint.name,
        data=[0.0] * 10 + [1.0, 0.0],
        active=False,
        solref=BRAKE_SOLREF,
        solimp=BRAKE_SOLIMP,
    )


def h21_sigma(arm: Arm, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest singular value of H21 of eq. (2), and |M|, at configurations ``theta``.

    H21 is the block of rows q_pas, columns z of the mass matrix: how the steering joints'
    accelerations reach the passive joints.  Computed on the description's rigid-body model
    (``twin.plant.chain``, equal to the generated MuJoCo model's ``mj_fullM`` to 1e-9 at
    random states: tests/test_chain.py), batched, so a grid of the ranges is one call.

    Args:
        arm: The description.
        theta: Joint angles, shape (..., n) [rad].

    Returns:
        (smallest singular value of the (n - r, n - r) block, the mass matrix's largest
        singular value), both of shape (...) [kg m^2].
    """
    full = chain.mass_matrix(arm, theta)
    return chain.h21_sigma_min(arm, theta), np.linalg.norm(full, 2, axis=(-2, -1))


def check_start(arm: Arm) -> None:
    """Refuses an arm whose H21 is singular at the start state (all joints at 0).

    Raises:
        ValueError: One line naming the file and ``steer``: the smallest singular value is
            below :data:`H21_SINGULAR` x |M|.
    """
    sigma, norm = (float(x) for x in h21_sigma(arm, np.zeros(arm.n)))
    if sigma < H21_SINGULAR * norm:
        raise arm_error(
            arm,
            "steer",
            f"H21 singular at the start state (all joints at 0): smallest singular value "
            f"{sigma:.3g} kg m^2 < {H21_SINGULAR:g} x |M| = {H21_SINGULAR * norm:.3g} kg m^2",
        )


#: Points of the grid :func:`h21_scan` evaluates (spread over joints 2..n).
SCAN_POINTS = 10_000
#: Relative variation below which H21's smallest singular value does not depend on a joint:
#: rounding moves it by ~1e-16 of itself, a real dependence (a cos of the angle) by far more.
SCAN_FLAT = 1e-9
#: Rounds of local refinement after the grid (each a fifth of the previous step).
SCAN_REFINE = 12


def scan_axes(arm: Arm, points: int = SCAN_POINTS) -> list[np.ndarray]:
    """The grid's angles for joints 2..n: each joint's range, or [-180, 180] deg without one.

    Each axis has round(points ** (1 / (n - 1))) angles (at least 2), ends included [rad].
    """
    count = max(2, round(points ** (1.0 / (arm.n - 1))))
    return [
        np.linspace(*(j.range if j.range is not None else (-np.pi, np.pi)), count)
        for j in arm.joints[1:]
    ]


def h21_scan(arm: Arm, points: int = SCAN_POINTS) -> tuple[float, np.ndarray]:
    """The smallest singular value of H21 over the joint ranges, and where it is.

    The mass matrix does not depend on joint 1 (the base's rotation), so the search spans
    joints 2..n with joint 1 at 0: a grid of the ranges (:func:`scan_axes`), then
    :data:`SCAN_REFINE` rounds of a finer grid of 11 angles per joint around the best
    point so far, one grid step either side, the step a fifth each round (within the
    ranges).  A grid alone stops a step from a singular set, whose value there is still
    well above the threshold (the paper's: 9.0e-06 kg m^2 at the grid point next to
    -120.83 deg); the refinement finds it to 5^-SCAN_REFINE of a step.

    Returns:
        (smallest singular value [kg m^2], the configuration of it, shape (n,) [rad]): NaN
        for a joint the value does not depend on there (it varies by less than
        :data:`SCAN_FLAT` of itself along that joint's axis of the grid, e.g. the elbow of
        ``planar-3r``, whose H21 depends on the wrist alone).
    """
    axes = scan_axes(arm, points)
    sigma, theta = _h21_grid(arm, axes)
    best = int(np.argmin(sigma))  # the first of equal minima, in the grid's order
    cube = sigma.reshape([len(a) for a in axes])
    at = np.unravel_index(best, cube.shape)
    flat = [
        np.ptp(line) <= SCAN_FLAT * line.max()
        for axis in range(cube.ndim)
        for line in [cube[(*at[:axis], slice(None), *at[axis + 1 :])]]
    ]
    value, where = float(sigma[best]), theta[best]
    step = np.array([a[1] - a[0] for a in axes])
    low, high = (np.array([a[i] for a in axes]) for i in (0, -1))
    for _ in range(SCAN_REFINE):
        local = [
            np.linspace(max(lo, w - d), min(hi, w + d), 11)
            for w, d, lo, hi in zip(where[1:], step, low, high, strict=True)
        ]
        sigma, theta = _h21_grid(arm, local)
        best = int(np.argmin(sigma))
        if sigma[best] < value:
            value, where = float(sigma[best]), theta[best]
        step = step / 5.0
    where = where.copy()
    where[1:][np.array(flat)] = np.nan
    return value, where


def _h21_grid(arm: Arm, axes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """H21's smallest singular value on the grid of ``axes`` (joints 2..n), and its points."""
    grid = np.meshgrid(*axes, indexing="ij")
    theta = np.stack([np.zeros_like(grid[0]), *grid], axis=-1).reshape(-1, arm.n)
    return h21_sigma(arm, theta)[0], theta


def arm_xml(arm: Arm, out_name: str) -> str:
    """The robot and scene as one self-contained MJCF text, with its header comment.

    Every number is written exactly (``savecompiled`` off: the values as set, in full
    precision), so the file compiles to the very model :func:`arm_model` compiles.

    Args:
        arm: The description.
        out_name: The file's name, for the header's command line.
    """
    spec = arm_spec(arm)
    spec.compiler.savecompiled = False
    spec.compiler.savecanonical = False
    source = arm.source.name if arm.source is not None else "(built in code)"
    header = (
        f"<!--\n  Generated from the arm description {source} (name {arm.name!r}, sha256\n"
        f"  {arm.sha256 or '-'}) by twin.plant.generate:\n"
        f"      twin arm {arm.name} --mjcf {out_name}\n"
        "  Edit the description, not this file (format and naming: docs/arms.md; the choices\n"
        "  where the paper is silent: twin/plant/generate.py and docs/assumptions.md).\n-->\n"
    )
    return header + spec.to_xml()
