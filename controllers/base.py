"""The controller contract: what a controller receives each sample and what it returns.

Written out, with a complete example, in ``docs/controllers.md``.  In short:

* Each 2.9 kHz sample the twin calls ``controller(obs)`` with an :class:`Observation`:
  the sampled sensors as the rig's computer has them, the time, and the scenario's
  reference and targets.  Every array has the batch shape (B,) (B = 1 for one run).
* It returns the commanded shoulder torque [N m] as a float array of shape (B,); the twin
  holds it over the period (zero-order hold) through the D/A.
* ``reset()`` is called once before a run.
* Optional hooks, declared as class attributes and checked once when a run starts:
  ``telemetry_names`` (extra log channels, read from ``self.telemetry[name]`` after every
  call), ``brake_command(obs) -> (B,) bool`` (True = engage), ``elbow_locked_at_start``
  (the run starts with the brake engaged) and ``batched_params`` (constructor keywords may
  be (B,) arrays, so a sweep over them runs as one batch).

Controllers never import mujoco: the nominal model is ``twin.plant.nominal.NOMINAL`` with
the analytic dynamics of ``twin.plant.dynamics`` (numpy arrays in and out).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Observation fields, unit and meaning (also the public list in docs/controllers.md).
OBSERVATION_FIELDS: dict[str, str] = {
    "t": "s, sample time k / 2900",
    "z": "rad, shoulder encoder angle (whole counts of 2 pi / 1000)",
    "q": "rad, elbow encoder angle",
    "zd": "rad/s, shoulder tachometer rate (12-bit A/D, clipped at +-1.108 rad/s)",
    "qd": "rad/s, elbow rate: filtered derivative of the elbow encoder",
    "brake": "bool, the brake is engaged (elbow locked)",
    "q_ref": "rad, the scenario's elbow reference q_d (NaN: the scenario has none)",
    "qd_ref": "rad/s, its rate q_d'",
    "qdd_ref": "rad/s^2, its acceleration q_d''",
    "q_target": "rad, final elbow target (position and step; NaN otherwise)",
    "z_target": "rad, final shoulder target (position; NaN otherwise)",
    "phase": "two-step phase (Sec II): 1 elbow free, 2 elbow locked; 0 outside position",
    "theta": "rad, (B, n): every joint's encoder angle, base outwards (the paper's arm: "
    "columns z, q, the same memory as those fields)",
    "thetad": "rad/s, (B, n): every joint's rate as the rig measures it (columns zd, qd)",
    "brakes": "bool, (B, nb): each braked joint's brake engaged, base outwards (the paper's "
    "arm: the column brake)",
    "ref": "rad, (B, r): the reference of each joint of q = [q_act; q_pas] (eq. 2; the "
    "arm's q_index order; the paper's arm: the column q_ref; NaN: none)",
    "ref_rate": "rad/s, (B, r): the references' rates",
    "ref_acc": "rad/s^2, (B, r): the references' accelerations",
    "targets": "rad, (B, n): every joint's final target, base outwards (position: each "
    "joint's; step: the joints of q; NaN otherwise; the paper's arm: columns z_target, "
    "q_target)",
}


@dataclasses.dataclass
class Observation:
    """One sample for a batch of B arms (arrays reused in place: read them, copy to keep).

    Attributes:
        t: Sample time [s], shape (B,).
        z: Shoulder encoder angle [rad], shape (B,).
        q: Elbow encoder angle [rad], shape (B,).
        zd: Shoulder tachometer rate [rad/s], shape (B,).
        qd: Elbow filtered-derivative rate [rad/s], shape (B,).
        brake: Brake engaged (the elbow is locked), shape (B,), bool.
        q_ref: Elbow reference q_d [rad], shape (B,) (NaN: none).
        qd_ref: Reference rate q_d' [rad/s], shape (B,).
        qdd_ref: Reference acceleration q_d'' [rad/s^2], shape (B,).
        q_target: Final elbow target [rad], shape (B,) (NaN: none).
        z_target: Final shoulder target [rad], shape (B,) (NaN: none).
        phase: Two-step phase, shape (B,): 1 elbow free, 2 locked; 0 outside positioning.
        theta: Every joint's encoder angle [rad], shape (B, n), joints base outwards (the
            arm's order); on the paper's arm ``theta[:, 0]`` is ``z`` and ``theta[:, 1]``
            is ``q``, views of the same memory.
        thetad: Every joint's measured rate [rad/s], shape (B, n) (``zd``, ``qd``).
        brakes: Each brake engaged, shape (B, nb), bool (nb brakes, their joints base
            outwards; the paper's arm: its one column is ``brake``).
        ref: The reference [rad] of each joint of q = [q_act; q_pas], shape (B, r), in
            the arm's ``q_index`` order (eq. 2: the r joints the motors control through
            eq. (10); the paper's arm: its one column is ``q_ref``); NaN: none.
        ref_rate: Their rates [rad/s], shape (B, r) (``qd_ref``).
        ref_acc: Their accelerations [rad/s^2], shape (B, r) (``qdd_ref``).
        targets: Every joint's final target [rad], shape (B, n), base outwards (NaN:
            none; the paper's arm: columns ``z_target``, ``q_target``).

    ``theta``, ``thetad``, ``brakes``, ``ref``, ``ref_rate``, ``ref_acc`` and
    ``targets`` are the arm-general form of the paper's named
    fields: a law written on them reads any arm's joints in one array (docs/controllers.md).
    On an arm that is not a two-link arm of the paper's kind (n = 2, one motor, one brake)
    the paper's named fields ``z`` ... ``z_target`` are None.  The controller returns
    (B,) torques on an arm with one motor, else (B, r), one column per motor base
    outwards; a ``brake_command`` returns (B,) with one brake, else (B, nb).
    """

    t: Array
    z: Array | None
    q: Array | None
    zd: Array | None
    qd: Array | None
    brake: NDArray[np.bool_] | None
    q_ref: Array | None
    qd_ref: Array | None
    qdd_ref: Array | None
    q_target: Array | None
    z_target: Array | None
    phase: Array
    theta: Array
    thetad: Array
    brakes: NDArray[np.bool_] | None = None
    ref: Array | None = None
    ref_rate: Array | None = None
    ref_acc: Array | None = None
    targets: Array | None = None

    @classmethod
    def zeros(cls, size: int) -> Observation:
        """An observation of B = ``size`` arms at rest at zero, brake released, no reference.

        Laid out as the twin lays it out: ``theta`` and ``thetad`` are (B, 2) views of the
        rows ``z``, ``q`` and ``zd``, ``qd``; ``ref`` ... of ``q_ref`` ...; ``targets``
        holds the columns ``z_target``, ``q_target``.
        """
        meas = np.zeros((4, size))
        ref = np.full((3, size), np.nan)
        targets = np.full((size, 2), np.nan)
        brakes = np.zeros((1, size), dtype=bool)
        return cls(
            np.zeros(size), *meas, brakes[0], *ref, targets[:, 1], targets[:, 0],
            np.zeros(size), theta=meas[:2].T, thetad=meas[2:].T, brakes=brakes.T,
            ref=ref[0:1].T, ref_rate=ref[1:2].T, ref_acc=ref[2:3].T, targets=targets,
        )  # fmt: skip


@runtime_checkable
class Controller(Protocol):
    """Torque law: ``controller(obs) -> (B,) shoulder torque [N m]``.

    Optional attributes (see the module docstring): ``telemetry_names``, ``telemetry``,
    ``brake_command``, ``elbow_locked_at_start``, ``batched_params``.
    """

    def reset(self) -> None:
        """Clears internal state before a run."""

    def __call__(self, obs: Observation) -> Array:
        """Returns the commanded shoulder torque [N m], shape (B,)."""
        ...


class ControllerBase:
    """Optional base class with the contract's defaults (no telemetry, brake untouched).

    Subclasses implement ``__call__``; override ``reset`` when they keep state.
    """

    telemetry_names: ClassVar[tuple[str, ...]] = ()
    elbow_locked_at_start: ClassVar[bool] = False
    batched_params: ClassVar[bool] = False

    def __init__(self) -> None:
        self.telemetry: Mapping[str, Array] = {}

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Observation) -> Array:
        """Returns the commanded shoulder torque [N m], shape (B,)."""
        raise NotImplementedError


def gain(
    name: str, value: ArrayLike, *, positive: bool = False, below: float | None = None
) -> Array:
    """A controller gain as a float array (scalar or (B,)), validated.

    Raises:
        ValueError: Not finite, negative (or zero if ``positive``), or not below ``below``.
    """
    arr = np.asarray(value, dtype=float)
    bad = ~np.isfinite(arr) | (arr <= 0 if positive else arr < 0)
    if below is not None:
        bad |= arr >= below
    if np.any(bad):
        rule = "> 0" if positive else ">= 0"
        rule += f" and < {below:g}" if below is not None else ""
        raise ValueError(f"{name} must be finite and {rule}, got {value!r}")
    return arr


class NoControl(ControllerBase):
    """Zero torque: the arm coasts (or stays put).

    Args:
        motors: The arm's motors r (1: torques of shape (B,), else (B, r)).
    """

    batched_params = True

    def __init__(self, *, motors: int = 1) -> None:
        super().__init__()
        self.motors = motors
        self._out = np.zeros(1)

    def __call__(self, obs: Observation) -> Array:
        """Returns zeros of shape (B,), or (B, r)."""
        shape = obs.t.shape if self.motors == 1 else (*obs.t.shape, self.motors)
        if self._out.shape != shape:
            self._out = np.zeros(shape)
        return self._out
