"""What a sweep varies: the spec, its variants, and the TOML file.

The parameters are those of ``twin run --set`` (``twin.scenarios.parameters``), judged by
the same rules; ``ctrl.NAME`` varies a controller's constructor keyword.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twin.rig.faults import as_faults
from twin.scenarios.controllers import parse_controller
from twin.scenarios.metrics import HEADLINE
from twin.scenarios.parameters import INTEGER, TEXT, check, run_faults
from twin.scenarios.registry import get_scenario
from twin.scenarios.runs import check_ctrl_keywords

#: Metrics summarized (mean, median, p95, max) when present.
SUMMARY_METRICS = HEADLINE


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        scenario: Scenario name.
        controllers: Controller SPECs (built-in names, ``module:Class``, ``file.py:Class``),
            each run on every variant.
        grid: Parameter -> values; the variants are their cartesian product.
        samples: Monte Carlo variants drawn uniformly from ``ranges`` (0: grid only).
        ranges: Parameter -> (low, high) for Monte Carlo.
        seed: Seed of the Monte Carlo draw and base of the variants' seeds.
        duration: Simulated time per run [s] (None: the scenario's).
        ideal: Override the scenario's ideal switch (None: keep).
        chunk: Variants per batch.
        faults: Scheduled faults of every variant (texts ``NAME[:JOINT][=VALUE]@START
            [+DURATION]``); a ``fault`` grid adds one per variant, ``fault_start`` moves them.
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
    faults: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        scenario = get_scenario(self.scenario)
        specs = [parse_controller(c) for c in self.names]
        keys = [c.name for c in specs]
        for key in keys:
            if keys.count(key) > 1:
                raise ValueError(f"controller {key!r} is given twice (rows are keyed by name)")
        for c in specs:
            c.factory(scenario.kind)  # a built-in that does not apply: refused here
        for name, value in (("samples", self.samples), ("chunk", self.chunk), ("seed", self.seed)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"sweep {name} must be a non-negative integer, got {value!r}")
        if self.chunk < 1:
            raise ValueError(f"sweep chunk must be >= 1, got {self.chunk!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"sweep duration must be finite and > 0 s, got {self.duration!r}")
        for name, values in self.grid.items():
            if len(values) == 0:
                raise ValueError(f"grid parameter {name!r} has no values")
            for v in values:
                check(name, v)
        for name, bounds in self.ranges.items():
            if name in INTEGER or name in TEXT:
                what = "whole numbers" if name in INTEGER else "fault texts"
                raise ValueError(f"parameter {name} takes {what}: give it grid values, not a range")
            if len(bounds) != 2 or not bounds[0] <= bounds[1]:
                raise ValueError(
                    f"range of {name!r} must be [low, high] with low <= high, got {list(bounds)!r}"
                )
            for v in bounds:
                check(name, v)
        if self.ranges and not self.samples:
            raise ValueError("Monte Carlo ranges need samples > 0")
        if not self.grid and not self.samples:
            raise ValueError("empty sweep: give grid values or Monte Carlo samples")
        check_ctrl_keywords(specs, scenario, [*self.grid, *self.ranges])
        self._check_ctrl_values(specs, scenario.kind)
        self._check_faults()

    def _check_faults(self) -> None:
        """The common faults, and every variant's faults when the sweep varies them."""
        if isinstance(self.faults, str) or not all(isinstance(f, str) for f in self.faults):
            raise ValueError(f"sweep faults must be a list of fault texts, got {self.faults!r}")
        as_faults(self.faults)
        varied = {"fault", "fault_start"} & {*self.grid, *self.ranges}
        if varied:  # e.g. fault_start without a fault, or two faults moved onto each other
            for v in variants(self):
                run_faults(self.faults, v)

    def _check_ctrl_values(self, specs: list, kind: str) -> None:
        """Lets each controller judge its ``ctrl.*`` values (bad gains refused up front)."""
        for name, values in (*self.grid.items(), *self.ranges.items()):
            if not name.startswith("ctrl."):
                continue
            key = name[len("ctrl.") :]
            for c in specs:
                if c.accepts(kind, key):
                    for v in values:
                        try:
                            c.build(kind, {key: v})
                        except ValueError as err:
                            raise ValueError(f"sweep parameter {name}: {err}") from None

    @property
    def names(self) -> tuple[str, ...]:
        """The controller SPECs run (the scenario's default set if none were given)."""
        return self.controllers or get_scenario(self.scenario).controllers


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


def read_sweep_file(path: Path) -> SweepSpec:
    """Reads a sweep TOML file (see docs/sweeps.md).

    Raises:
        ValueError: The file does not parse, or names an unknown key or parameter.
    """
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"sweep file {str(path)!r} does not parse: {exc}") from None
    known = {
        "scenario",
        "controllers",
        "grid",
        "monte_carlo",
        "duration",
        "ideal",
        "chunk",
        "seed",
        "faults",
    }
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(
            f"unknown key {unknown[0]!r} in {str(path)!r}; allowed: {', '.join(sorted(known))}"
        )
    if "scenario" not in data:
        raise ValueError(f"sweep file {str(path)!r} has no 'scenario'")
    mc = data.get("monte_carlo", {})
    grid = _dotted(data.get("grid", {}))
    faults = data.get("faults", [])
    return SweepSpec(
        scenario=data["scenario"],
        controllers=tuple(data.get("controllers", ())),
        grid={k: tuple(v) if isinstance(v, list) else (v,) for k, v in grid.items()},
        samples=mc.get("samples", 0),
        ranges={k: tuple(v) for k, v in _dotted(mc.get("ranges", {})).items()},
        seed=data.get("seed", mc.get("seed", 0)),
        duration=data.get("duration"),
        ideal=data.get("ideal"),
        chunk=data.get("chunk", 64),
        faults=tuple(faults) if isinstance(faults, list) else faults,
    )


def _dotted(table: Mapping[str, Any]) -> dict[str, Any]:
    """``ctrl.kp = [...]`` (a sub-table in TOML) and ``"ctrl.kp" = [...]`` alike."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == "ctrl" and isinstance(value, dict):
            out.update({f"ctrl.{k}": v for k, v in value.items()})
        else:
            out[key] = value
    return out
