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

import numpy as np

from twin.controllers.position import STEER_TIME, check_passive_target
from twin.controllers.references import CosineTracking, MinimumJerk, Step
from twin.plant.config import PlantConfig
from twin.plant.nominal import NOMINAL, SHOULDER_RANGE, nominal_params
from twin.sim.goal import Goal

PAYLOAD_FACTOR = 1.08  # Sec V.D: "increased by 108 % on the mass of the second link"
LONG_RUN_S = 5.0  # `twin run`s at least this long show a progress bar (on a terminal)

#: Step and position defaults [rad] and the position tolerances.
STEP_TARGET = math.pi / 3  # Sec V.B: the 60 deg step
POSITION_Q_TARGET = math.radians(45.0)
POSITION_Z_TARGET = math.radians(20.0)
POSITION_Q_TOL = math.radians(1.0)  # lock tolerance 0.5 deg + the brake's stopping travel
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

    def past_validated(self, duration: float | None) -> str | None:
        """The warning for a run of ``duration`` [s] past ``validated_s``; None if within."""
        if duration is None or duration <= self.validated_s:
            return None
        return (
            f"{duration:g} s is past {self.name}'s validated {self.validated_s:g} s: "
            f"{self.validated_why}"
        )

    initial_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def targets(
        self, q_target: float | None = None, z_target: float | None = None
    ) -> tuple[float, float]:
        """(q*, z*) [rad] with command-line overrides; NaN where the kind has none.

        Raises:
            ValueError: A position target the coupling cannot reach, or a target given to a
                scenario kind that has none.
        """
        if self.kind not in ("step", "position") and q_target is not None:
            raise ValueError(f"scenario {self.name!r} has no elbow target")
        if self.kind != "position" and z_target is not None:
            raise ValueError(f"scenario {self.name!r} has no shoulder target")
        if self.kind == "step":
            return (STEP_TARGET if q_target is None else q_target), math.nan
        if self.kind == "position":
            qt = POSITION_Q_TARGET if q_target is None else q_target
            check_passive_target(NOMINAL, qt)
            zt = POSITION_Z_TARGET if z_target is None else z_target
            low, high = SHOULDER_RANGE
            if not low <= zt <= high:
                raise ValueError(
                    f"shoulder target {math.degrees(zt):.1f} deg is outside the shoulder's "
                    f"sweep [{math.degrees(low):.1f}, {math.degrees(high):.1f}] deg"
                )
            return qt, zt
        return math.nan, math.nan

    def goal(
        self, q0: np.ndarray, q_target: float, z_target: float, *, elbow_locked: bool = False
    ) -> Goal:
        """The goal for B runs starting at elbow angles ``q0`` (B,) [rad].

        With the elbow locked from the start (a shoulder-only controller in ``position``)
        the elbow's target is its lock angle.
        """
        if self.kind == "tracking":
            return Goal(CosineTracking())
        if self.kind == "step":
            return Goal(Step(q_target), q_target=q_target)
        if self.kind == "position":
            if elbow_locked:
                return Goal(Step(q0.copy()), q_target=q0.copy(), z_target=z_target, two_step=True)
            profile = MinimumJerk(q0.copy(), q_target, STEER_TIME)
            return Goal(profile, q_target=q_target, z_target=z_target, two_step=True)
        return Goal()

    def plant_config(
        self, *, ideal: bool | None = None, payload_mass: float | None = None
    ) -> PlantConfig:
        """The plant options of the scenario, with command-line overrides."""
        mass = payload_mass
        if mass is None:
            mass = PAYLOAD_FACTOR * NOMINAL.m2 if self.payload else 0.0
        return PlantConfig(
            ideal=self.ideal if ideal is None else ideal,
            uncertainty=self.uncertainty,
            payload_mass=mass,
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
