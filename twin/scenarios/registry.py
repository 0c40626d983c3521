"""The paper's scenarios as data, in one registry.

A scenario fixes the plant options (ideal or realistic, Sec IV uncertainty, payload), the
goal the controller is given (reference and targets), the duration, a brake schedule and
which controllers it compares by default.  Controllers always keep the *nominal* model
(``twin.plant.nominal``): the payload scenario tests a plant they were not designed for.
Which built-in controllers apply to a scenario follows from its kind
(``twin.scenarios.controllers``); a user's controller applies to every scenario.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from twin.controllers.multi_input import check_steerable
from twin.controllers.position import LOCK_Q_TOL, STEER_TIME
from twin.controllers.references import EQ45_AMPLITUDE, CosineTracking, MinimumJerk, Step
from twin.plant.arm import Arm, by_kind, paper_arm
from twin.plant.config import PlantConfig
from twin.plant.nominal import nominal_params
from twin.sim.goal import Goal

PAYLOAD_FACTOR = 1.08  # Sec V.D: "increased by 108 % on the mass of the second link"
LONG_RUN_S = 5.0  # `twin run`s at least this long show a progress bar (on a terminal)

#: Step and position defaults [rad] and the position tolerances.
STEP_TARGET = math.pi / 3  # Sec V.B: the 60 deg step
POSITION_Q_TARGET = math.radians(45.0)
POSITION_Z_TARGET = math.radians(20.0)
POSITION_Q_TOL = LOCK_Q_TOL + math.radians(0.5)  # the lock's 0.5 deg + the brake's stop
POSITION_Z_TOL = math.radians(0.5)
#: The step's holding window starts here [s]: ``hold_error_deg`` is the largest elbow error
#: from then on (the scorecard's step rule, within 1 deg from 1.5 s on; Fig. 9's step is
#: over in about 1 s).
STEP_HOLD_FROM = 1.5
#: brake-catch: the elbow coasts at this rate [rad/s] when the brake is commanded.
CATCH_RATE = 10.0

#: Tracking scenarios (eq. 45) end their validated length at 5 s: holding q = q_d, the
#: free shoulder follows eq. (38), the zero dynamics, which drifts -42 deg in the first
#: 2 s period and about -80 deg in each later one (docs/assumptions.md); it reaches its
#: -150 deg stop at 5.27 s (paper-sim), 5.29 / 5.30 s (tracking, smc / ctc), 5.39 s
#: (payload).
TRACKING_VALIDATED_S = 5.0
TRACKING_DRIFT = (
    "eq. (45) drives the free shoulder about -80 deg per 2 s period (its zero dynamics), "
    "so it reaches its -150 deg stop near 5.3 s"
)
#: The step scenario's shoulder reaches its +60 deg stop at 9.72 s (smc, defaults).
STEP_VALIDATED_S = 9.0

__all__ = ["SCENARIOS", "Scenario", "get_scenario", "nominal_params"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Scenario:
    """One experiment.

    Attributes:
        name: Registry key.
        summary: One line for ``twin list``.
        paper: Where in the paper.
        kind: ``tracking`` (eq. 45), ``step`` (60 deg), ``position`` (Sec II),
            ``open-loop`` (no reference: the coupling demonstration) or ``catch`` (no
            reference, no torque: the brake stops a coasting elbow).
        duration: Default simulated time [s].
        controllers: Controllers run by default (compared in ``reproduce``).
        ideal: Ideal sensors, exact torque, no friction.
        uncertainty: Sec IV uncertainty on f and b.
        payload: Run with +108 % of link 2's mass at the tip, and the nominal run to compare.
        brake_schedule: (time [s], engage) brake commands of the scenario.
        validated_s: The longest run [s] that still means what the scenario says, measured
            at the default settings (inf: any length); longer runs are warned about.
        validated_why: What ends the validated length, one clause for the warning.
        initial_state: (z, q, zd, qd) at t = 0 [rad, rad, rad/s, rad/s]; the parameters
            ``z0 q0 zd0 qd0`` override each entry.
    """

    name: str
    summary: str
    paper: str
    kind: str
    duration: float
    controllers: tuple[str, ...]
    ideal: bool = False
    uncertainty: bool = False
    payload: bool = False
    brake_schedule: tuple[tuple[float, bool], ...] = ()
    validated_s: float = math.inf
    validated_why: str = ""

    def validated_for(self, arm: Arm | None = None) -> tuple[float, str]:
        """(seconds, why) of the validated length on ``arm`` (default: the paper's).

        The paper's arm: :attr:`validated_s`; another: its description's
        ``[validated.NAME]`` (the paper's kinds that need no reference: any length), or
        (inf, "") where it has none (not measured on that arm).
        """
        if arm is None or arm == paper_arm() or self.kind in ("open-loop", "catch"):
            return self.validated_s, self.validated_why
        for name, seconds, why in arm.validated:
            if name == self.name:
                return seconds, why
        return math.inf, ""

    def past_validated(self, duration: float | None, arm: Arm | None = None) -> str | None:
        """The warning for a run of ``duration`` [s] past the validated length on ``arm``."""
        seconds, why = self.validated_for(arm)
        if duration is None or duration <= seconds:
            return None
        where = "" if arm is None or arm == paper_arm() else f" on arm {arm.name!r}"
        return f"{duration:g} s is past {self.name}'s validated {seconds:g} s{where}: {why}"

    initial_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def joint_targets(self, arm: Arm, given: Mapping[str, float] | None = None) -> np.ndarray:
        """Every joint's final target [rad], (n,) base outwards; NaN where the kind has none.

        ``step``: the joints of q = [q_act; q_pas] (passive ones :data:`STEP_TARGET`, the
        others 0: held).  ``position``: every joint (passive :data:`POSITION_Q_TARGET`,
        motor :data:`POSITION_Z_TARGET`).  ``given`` (joint name -> rad, ``--target``)
        overrides these; the paper's arm: ``elbow`` is q*, ``shoulder`` z*.

        Raises:
            ValueError: A target the kind does not have, outside the joint's range, or where
                the coupling cannot steer (``check_steerable``), in one line.
        """
        given = dict(given or {})
        if self.kind == "step":
            defaults = {i: STEP_TARGET if i in arm.passive_index else 0.0 for i in arm.q_index}
        elif self.kind == "position":
            defaults = dict(enumerate(by_kind(arm, POSITION_Z_TARGET, POSITION_Q_TARGET)))
        else:
            defaults = {}
        out = np.full(arm.n, np.nan)
        for i, value in defaults.items():
            out[i] = value
        for name, value in given.items():
            i = arm.names.index(name)
            if i not in defaults:
                if not defaults:
                    raise ValueError(
                        f"scenario {self.name!r} has no {name} target (it has no targets)"
                    )
                takes = ", ".join(arm.names[j] for j in defaults)
                raise ValueError(f"scenario {self.name!r} has no {name} target: it takes "
                                 f"targets of {takes}")  # fmt: skip
            out[i] = value
        for i in defaults:
            _check_range(arm, i, out[i])
        if self.kind in ("step", "position"):  # the steering joints at their start (0)
            pose = np.where(np.isnan(out), 0.0, out)
            pose[list(arm.steer_index)] = 0.0
            check_steerable(arm, pose, f"{self.name} target")
        return out

    def check_reference(self, arm: Arm, duration: float) -> None:
        """Refuses a tracking reference that passes where the coupling cannot steer.

        The references of the joints of q are sampled every 10 ms over ``duration`` with
        the steering joints at their start angles (0), and ``check_steerable`` judges the
        poses (the paper's arm: |q_d| <= 111.1 deg; eq. (45)'s trough is -90 deg).

        Raises:
            ValueError: A pose of the reference below the threshold (one line).
        """
        if self.kind != "tracking":
            return
        t = np.arange(0.0, duration + 0.01, 0.01)
        poses = np.zeros((t.size, arm.n))
        for i in arm.q_index:
            q, rate, acc = (np.zeros_like(t) for _ in range(3))
            tracking_reference(arm, i)(t, q, rate, acc)
            poses[:, i] = q
        check_steerable(arm, poses, f"{self.name}'s reference")

    def goal(self, arm: Arm, start: np.ndarray, targets: np.ndarray, *, locked: bool = False):
        """The goal for B runs starting at angles ``start`` (B, n) [rad], targets (n,).

        With every passive joint locked from the start (a motor-only controller in
        ``position``) the passive joints' targets are their lock angles.
        """
        q = list(arm.q_index)
        if self.kind == "tracking":
            return Goal([tracking_reference(arm, i) for i in q])
        if self.kind == "step":
            return Goal([Step(targets[i]) for i in q], targets=targets)
        if self.kind == "position":
            full = np.broadcast_to(targets, start.shape).copy()
            if locked:
                full[:, list(arm.passive_index)] = start[:, list(arm.passive_index)]
                return Goal([Step(start[:, i].copy()) for i in q], targets=full, two_step=True)
            refs = [MinimumJerk(start[:, i].copy(), targets[i], STEER_TIME) for i in q]
            return Goal(refs, targets=full, two_step=True)
        return Goal()

    def plant_config(
        self,
        *,
        ideal: bool | None = None,
        payload_mass: float | None = None,
        arm: Arm | None = None,
    ) -> PlantConfig:
        """The plant options of the scenario, with command-line overrides.

        The payload scenario's mass is :data:`PAYLOAD_FACTOR` times the arm's payload
        link's (the paper's: link 2, 0.836 kg).
        """
        mass = payload_mass
        if mass is None:
            link = (arm or paper_arm()).links[(arm or paper_arm()).payload_link]
            mass = PAYLOAD_FACTOR * link.mass if self.payload else 0.0
        return PlantConfig(
            ideal=self.ideal if ideal is None else ideal,
            uncertainty=self.uncertainty,
            payload_mass=mass,
        )


#: A default tracking amplitude reaches at most this fraction of the way to the lower stop.
REFERENCE_STOP_FRACTION = 0.4


def tracking_reference(arm: Arm, joint: int) -> CosineTracking:
    """Eq. (45)'s cosine for one joint of q: q_d = -A (1 - cos w t), w = pi rad/s.

    A is the joint's ``reference_amplitude_deg`` (its description), else pi/4 (the
    paper's) limited to 40 % of the way from 0 to the joint's lower stop, so the cosine's
    trough -2A stays inside its range.
    """
    j = arm.joints[joint]
    if j.reference_amplitude is not None:
        return CosineTracking(j.reference_amplitude)
    amplitude = EQ45_AMPLITUDE
    if j.range is not None:
        amplitude = min(amplitude, REFERENCE_STOP_FRACTION * -j.range[0])
    return CosineTracking(amplitude)


def _check_range(arm: Arm, i: int, value: float) -> None:
    """Refuses a target that is not finite or outside joint ``i``'s range (one line)."""
    joint = arm.joints[i]
    low, high = joint.range if joint.range is not None else (-math.inf, math.inf)
    if not math.isfinite(value) or not low <= value <= high:
        raise ValueError(
            f"{joint.name} target {math.degrees(value):.1f} deg is outside the {joint.name}'s "
            f"range [{math.degrees(low):.1f}, {math.degrees(high):.1f}] deg"
        )


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            name="paper-sim",
            summary="ideal sensors, Sec IV uncertainty on f and b, eq. (45) tracking",
            paper="Sec IV, Figs. 3-5",
            kind="tracking",
            duration=4.0,
            controllers=("smc", "ctc"),
            ideal=True,
            uncertainty=True,
            validated_s=TRACKING_VALIDATED_S,
            validated_why=TRACKING_DRIFT,
        ),
        Scenario(
            name="step",
            summary="60 deg step of the elbow from rest, realistic sensors and motor",
            paper="Sec V.B, Figs. 9-10",
            kind="step",
            duration=3.0,
            controllers=("smc",),
            validated_s=STEP_VALIDATED_S,
            validated_why="holding the elbow at 60 deg the shoulder keeps drifting "
            "(0.1-0.2 rad/s) into its +60 deg stop near 9.7 s",
        ),
        Scenario(
            name="tracking",
            summary="eq. (45) tracking with realistic sensors and motor",
            paper="Sec V.C, Figs. 11-14",
            kind="tracking",
            duration=4.0,
            controllers=("smc", "ctc"),
            validated_s=TRACKING_VALIDATED_S,
            validated_why=TRACKING_DRIFT,
        ),
        Scenario(
            name="payload",
            summary="eq. (45) tracking, link 2 mass +108 % at its tip, nominal design",
            paper="Sec V.D, Figs. 15-16",
            kind="tracking",
            duration=4.0,
            controllers=("smc", "ctc"),
            payload=True,
            validated_s=TRACKING_VALIDATED_S,
            validated_why=TRACKING_DRIFT,
        ),
        Scenario(
            name="position",
            summary="two-step positioning: steer the elbow, lock it, move the shoulder",
            paper="Sec II",
            kind="position",
            duration=6.0,
            controllers=("smc",),
        ),
        Scenario(
            name="coupling",
            summary="open loop: 1 s shoulder torque pulse swings the free elbow, lock at 1 s",
            paper="Sec II (the dynamic coupling)",
            kind="open-loop",
            duration=2.0,
            controllers=("pulse",),
            brake_schedule=((1.0, True),),
        ),
        Scenario(
            name="brake-catch",
            summary=f"the brake catches the elbow coasting at {CATCH_RATE:g} rad/s: it slips "
            "at its kinetic torque, stops, then holds",
            paper="not in the paper: the brake's rating is assumed",
            kind="catch",
            duration=0.5,
            controllers=("none",),
            brake_schedule=((0.1, True),),
            initial_state=(0.0, 0.0, 0.0, CATCH_RATE),
        ),
    )
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError listing the known ones otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
