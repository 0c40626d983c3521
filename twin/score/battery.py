"""The scorecard's battery: robustness criteria, their levels, and each scenario's success rule.

Following the robustness leaderboard of the double_pendulum project (RealAIGym,
https://github.com/dfki-ric-underactuated-lab/double_pendulum, ``analysis/benchmark.py``):
model inaccuracies one parameter at a time, measurement noise, torque noise, torque
response, time delay and perturbations, each scored as successes / runs; adapted to this
rig with its own criteria (payload, brake latency, converter bits, encoder counts).  Every
level is a set of parameter values of ``twin run --set`` (``twin.scenarios.parameters``),
so any scorecard run can be repeated alone with ``twin run SCENARIO --set ...``.

The controller always keeps the nominal model (``twin.plant.nominal``): every criterion
changes the plant, its sensors or its actuator, never what the controller was told.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from twin.plant.arm import Arm, paper_arm
from twin.plant.config import (
    CONVERTER_BITS,
    FRICTION_KINDS,
    LINK_KINDS,
    SAMPLE_RATE_HZ,
    PlantConfig,
)
from twin.plant.config import TACH_RESOLUTION as TACH_RES
from twin.plant.nominal import NOMINAL
from twin.scenarios.registry import POSITION_Q_TOL, POSITION_Z_TOL, STEP_HOLD_FROM

MODEL_SPAN = 0.25  # +-25 % (the issue; RealAIGym varies its model parameters similarly)
MODEL_SCALES = ("m1_scale", "m2_scale", "I1_scale", "I2_scale", "lc1_scale", "lc2_scale")
PAYLOAD_SPAN = 2.08  # x m2: the paper's +108 % (Sec V.D) and as far beyond again
TOLERANCE_DEG = 1.0  # default success tolerance [deg] (the rules)


@dataclasses.dataclass(frozen=True)
class Criterion:
    """One robustness test: a perturbation swept over levels.

    Attributes:
        name: Key in the scorecard (``model``, ``delay``, ...).
        title: What is varied, for people.
        unit: The level's unit (x-axis label).
        levels: Full battery levels, in the level's unit.
        quick: ``--quick`` levels (same ends, fewer points).
        values: Level -> parameter values of one run (a dict per *part*: the model
            criterion has one part per model parameter).
        repeats: Seeded repeats per level in the full battery (random criteria > 1).
        kinds: Scenario kinds it applies to (brake latency: only where the brake acts).
    """

    name: str
    title: str
    unit: str
    levels: tuple[float, ...]
    quick: tuple[float, ...]
    values: Callable[[float], Mapping[str, Mapping[str, Any]]]
    repeats: int = 1
    kinds: tuple[str, ...] = ("tracking", "step", "position")


def _lin(low: float, high: float, n: int) -> tuple[float, ...]:
    return tuple(round(float(x), 12) for x in np.linspace(low, high, n))  # 1.0 exactly


def nominal_friction() -> tuple[float, float]:
    """The shoulder's (viscous [N m s/rad], Coulomb [N m]) friction of the MJCF."""
    from twin.plant.mjcf import shoulder_friction  # MuJoCo only when the battery runs

    return shoulder_friction(PlantConfig())


def _model(factor: float) -> dict[str, dict[str, Any]]:
    viscous, coulomb = nominal_friction()
    parts: dict[str, dict[str, Any]] = {p.removesuffix("_scale"): {p: factor} for p in MODEL_SCALES}
    parts["friction_viscous"] = {"friction_viscous": factor * viscous}
    parts["friction_coulomb"] = {"friction_coulomb": factor * coulomb}
    return parts


def _bits(bits: float) -> dict[str, dict[str, Any]]:
    # the +-5 V range is kept: the tachometer's resolution grows as the bits drop
    b = round(bits)
    return {"": {"converter_bits": b, "tach_resolution": TACH_RES * 2.0 ** (CONVERTER_BITS - b)}}


def _one(name: str, scale: float = 1.0, cast: Callable[[float], Any] = float) -> Callable:
    return lambda level: {"": {name: cast(level * scale)}}


CRITERIA: tuple[Criterion, ...] = (
    Criterion(
        "model",
        "model inaccuracies: m1, m2, I1, I2, lc1, lc2, viscous and Coulomb friction, one at a time",
        "x nominal",
        _lin(1 - MODEL_SPAN, 1 + MODEL_SPAN, 21),
        _lin(1 - MODEL_SPAN, 1 + MODEL_SPAN, 3),
        _model,
    ),
    Criterion(
        "velocity_noise",
        "velocity measurement noise on the tachometer and the elbow-rate estimate",
        "rad/s rms",
        _lin(0.0, 1.0, 11),
        _lin(0.0, 1.0, 3),
        lambda s: {"": {"tach_noise_std": s, "elbow_rate_noise_std": s}},
        repeats=3,
    ),
    Criterion(
        "torque_noise",
        "noise on the applied shoulder torque",
        "N m rms",
        _lin(0.0, 10.0, 11),
        _lin(0.0, 10.0, 3),
        _one("torque_noise_std"),
        repeats=3,
    ),
    Criterion(
        "torque_response",
        "motor response tau_k = tau_k-1 + k (tau_des - tau_k-1)",
        "k",
        _lin(0.1, 2.0, 20),
        (0.1, 1.0, 2.0),
        _one("torque_response"),
    ),
    Criterion(
        "delay",
        "computation delay of the torque command",
        "ms",
        _lin(0.0, 40.0, 21),
        _lin(0.0, 40.0, 3),
        _one("compute_delay", SAMPLE_RATE_HZ / 1000.0, round),
    ),
    Criterion(
        "perturbations",
        "random Gaussian torque pulses on both joints (1 per s per joint, 20 ms wide)",
        "N m peak",
        _lin(0.0, 1.0, 11),
        _lin(0.0, 1.0, 3),
        _one("perturbation_torque"),
        repeats=3,
    ),
    Criterion(
        "payload",
        "payload at the tip of link 2, unknown to the controller (Sec V.D: 1.08 x m2)",
        "x m2",
        _lin(0.0, PAYLOAD_SPAN, 21),
        _lin(0.0, PAYLOAD_SPAN, 3),
        _one("payload_mass", NOMINAL.m2),
    ),
    Criterion(
        "brake_latency",
        "brake engage latency",
        "ms",
        _lin(0.0, 200.0, 11),
        _lin(0.0, 200.0, 3),
        _one("brake_engage_latency", 1e-3),
        kinds=("position",),
    ),
    Criterion(
        "converter_bits",
        "bits of the D/A and the tachometer A/D (same +-5 V range)",
        "bits",
        _lin(6, 16, 11),
        (6.0, 12.0, 16.0),
        _bits,
    ),
    Criterion(
        "encoder_counts",
        "encoder counts per revolution on both joints",
        "counts/rev",
        (125.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0, 8000.0),
        (250.0, 1000.0, 4000.0),
        _one("encoder_counts", cast=round),
    ),
)
QUICK_REPEATS = 1  # --quick: one seed per level (the full battery: Criterion.repeats)


def arm_criteria(arm: Arm | None = None) -> tuple[Criterion, ...]:
    """The battery for ``arm``: :data:`CRITERIA`, its model and payload on the arm's parts.

    The paper's arm keeps the paper's names (``m1_scale`` ...; its cards are pinned).
    Another arm's ``model`` criterion has one part per link's mass, inertia and centre of
    mass (``link<i>.mass_scale`` ...) and per motor's friction (``<joint>.friction_*``,
    from the description's values); its ``payload`` is in units of the payload link's
    mass.  The other criteria act on every sensor, motor and brake of the arm already.
    """
    if arm is None or arm == paper_arm():
        return CRITERIA
    link = arm.payload_link
    mass = arm.links[link].mass
    out = []
    for c in CRITERIA:
        if c.name == "model":
            c = dataclasses.replace(
                c,
                title="model inaccuracies: every link's mass, inertia and centre of mass, every "
                "motor's viscous and Coulomb friction, one at a time",
                values=functools.partial(_arm_model, arm),
            )
        if c.name == "payload":
            c = dataclasses.replace(
                c,
                title=f"payload at the tip of link {link + 1}, unknown to the controller",
                unit=f"x link {link + 1} mass",
                values=_one("payload_mass", mass),
            )
        out.append(c)
    return tuple(out)


def _arm_model(arm: Arm, factor: float) -> dict[str, dict[str, Any]]:
    """One part per link parameter and motor friction of ``arm``, at ``factor`` x nominal."""
    parts: dict[str, dict[str, Any]] = {}
    for i in range(arm.n):
        for what in LINK_KINDS:
            key = f"link{i + 1}.{what}_scale"
            parts[key.removesuffix("_scale")] = {key: factor}
    for i in arm.motor_index:
        j = arm.joints[i]
        for what in FRICTION_KINDS:
            parts[f"{j.name}.{what}"] = {f"{j.name}.{what}": factor * getattr(j, what)}
    return parts


@dataclasses.dataclass(frozen=True)
class Success:
    """A scenario's success rule, declared before any run and printed with the card.

    Attributes:
        text: The rule in words.
        metric: The metric plotted against the level (the row key) [deg].
        threshold: Its success bound [deg].
    """

    text: str
    metric: str
    threshold: float

    def judge(self, row: Mapping[str, Any]) -> bool:
        """Whether a result row (a sweep row) is a success."""
        if row.get("failed") or row.get("stop_hits", 1) != 0:
            return False
        if self.metric == "position_error_deg":
            return bool(row.get("success"))
        value = row.get(self.metric)
        return value is not None and math.isfinite(value) and abs(value) <= self.threshold

    def value(self, row: Mapping[str, Any]) -> float:
        """The row's metric [deg] (NaN for a failed run)."""
        if row.get("failed"):
            return math.nan
        if self.metric == "position_error_deg":  # any arm: its largest passive-joint error
            v = row.get("position_error_deg", row.get("final_elbow_error_deg"))
        else:
            v = row.get(self.metric)
        return math.nan if v is None else abs(float(v))


def success_rule(kind: str, tolerance: float = TOLERANCE_DEG, arm: Arm | None = None) -> Success:
    """The success rule of a scenario kind (tracking, step, position) on ``arm``.

    The paper's arm: its elbow and shoulder; another arm: the joints of q = [q_act; q_pas]
    (tracking: the RMS over them; step: each), every joint (position), any stop.

    Raises:
        ValueError: A kind the scorecard does not judge.
    """
    paper = arm is None or arm == paper_arm()
    q = "elbow" if paper else "joints of q (" + ", ".join(arm.names[i] for i in arm.q_index) + ")"
    stop = "shoulder stop hit" if paper else "stop hit"
    if kind == "tracking":
        what = "RMS elbow error" if paper else f"RMS error over the {q}"
        return Success(
            f"{what} <= {tolerance:g} deg over the run and no {stop}", "rms_error_deg", tolerance
        )
    if kind == "step":
        return Success(
            f"{'elbow' if paper else 'each of the ' + q} within {tolerance:g} deg of the target "
            f"from {STEP_HOLD_FROM:g} s on and no {stop}",
            "hold_error_deg",
            tolerance,
        )
    if kind == "position":
        passive, motor = ("elbow", "shoulder") if paper else ("every passive joint", "every motor")
        return Success(
            f"the two-step rule: {'brake' if paper else 'every brake'} engaged at the end, "
            f"{passive} within {math.degrees(POSITION_Q_TOL):g} deg, {motor} within "
            f"{math.degrees(POSITION_Z_TOL):g} deg, no stop hit",
            "position_error_deg",
            math.degrees(POSITION_Q_TOL),
        )
    raise ValueError(f"the scorecard judges tracking, step and position, not {kind!r}")


def wilson(successes: int, runs: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate (z = 1.96: two-sided 95 %).

    Returns:
        (low, high); (0, 1) for no runs.
    """
    if runs == 0:
        return 0.0, 1.0
    p = successes / runs
    denom = 1.0 + z * z / runs
    centre = (p + z * z / (2 * runs)) / denom
    half = z * math.sqrt(p * (1 - p) / runs + z * z / (4 * runs * runs)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends (no rounding)
    high = 1.0 if successes == runs else min(1.0, centre + half)
    return low, high
