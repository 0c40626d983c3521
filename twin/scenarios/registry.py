"""The paper's scenarios as data, a registry, and one function that runs them.

A scenario fixes the plant options (ideal or realistic, Sec IV uncertainty, payload), the
reference, the duration and which controllers it compares.  Controllers are always built
with the *nominal* parameters read from the MJCF (payload 0): the payload scenario tests
robustness to a plant the controller was not designed for.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from twin.controllers.active import JointPD
from twin.controllers.base import Controller, NoControl
from twin.controllers.passive import ETA, KD, KP, LAMBDA, PHI, ComputedTorque, SlidingMode
from twin.controllers.position import TwoStepPosition
from twin.controllers.references import CosineTracking, MinimumJerk, Step
from twin.plant.config import PlantConfig
from twin.plant.mjcf import arm_params, build_model
from twin.plant.params import ArmParams

PAYLOAD_FACTOR = 1.08  # Sec V.D: "increased by 108 % on the mass of the second link"
LONG_RUN_S = 5.0  # runs at least this long report progress once per simulated second


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One experiment of the paper.

    Attributes:
        name: Registry key.
        summary: One line for ``twin list``.
        paper: Where in the paper.
        kind: ``tracking`` (eq. 45), ``step`` (60 deg) or ``position`` (Sec II).
        duration: Default simulated time [s].
        controllers: Controllers run by default (compared in ``reproduce``).
        allowed: Controllers that apply to this scenario.
        ideal: Ideal sensors, exact torque, no friction.
        uncertainty: Sec IV uncertainty on f and b.
        payload: Run with +108 % of link 2's mass at the tip, and the nominal run to compare.
    """

    name: str
    summary: str
    paper: str
    kind: str
    duration: float
    controllers: tuple[str, ...]
    allowed: tuple[str, ...]
    ideal: bool = False
    uncertainty: bool = False
    payload: bool = False


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "paper-sim",
            "ideal sensors, Sec IV uncertainty on f and b, eq. (45) tracking",
            "Sec IV, Figs. 3-5",
            "tracking",
            4.0,
            ("smc", "ctc"),
            ("smc", "ctc", "none"),
            ideal=True,
            uncertainty=True,
        ),
        Scenario(
            "step",
            "60 deg step of the elbow from rest, realistic sensors and motor",
            "Sec V.B, Figs. 9-10",
            "step",
            3.0,
            ("smc",),
            ("smc", "ctc", "none"),
        ),
        Scenario(
            "tracking",
            "eq. (45) tracking with realistic sensors and motor",
            "Sec V.C, Figs. 11-14",
            "tracking",
            4.0,
            ("smc", "ctc"),
            ("smc", "ctc", "none"),
        ),
        Scenario(
            "payload",
            "eq. (45) tracking, link 2 mass +108 % at its tip, nominal design",
            "Sec V.D, Figs. 15-16",
            "tracking",
            4.0,
            ("smc", "ctc"),
            ("smc", "ctc", "none"),
            payload=True,
        ),
        Scenario(
            "position",
            "two-step positioning: steer the elbow, lock it, move the shoulder",
            "Sec II",
            "position",
            6.0,
            ("smc",),
            ("smc", "ctc", "pd"),
        ),
    )
}

CONTROLLERS: dict[str, str] = {
    "smc": f"sliding mode with boundary layer, eqs. (48)-(49): lambda {LAMBDA:g}, Phi {PHI:g}, "
    f"eta {ETA:g}",
    "ctc": f"computed torque on eq. (39): Kp = lambda^2 = {KP:g}, Kd = 2 lambda = {KD:g}",
    "pd": "shoulder PD scaled by H11 with the elbow locked (position: no steering step)",
    "none": "zero torque",
}

#: Position scenario defaults [rad] and tolerances.
POSITION_Q_TARGET = math.radians(45.0)
POSITION_Z_TARGET = math.radians(20.0)
POSITION_Q_TOL = math.radians(1.0)  # lock tolerance 0.5 deg + the brake's stopping travel
POSITION_Z_TOL = math.radians(0.5)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError listing the known ones otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


@functools.cache
def nominal_params() -> ArmParams:
    """The controllers' model: Table 1 as read from the MJCF (no payload); compiled once."""
    return arm_params(build_model(PlantConfig(ideal=True)))


def plant_config(
    scenario: Scenario, *, ideal: bool | None = None, payload_mass: float | None = None
) -> PlantConfig:
    """The plant options of a scenario, with command-line overrides."""
    mass = payload_mass
    if mass is None:
        mass = PAYLOAD_FACTOR * nominal_params().m2 if scenario.payload else 0.0
    return PlantConfig(
        ideal=scenario.ideal if ideal is None else ideal,
        uncertainty=scenario.uncertainty,
        payload_mass=mass,
    )


def make_controller(
    scenario: Scenario,
    name: str,
    params: ArmParams,
    *,
    q_target: float | None = None,
    z_target: float | None = None,
    **gains: Any,
) -> Controller:
    """Builds controller ``name`` for ``scenario`` on the nominal ``params``.

    ``gains`` (scalars or (B,) arrays) override the law's defaults: lam, phi, eta,
    upsilon_f, upsilon_b for smc; kp, kd for ctc and pd (in ``position`` they go to the
    steering law).
    """
    if name not in scenario.allowed:
        raise ValueError(
            f"controller {name!r} does not apply to scenario {scenario.name!r}; "
            f"allowed: {', '.join(scenario.allowed)}"
        )
    allowed = GAINS.get(name, ())
    unknown = sorted(set(gains) - set(allowed))
    if unknown:
        raise ValueError(
            f"gain {unknown[0]!r} does not apply to controller {name!r}; "
            f"allowed: {', '.join(allowed) or 'none'}"
        )
    if scenario.kind == "position":
        qt = POSITION_Q_TARGET if q_target is None else q_target
        zt = POSITION_Z_TARGET if z_target is None else z_target
        if name == "pd":
            return JointPD(params, MinimumJerk(0.0, zt, 1.5), **gains)
        return TwoStepPosition(params, q_target=qt, z_target=zt, steer=name, gains=gains)
    reference = (
        CosineTracking()
        if scenario.kind == "tracking"
        else Step(math.pi / 3 if q_target is None else q_target)
    )
    if name == "smc":
        return SlidingMode(params, reference, **gains)
    if name == "ctc":
        return ComputedTorque(params, reference, **gains)
    return _Passive(NoControl(), reference)


#: Gains each controller accepts (``make_controller(..., **gains)``, sweeps).
GAINS: dict[str, tuple[str, ...]] = {
    "smc": ("lam", "phi", "eta", "upsilon_f", "upsilon_b"),
    "ctc": ("kp", "kd"),
    "pd": ("kp", "kd"),
    "none": (),
}


class _Passive:
    """Wraps a controller so that its log carries the elbow reference (for metrics)."""

    def __init__(self, inner: Controller, reference: Any) -> None:
        self.inner, self.reference = inner, reference
        self.telemetry: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """Resets the wrapped controller."""
        self.inner.reset()

    def __call__(self, obs: Any) -> Any:
        """The wrapped controller's torque; the reference goes to the telemetry."""
        if not self.telemetry or self.telemetry["q_ref"].shape != obs.t.shape:
            self.telemetry = {k: np.zeros(obs.t.shape) for k in ("q_ref", "qd_ref", "qdd_ref")}
        tm = self.telemetry
        self.reference(obs.t, tm["q_ref"], tm["qd_ref"], tm["qdd_ref"])
        return self.inner(obs)
