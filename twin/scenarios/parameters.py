"""The named parameters of a run, the same for ``twin run --set`` and every sweep variant.

A parameter is a plant option (``payload_mass``, ``friction_coulomb``, sensor and brake
options, delays and overruns; judged by ``PlantConfig``), an initial state (``z0``, ``q0``,
``zd0``, ``qd0``), the ``seed``, a fault (``fault``: one more scheduled fault as text, or
``none``; ``fault_start``: the start time of every fault of the run), or a controller
constructor keyword ``ctrl.NAME`` (judged by the controller's constructor).  :func:`setup`
turns a mapping of values into what one run needs, so one run and one sweep variant with
the same values are the same thing spelled the same way.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from twin.plant.config import (
    DELAYS,
    JOINT_FRICTION,
    LINK_SCALE,
    MAX_DELAY_SAMPLES,
    MAX_ENCODER_COUNTS,
    RATED_TORQUE,
    SAMPLE_RATE_HZ,
    PlantConfig,
    per_part,
)
from twin.plant.nominal import NOMINAL
from twin.rig.faults import SYNTAX, Fault, as_faults, parse_fault

CTRL_PREFIX = "ctrl."
#: A payload beyond this many times m2 is not a payload of this arm (Sec V.D used 1.08).
PAYLOAD_MAX_FACTOR = 10.0
PAYLOAD_MAX = PAYLOAD_MAX_FACTOR * NOMINAL.m2
#: A payload sits on link 2 (l2 from the elbow to the tip) or on a bracket as long again.
PAYLOAD_DISTANCE_MAX = 2.0 * NOMINAL.l2
#: A link factor beyond 10 describes another arm (or a unit slip).
SCALE_MAX = 10.0
#: A fault starts within a day of simulated time (a later start is a typo).
DAY_S = 86400.0
#: The largest seed (numpy's int64; a sweep adds variant numbers to it).
SEED_MAX = 2**63 - 1

#: Parameters: name -> (group, lower bound, upper bound, meaning).  The bounds are each
#: parameter's documented plausible range (docs/sweeps.md "Parameters"; physical where
#: one exists: the rated torque, the Nyquist rate, link 2's length), refused outside it;
#: the exact rules (b-bound < 1, ...) belong to ``PlantConfig``, which judges every plant
#: value too.  ``fault`` is text (its rules: ``twin.rig.faults.FAULTS``).
PARAMETERS: dict[str, tuple[str, float, float, str]] = {
    "payload_mass": ("plant", 0.0, PAYLOAD_MAX, "payload at the payload body [kg]"),
    "payload_distance": ("plant", 0.0, PAYLOAD_DISTANCE_MAX, "elbow to payload along link 2 [m]"),
    "uncertainty_f": ("plant", 0.0, 10.0, "Sec IV amplitude on f (needs the uncertainty on)"),
    "uncertainty_b": ("plant", 0.0, 1.0, "Sec IV amplitude on b"),
    "uncertainty_cap": (
        "plant",
        0.0,
        10 * RATED_TORQUE,
        "bound on the Sec IV torque [N m] (default: rated)",
    ),
    "friction_viscous": ("plant", 0.0, 100.0, "shoulder viscous friction [N m s/rad]"),
    "friction_coulomb": ("plant", 0.0, RATED_TORQUE, "shoulder Coulomb friction [N m]"),
    "tach_noise_std": ("plant", 0.0, 10.0, "tachometer noise [rad/s rms]"),
    "tach_resolution": ("plant", 0.0, 1.0, "tachometer A/D resolution [rad/s]"),
    "tach_scale": ("plant", 0.0, 10.0, "tachometer gain: reads tach_scale x rate + bias [-]"),
    "tach_bias": ("plant", -1.0, 1.0, "tachometer offset before the A/D [rad/s]"),
    "velocity_filter_hz": ("plant", 0.0, SAMPLE_RATE_HZ / 2, "elbow-rate filter cut-off [Hz]"),
    "brake_engage_latency": ("plant", 0.0, 1.0, "brake engage latency [s]"),
    "brake_release_latency": ("plant", 0.0, 1.0, "brake release latency [s]"),
    "compute_delay": ("plant", 0, MAX_DELAY_SAMPLES, "command of sample k applied from k + d"),
    "shoulder_encoder_delay": ("plant", 0, MAX_DELAY_SAMPLES, "shoulder encoder [samples]"),
    "elbow_encoder_delay": ("plant", 0, MAX_DELAY_SAMPLES, "elbow encoder and rate [samples]"),
    "tach_delay": ("plant", 0, MAX_DELAY_SAMPLES, "tachometer delay [samples]"),
    "overrun_probability": ("plant", 0.0, 1.0, "chance per sample of a missed D/A update"),
    "fault": ("fault", 0.0, 0.0, f"one more fault {SYNTAX} (text), or none"),
    "fault_start": ("fault", 0.0, DAY_S, "start [s] of every fault of the run (for @START)"),
    "brake_holding_torque": ("plant", 0.0, 10 * RATED_TORQUE, "brake static holding torque [N m]"),
    "brake_kinetic_ratio": ("plant", 0.0, 1.0, "brake kinetic (slip) / holding torque"),
    "brake_relock_rate": ("plant", 0.0, 100.0, "slip rate below which the brake locks [rad/s]"),
    "converter_bits": ("plant", 1, 24, "bits of the D/A and the tachometer A/D"),
    "encoder_counts": (
        "plant",
        1,
        MAX_ENCODER_COUNTS,
        "encoder counts per revolution (both joints)",
    ),
    "m1_scale": ("plant", 0.0, SCALE_MAX, "factor on link 1's mass (the controller keeps m1)"),
    "m2_scale": ("plant", 0.0, SCALE_MAX, "factor on link 2's mass"),
    "I1_scale": ("plant", 0.0, SCALE_MAX, "factor on link 1's inertia about its centre of mass"),
    "I2_scale": ("plant", 0.0, SCALE_MAX, "factor on link 2's inertia about its centre of mass"),
    "lc1_scale": ("plant", 0.0, SCALE_MAX, "factor on link 1's centre-of-mass distance lc1"),
    "lc2_scale": ("plant", 0.0, SCALE_MAX, "factor on link 2's centre-of-mass distance lc2"),
    "torque_response": ("plant", 0.0, 2.0, "motor response k per sample, 1 immediate"),
    "torque_noise_std": ("plant", 0.0, RATED_TORQUE, "noise on the applied joint torque [N m]"),
    "elbow_rate_noise_std": ("plant", 0.0, 10.0, "noise on the elbow-rate estimate [rad/s]"),
    "perturbation_torque": ("plant", 0.0, RATED_TORQUE, "peak of random torque pulses [N m]"),
    "perturbation_rate": ("plant", 0.0, 100.0, "torque pulses per second per joint [1/s]"),
    "perturbation_width": ("plant", 0.0, 1.0, "a torque pulse's width (std) [s]"),
    "z0": ("state", -math.pi, math.pi, "initial shoulder angle [rad]"),
    "q0": ("state", -math.pi, math.pi, "initial elbow angle [rad]"),
    "zd0": ("state", -50.0, 50.0, "initial shoulder rate [rad/s]"),
    "qd0": ("state", -50.0, 50.0, "initial elbow rate [rad/s]"),
    "seed": ("seed", 0.0, SEED_MAX, "seed of the run's generator (tachometer noise)"),
}
STATE = ("z0", "q0", "zd0", "qd0")
#: Whole numbers: a grid, not a Monte Carlo range.
INTEGER = ("seed", "converter_bits", "encoder_counts", *DELAYS)
TEXT = ("fault",)  # text values

Value = float | int | bool | str


def is_ctrl(name: str) -> bool:
    """Whether ``name`` is a controller constructor keyword (``ctrl.NAME``)."""
    return name.startswith(CTRL_PREFIX)


def parse_value(text: str) -> Value:
    """A command-line value: ``true``/``false``, an integer, or a float.

    Raises:
        ValueError: Anything else.
    """
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(low)
    except ValueError:
        pass
    try:
        return float(low)
    except ValueError:
        raise ValueError(f"{text!r} is not a number or true/false") from None


def parse_param(name: str, text: str) -> Value:
    """A command-line value of parameter ``name``: text for a text parameter, else a number."""
    return text.strip() if name in TEXT else parse_value(text)


def check(name: str, value: Any) -> None:
    """Validates one parameter value (name, domain, and the owner's rules for plant values).

    Raises:
        ValueError: Unknown name or a value outside its domain (one line).
    """
    if per_part(name):  # link<i>.mass_scale, <joint>.friction_coulomb: any arm's parts
        try:
            PlantConfig(**parts({name: value}))
        except ValueError as err:
            raise ValueError(str(err) if name in str(err) else f"parameter {name}: {err}") from None
        return
    if is_ctrl(name):
        key = name[len(CTRL_PREFIX) :]
        if not key.isidentifier():
            raise ValueError(f"parameter {name!r}: expected ctrl.NAME with a keyword NAME")
        ok = isinstance(value, bool | int | float) and (
            isinstance(value, bool) or math.isfinite(value)
        )
        if not ok:
            raise ValueError(
                f"parameter {name} must be a finite number or a boolean, got {value!r}"
            )
        return
    if name not in PARAMETERS:
        hint = f" (a controller keyword: ctrl.{name}?)" if name.isidentifier() else ""
        allowed = ", ".join(PARAMETERS)
        raise ValueError(
            f"unknown parameter {name!r}{hint}; allowed: {allowed}, ctrl.NAME, "
            "link<i>.{mass,inertia,com}_scale, <joint>.friction_{coulomb,viscous}"
        )
    group, low, high, _ = PARAMETERS[name]
    if name in TEXT:
        if not isinstance(value, str):
            raise ValueError(f"parameter {name} must be a fault {SYNTAX} or none, got {value!r}")
        if value != "none":
            try:
                parse_fault(value)
            except ValueError as err:
                raise ValueError(f"parameter {name}: {err}") from None
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"parameter {name} must be a finite number, got {value!r}")
    if value < low or (high is not None and value > high):
        unit = _unit(PARAMETERS[name][3])
        bound = f"in [{low:g}, {high:g}]{unit}"
        why = (
            f" ({PAYLOAD_MAX_FACTOR:g} x m2 = {PAYLOAD_MAX_FACTOR:g} x {NOMINAL.m2:g} kg; "
            "a mass in grams?)"
            if name == "payload_mass"
            else ""
        )
        raise ValueError(f"parameter {name} must be {bound}, got {value!r}{why}")
    if group == "seed" and value != int(value):
        raise ValueError(f"parameter seed must be a whole number, got {value!r}")
    if group == "plant":
        try:
            PlantConfig(**{name: value})
        except ValueError as err:
            raise ValueError(f"parameter {name}: {err}") from None


def _unit(meaning: str) -> str:
    """`` kg`` from ``"... [kg]"`` (empty without a unit)."""
    unit = meaning[meaning.rindex("[") + 1 : -1] if meaning.endswith("]") else ""
    return "" if unit in ("", "-") else f" {unit}"


@dataclasses.dataclass(frozen=True)
class RunSetup:
    """What one run needs, from a scenario's base config and parameter values.

    Attributes:
        config: The plant config.
        initial_state: (z, q, zd, qd) [rad, rad, rad/s, rad/s].
        seed: Seed of the run's generator.
        ctrl: Controller constructor keywords (``ctrl.`` stripped).
        faults: The run's scheduled faults.
    """

    config: PlantConfig
    initial_state: tuple[float, float, float, float]
    seed: int
    ctrl: dict[str, Value]
    faults: tuple[Fault, ...] = ()


def run_faults(faults: Sequence[Fault | str], values: Mapping[str, Any]) -> tuple[Fault, ...]:
    """The faults of a run: ``faults``, the ``fault`` parameter's, started at ``fault_start``.

    Raises:
        ValueError: A bad fault, ``fault_start`` without a fault, or overlapping faults.
    """
    out = list(as_faults(faults))
    extra = values.get("fault", "none")
    if extra != "none":
        out.append(parse_fault(extra))
    if "fault_start" in values:
        if not out:
            raise ValueError(
                "parameter fault_start: the run has no fault to start (give --fault or fault)"
            )
        out = [f.replace(start=float(values["fault_start"])) for f in out]
    return as_faults(out)


def setup(
    base: PlantConfig,
    values: Mapping[str, Any],
    seed: int,
    faults: Sequence[Fault | str] = (),
    initial_state: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
) -> RunSetup:
    """Applies parameter values (validated with :func:`check`) to a base config.

    Args:
        base: The scenario's plant config.
        values: Parameter name -> value.
        seed: The seed used when ``values`` has none.
        faults: The faults of every run (``--fault``; the ``fault`` parameter adds one).
        initial_state: The scenario's (z, q, zd, qd), where ``values`` has no
            ``z0 q0 zd0 qd0``.
    """
    for name, value in values.items():
        check(name, value)
    plant = plant_only(values) | parts(values, base)
    state = tuple(float(values.get(k, x)) for k, x in zip(STATE, initial_state, strict=True))
    return RunSetup(
        config=base.replace(**plant) if plant else base,
        initial_state=state,  # type: ignore[arg-type]
        seed=int(values["seed"]) if "seed" in values else int(seed),
        ctrl={k[len(CTRL_PREFIX) :]: v for k, v in values.items() if is_ctrl(k)},
        faults=run_faults(faults, values),
    )


def parts(values: Mapping[str, Any], base: PlantConfig | None = None) -> dict[str, Any]:
    """The per-link factors and per-joint frictions among ``values`` as PlantConfig fields.

    Over ``base``'s own, each sorted by name; {} when there are none.
    """
    out: dict[str, Any] = {}
    for field, pattern in (("link_scales", LINK_SCALE), ("joint_friction", JOINT_FRICTION)):
        given = {k: v for k, v in values.items() if pattern.fullmatch(k)}
        if given:
            mine = dict(getattr(base, field)) if base is not None else {}
            out[field] = tuple(sorted((mine | given).items()))
    return out


def plant_only(values: Mapping[str, Any]) -> dict[str, Any]:
    """The plant parameters among ``values`` (``PlantConfig`` fields), in their order."""
    return {k: v for k, v in values.items() if k in PARAMETERS and PARAMETERS[k][0] == "plant"}


def stack(values: list[Any]) -> Any:
    """One constructor value for a batch: the scalar if all agree, else a (B,) array."""
    first = values[0]
    if all(v == first and type(v) is type(first) for v in values):
        return first
    return np.array(values)
