"""What a sweep varies: the parameters, the spec, its variants, and the TOML format."""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twin.plant.config import PlantConfig
from twin.scenarios.metrics import HEADLINE
from twin.scenarios.registry import GAINS, SCENARIOS, get_scenario, make_controller, nominal_params

#: Sweepable parameters: name -> (group, lower bound, upper bound or None, meaning).
#: The bounds are the parameter's domain (a quick first check with a plain message); the
#: exact rules (Nyquist, b-bound < 1, strictly positive gains) belong to ``PlantConfig`` and
#: the controllers, which judge every value too (``_check_owner``).
PARAMETERS: dict[str, tuple[str, float, float | None, str]] = {
    "payload_mass": ("plant", 0.0, None, "payload at the payload body [kg]"),
    "payload_distance": ("plant", 0.0, None, "elbow to payload along link 2 [m]"),
    "uncertainty_f": ("plant", 0.0, None, "Sec IV amplitude on f (needs the uncertainty on)"),
    "uncertainty_b": ("plant", 0.0, None, "Sec IV amplitude on b"),
    "friction_viscous": ("plant", 0.0, None, "shoulder viscous friction [N m s/rad]"),
    "friction_coulomb": ("plant", 0.0, None, "shoulder Coulomb friction [N m]"),
    "tach_noise_std": ("plant", 0.0, None, "tachometer noise [rad/s rms]"),
    "tach_resolution": ("plant", 0.0, None, "tachometer A/D resolution [rad/s]"),
    "velocity_filter_hz": ("plant", 0.0, None, "passive-velocity filter cut-off [Hz]"),
    "brake_engage_latency": ("plant", 0.0, None, "brake engage latency [s]"),
    "lam": ("gain", 0.0, None, "SMC lambda [1/s]"),
    "phi": ("gain", 0.0, None, "SMC boundary layer Phi [rad/s]"),
    "eta": ("gain", 0.0, None, "SMC reaching rate eta [rad/s^2]"),
    "upsilon_f": ("gain", 0.0, None, "SMC bound on f's uncertainty"),
    "upsilon_b": ("gain", 0.0, None, "SMC bound on b's uncertainty"),
    "kp": ("gain", 0.0, None, "CTC / PD position gain [1/s^2]"),
    "kd": ("gain", 0.0, None, "CTC / PD rate gain [1/s]"),
    "z0": ("state", -math.pi, math.pi, "initial shoulder angle [rad]"),
    "q0": ("state", -math.pi, math.pi, "initial elbow angle [rad]"),
    "zd0": ("state", -50.0, 50.0, "initial shoulder rate [rad/s]"),
    "qd0": ("state", -50.0, 50.0, "initial elbow rate [rad/s]"),
    "seed": ("seed", 0.0, None, "seed of the variant's generator"),
}
#: Metrics summarized (mean, median, p95, max) when present.
SUMMARY_METRICS = HEADLINE


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        scenario: Scenario name.
        controllers: Controllers, each run on every variant.
        grid: Parameter -> values; the variants are their cartesian product.
        samples: Monte Carlo variants drawn uniformly from ``ranges`` (0: grid only).
        ranges: Parameter -> (low, high) for Monte Carlo.
        seed: Seed of the Monte Carlo draw and base of the variants' seeds.
        duration: Simulated time per run [s] (None: the scenario's).
        ideal: Override the scenario's ideal switch (None: keep).
        chunk: Variants per batch.
    """

    scenario: str
    controllers: tuple[str, ...] = ()
    grid: Mapping[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    samples: int = 0
    ranges: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    seed: int = 0
    duration: float | None = None
    ideal: bool | None = None
    chunk: int = 64

    def __post_init__(self) -> None:
        scenario = get_scenario(self.scenario)
        for c in self.controllers:
            if c not in scenario.allowed:
                raise ValueError(
                    f"controller {c!r} does not apply to scenario {self.scenario!r}"
                    f"; allowed: {', '.join(scenario.allowed)}"
                )
        for name, value in (("samples", self.samples), ("chunk", self.chunk), ("seed", self.seed)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"sweep {name} must be a non-negative integer, got {value!r}")
        if self.chunk < 1:
            raise ValueError(f"sweep chunk must be >= 1, got {self.chunk!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"sweep duration must be finite and > 0 s, got {self.duration!r}")
        for name, values in self.grid.items():
            _check_name(name)
            if len(values) == 0:
                raise ValueError(f"grid parameter {name!r} has no values")
            for v in values:
                _check_value(name, v)
        for name, bounds in self.ranges.items():
            _check_name(name)
            if len(bounds) != 2 or not bounds[0] <= bounds[1]:
                raise ValueError(
                    f"range of {name!r} must be [low, high] with low <= high, got {list(bounds)!r}"
                )
            for v in bounds:
                _check_value(name, v)
        if self.ranges and not self.samples:
            raise ValueError("Monte Carlo ranges need samples > 0")
        if not self.grid and not self.samples:
            raise ValueError("empty sweep: give grid values or Monte Carlo samples")
        gains = {n for n in (*self.grid, *self.ranges) if PARAMETERS[n][0] == "gain"}
        usable = {g for c in self.names for g in GAINS[c]}
        for g in sorted(gains - usable):  # a gain applies to the controllers that have it
            raise ValueError(
                f"gain {g!r} applies to none of the controllers "
                f"{', '.join(self.names)}; their gains: {', '.join(sorted(usable))}"
            )
        for name, values in (*self.grid.items(), *self.ranges.items()):
            for v in values:
                self._check_owner(name, v)

    def _check_owner(self, name: str, value: float) -> None:
        """Lets the owner of a parameter judge a value: PlantConfig or the twin.controllers."""
        group = PARAMETERS[name][0]
        try:
            if group == "plant":
                PlantConfig(**{name: value})
            elif group == "gain":
                scenario = get_scenario(self.scenario)
                for c in self.names:
                    if name in GAINS[c]:
                        make_controller(scenario, c, nominal_params(), **{name: value})
        except ValueError as err:
            raise ValueError(f"sweep parameter {name}: {err}") from None

    @property
    def names(self) -> tuple[str, ...]:
        """The controllers run (the scenario's default set if none were given)."""
        return self.controllers or SCENARIOS[self.scenario].controllers


def _check_name(name: str) -> None:
    if name not in PARAMETERS:
        raise ValueError(f"unknown sweep parameter {name!r}; allowed: {', '.join(PARAMETERS)}")


def _check_value(name: str, value: Any) -> None:
    _, low, high, _ = PARAMETERS[name]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"sweep parameter {name} must be a finite number, got {value!r}")
    if value < low or (high is not None and value > high):
        bound = f">= {low:g}" if high is None else f"in [{low:g}, {high:g}]"
        raise ValueError(f"sweep parameter {name} must be {bound}, got {value!r}")


def variants(spec: SweepSpec) -> list[dict[str, float]]:
    """The variants in a fixed order: the grid's product, then the Monte Carlo draws."""
    names = list(spec.grid)
    out = (
        [
            dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(spec.grid[n] for n in names))
        ]
        if names
        else []
    )
    if spec.samples:
        rng = np.random.default_rng(spec.seed)
        draws = {n: rng.uniform(lo, hi, spec.samples) for n, (lo, hi) in spec.ranges.items()}
        base = out or [{}]
        out = [
            {**b, **{n: float(d[i]) for n, d in draws.items()}}
            for i in range(spec.samples)
            for b in base
        ]
    return out


def load_spec(path: Path) -> SweepSpec:
    """Reads a sweep TOML file (see docs/sweeps.md).

    Raises:
        ValueError: The file does not parse, or names an unknown key or parameter.
    """
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"sweep file {str(path)!r} does not parse: {exc}") from None
    known = {"scenario", "controllers", "grid", "monte_carlo", "duration", "ideal", "chunk", "seed"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(
            f"unknown key {unknown[0]!r} in {str(path)!r}; allowed: {', '.join(sorted(known))}"
        )
    if "scenario" not in data:
        raise ValueError(f"sweep file {str(path)!r} has no 'scenario'")
    mc = data.get("monte_carlo", {})
    return SweepSpec(
        scenario=data["scenario"],
        controllers=tuple(data.get("controllers", ())),
        grid={
            k: tuple(v) if isinstance(v, list) else (v,) for k, v in data.get("grid", {}).items()
        },
        samples=mc.get("samples", 0),
        ranges={k: tuple(v) for k, v in mc.get("ranges", {}).items()},
        seed=data.get("seed", mc.get("seed", 0)),
        duration=data.get("duration"),
        ideal=data.get("ideal"),
        chunk=data.get("chunk", 64),
    )
