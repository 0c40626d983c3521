"""What a sweep varies: the spec, its variants, and the TOML file.

The parameters are those of ``twin run --set`` (``twin.scenarios.parameters``), judged by
the same rules; ``ctrl.NAME`` varies a controller's constructor keyword.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twin.plant.arm import Arm, arm_names, arm_record, load_arm
from twin.rig.faults import as_faults
from twin.scenarios.controllers import check_unique, parse_controller
from twin.scenarios.metrics import HEADLINE
from twin.scenarios.parameters import INTEGER, TEXT, Value, check, run_faults
from twin.scenarios.plant_file import plant_value, read_plant
from twin.scenarios.registry import get_scenario
from twin.scenarios.runs import check_arm, check_ctrl_keywords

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
        plant: Plant parameter values of every variant (a plant file, ``--plant``), under
            each variant's grid and range values (a swept parameter overrides its value).
        base: Parameter values of every variant (``--set``: any name of ``twin run
            --set``, ``ctrl.NAME`` included, but ``seed``: the variants' seeds are
            ``seed``'s), over ``plant``'s and under each variant's grid and range values.
        arm: The arm of every variant: a shipped arm's name or a description's path
            (docs/arms.md; default the paper's).  Another arm runs the open-loop scenarios.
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
    plant: Mapping[str, Value] = dataclasses.field(default_factory=dict)
    arm: str = "paper"
    base: Mapping[str, Value] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self._check_types()
        self._check_plant()
        self._check_base()
        scenario = get_scenario(self.scenario)
        check_arm(scenario, self.description)
        specs = [parse_controller(c) for c in self.names]
        check_unique(specs)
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
        check_ctrl_keywords(specs, scenario, [*self.base, *self.grid, *self.ranges])
        self._check_ctrl_values(specs, scenario.kind)
        self._check_faults()

    def _check_types(self) -> None:
        """Types of every field (a TOML file or a library call may give anything)."""
        if not isinstance(self.scenario, str):
            raise ValueError(f"sweep scenario must be a name, got {self.scenario!r}")
        if isinstance(self.controllers, str) or not all(
            isinstance(c, str) for c in self.controllers
        ):
            raise ValueError(f"sweep controllers must be a list of SPECs, got {self.controllers!r}")
        if self.duration is not None and not _is_number(self.duration):
            raise ValueError(f"sweep duration must be a number of seconds, got {self.duration!r}")
        if self.ideal is not None and not isinstance(self.ideal, bool):
            raise ValueError(f"sweep ideal must be true or false, got {self.ideal!r}")
        for name, values in self.grid.items():
            if isinstance(values, str | bytes) or not isinstance(values, tuple | list):
                raise ValueError(
                    f"grid parameter {name!r} must be a list of values, got {values!r}"
                )
            for v in values:
                if not (_is_number(v) or isinstance(v, str)):
                    raise ValueError(f"grid parameter {name!r}: {v!r} is not a number or a text")
                if list(values).count(v) > 1:
                    raise ValueError(
                        f"grid parameter {name!r} gives {v!r} twice (rows would repeat)"
                    )
        for name, bounds in self.ranges.items():
            if not isinstance(bounds, tuple | list) or not all(_is_number(b) for b in bounds):
                raise ValueError(
                    f"range of {name!r} must be [low, high] with numbers, got {bounds!r}"
                )

    @property
    def description(self) -> Arm:
        """The arm, loaded (``twin.plant.arm.load_arm``, cached by the file's content)."""
        return _load(self.arm)

    def _check_plant(self) -> None:
        """The plant values: plant parameters only, each as a plant file takes it."""
        if not isinstance(self.plant, Mapping):
            raise ValueError(f"sweep plant must be a table of plant values, got {self.plant!r}")
        for name, value in self.plant.items():
            try:
                plant_value(name, value)
            except ValueError as err:
                raise ValueError(f"sweep plant value {name}: {err}") from None

    def _check_base(self) -> None:
        """The ``--set`` values: names and values as ``twin run --set`` takes them, no seed."""
        if not isinstance(self.base, Mapping):
            raise ValueError(f"sweep base must be a table of parameter values, got {self.base!r}")
        for name, value in self.base.items():
            if name == "seed":
                raise ValueError(
                    "--set seed: a sweep's seeds are --seed's (variant i runs seed + i); "
                    "give --seed, or --grid seed=... to vary them"
                )
            check(name, value)

    def _check_faults(self) -> None:
        """The common faults, and every variant's faults when the sweep varies them."""
        if isinstance(self.faults, str) or not all(isinstance(f, str) for f in self.faults):
            raise ValueError(f"sweep faults must be a list of fault texts, got {self.faults!r}")
        as_faults(self.faults, self.description)
        # The faults of a variant depend on its fault and fault_start only (the base's,
        # under the grid's): every pair of their values (and a fault_start range's ends)
        # is checked, not each variant.
        base = {k: v for k, v in self.base.items() if k in ("fault", "fault_start")}
        starts = self.grid.get("fault_start", self.ranges.get("fault_start"))
        if not base and "fault" not in self.grid and starts is None:
            return
        for fault in self.grid.get("fault", (None,)):
            for start in starts if starts is not None else (None,):
                v = dict(base)
                if fault is not None:
                    v["fault"] = fault
                if start is not None:
                    v["fault_start"] = start
                run_faults(self.faults, v)

    def _check_ctrl_values(self, specs: list, kind: str) -> None:
        """Lets each controller judge its ``ctrl.*`` values (bad gains refused up front)."""
        given = [(k, (v,)) for k, v in self.base.items()]
        for name, values in (*given, *self.grid.items(), *self.ranges.items()):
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


#: How Monte Carlo values are drawn (recorded in a sweep's manifest).  Scheme 1: one
#: ``numpy.random.default_rng(seed)`` (PCG64); range k (in the spec's order) takes the
#: doubles ``k * samples`` to ``(k + 1) * samples - 1`` of its stream, sample s the
#: ``k * samples + s``-th - the numbers ``rng.uniform(lo, hi, samples)`` drew range by
#: range before variants were made by index; a chunk jumps there with ``advance``.
DRAW_SCHEME = 1


def grid_size(spec: SweepSpec) -> int:
    """Points of the grid (the product of its value counts; 0 without a grid)."""
    return math.prod(len(v) for v in spec.grid.values()) if spec.grid else 0


def count(spec: SweepSpec) -> int:
    """Variants of the sweep: grid points, times the Monte Carlo samples if any."""
    points = grid_size(spec)
    return spec.samples * (points or 1) if spec.samples else points


def grid_point(spec: SweepSpec, b: int) -> dict[str, Any]:
    """Grid point ``b`` in ``itertools.product`` order (mixed-radix, last name fastest)."""
    out: dict[str, Any] = {}
    for name in reversed(list(spec.grid)):
        values = spec.grid[name]
        b, r = divmod(b, len(values))
        out[name] = values[r]
    return {n: out[n] for n in spec.grid}


def variant_range(spec: SweepSpec, start: int, stop: int) -> list[dict[str, Any]]:
    """Variants ``start:stop`` without building the others (memory: the range only).

    Variant i is grid point ``i % P`` with Monte Carlo sample ``i // P`` (P grid points,
    1 without a grid); the draws follow :data:`DRAW_SCHEME`.  The spec's ``plant`` values
    come first, then its ``base`` (``--set``) values, each overridden by the ones after it
    and all by the variant's grid and range values.
    """
    stop = min(stop, count(spec))
    if start >= stop:
        return []
    base = grid_size(spec) or 1
    first, last = start // base, (stop - 1) // base + 1
    draws: dict[str, np.ndarray] = {}
    if spec.samples:
        for k, (name, (lo, hi)) in enumerate(spec.ranges.items()):
            rng = np.random.default_rng(spec.seed)
            rng.bit_generator.advance(k * spec.samples + first)
            draws[name] = rng.uniform(lo, hi, last - first)
    out = []
    for i in range(start, stop):
        s, b = divmod(i, base)
        v = {**spec.plant, **spec.base}  # the plant file's, --set's: under the variant's own
        v.update(grid_point(spec, b) if spec.grid else {})
        v.update({n: float(d[s - first]) for n, d in draws.items()})
        out.append(v)
    return out


def variant(spec: SweepSpec, i: int) -> dict[str, Any]:
    """Variant ``i`` alone (see :func:`variant_range`)."""
    if not 0 <= i < count(spec):
        raise IndexError(f"variant {i} of a sweep of {count(spec)}")
    return variant_range(spec, i, i + 1)[0]


def variants(spec: SweepSpec) -> list[dict[str, Any]]:
    """All variants in order (small sweeps and tests; a sweep itself goes by index)."""
    return variant_range(spec, 0, count(spec))


def canonical(spec: SweepSpec) -> dict[str, Any]:
    """The spec as plain JSON data, in field order (the grid's order is the variants').

    ``plant`` (``base``) is there only when the spec has plant (``--set``) values, so a
    spec without them keeps the data (and the hash) it had before they existed.
    """
    out = {
        "scenario": spec.scenario,
        "controllers": list(spec.names),
        "grid": {k: list(v) for k, v in spec.grid.items()},
        "samples": spec.samples,
        "ranges": {k: list(v) for k, v in spec.ranges.items()},
        "seed": spec.seed,
        "duration": spec.duration,
        "ideal": spec.ideal,
        "chunk": spec.chunk,
        "faults": list(spec.faults),
    }
    if spec.plant:
        out["plant"] = dict(spec.plant)
    if spec.arm != "paper":  # the paper's arm keeps the data (and hash) of before arms
        out["arm"] = arm_record(spec.description)
    if spec.base:
        out["base"] = dict(spec.base)
    return out


#: The TOML file's top-level keys and their types (docs/sweeps.md).
TOML_KEYS: dict[str, tuple[type, ...]] = {
    "scenario": (str,),
    "controllers": (list,),
    "grid": (dict,),
    "monte_carlo": (dict,),
    "duration": (int, float),
    "ideal": (bool,),
    "chunk": (int,),
    "seed": (int,),
    "faults": (list, str),  # a text is refused by SweepSpec, naming the fault syntax
    "plant": (str,),  # a plant file, relative to the sweep file's folder
    "arm": (str,),  # a shipped arm's name, or a description relative to the folder
}
#: Keys of the ``[monte_carlo]`` table.
MONTE_CARLO_KEYS: dict[str, tuple[type, ...]] = {
    "samples": (int,),
    "seed": (int,),
    "ranges": (dict,),
}
_TYPE_WORDS = {
    str: "a text",
    list: "a list",
    dict: "a table",
    int: "an integer",
    bool: "true or false",
}


def _check_table(
    table: Mapping[str, Any], schema: Mapping[str, tuple[type, ...]], where: str
) -> None:
    """Unknown keys and value types of one TOML table (``where``: its dotted name)."""
    for key, value in table.items():
        if key not in schema:
            raise ValueError(f"unknown key {where + key!r}; allowed: {', '.join(sorted(schema))}")
        types = schema[key]
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            want = "a number" if float in types else _TYPE_WORDS[types[0]]
            raise ValueError(f"key {where + key!r} must be {want}, got {value!r}")


def _check_values(table: Mapping[str, Any], where: str, pair: bool) -> None:
    """Grid values (a list, or one value) or Monte Carlo ranges (``pair``: [low, high])."""
    for key, value in table.items():
        if isinstance(value, dict):
            raise ValueError(f"key '{where}.{key}': a table where values were expected")
        if pair and not (isinstance(value, list) and len(value) == 2):
            raise ValueError(f"key '{where}.{key}' must be [low, high], got {value!r}")


def read_sweep_file(path: Path) -> SweepSpec:
    """Reads a sweep TOML file, checked against its schema (see docs/sweeps.md).

    Raises:
        ValueError: The file does not parse, names an unknown key or parameter, or gives a
            value of the wrong type (one line naming the key).
    """
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"sweep file {str(path)!r} does not parse: {exc}") from None
    try:
        _check_table(data, TOML_KEYS, "")
        if "scenario" not in data:
            raise ValueError("no 'scenario'")
        mc = data.get("monte_carlo", {})
        _check_table(mc, MONTE_CARLO_KEYS, "monte_carlo.")
        if "seed" in data and "seed" in mc:
            raise ValueError("give 'seed' once (top level or [monte_carlo], not both)")
        grid = _dotted(data.get("grid", {}))
        ranges = _dotted(mc.get("ranges", {}))
        _check_values(grid, "grid", pair=False)
        _check_values(ranges, "monte_carlo.ranges", pair=True)
        return SweepSpec(
            scenario=data["scenario"],
            controllers=tuple(data.get("controllers", ())),
            grid={k: tuple(v) if isinstance(v, list) else (v,) for k, v in grid.items()},
            samples=mc.get("samples", 0),
            ranges={k: tuple(v) for k, v in ranges.items()},
            seed=data.get("seed", mc.get("seed", 0)),
            duration=data.get("duration"),
            ideal=data.get("ideal"),
            chunk=data.get("chunk", 64),
            faults=tuple(faults) if isinstance(faults := data.get("faults", ()), list) else faults,
            plant=read_plant(path.parent / data["plant"]) if "plant" in data else {},
            arm=_arm_of(path, data.get("arm", "paper")),
        )
    except ValueError as err:
        raise ValueError(f"sweep file {str(path)!r}: {err}") from None


def _is_number(value: Any) -> bool:
    """An int or float, not a bool (``True`` is an int in Python)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _dotted(table: Mapping[str, Any]) -> dict[str, Any]:
    """``ctrl.kp = [...]`` (a sub-table in TOML) and ``"ctrl.kp" = [...]`` alike."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == "ctrl" and isinstance(value, dict):
            out.update({f"ctrl.{k}": v for k, v in value.items()})
        else:
            out[key] = value
    return out


def _arm_of(path: Path, text: str) -> str:
    """A sweep file's ``arm``: a shipped arm's name, else a path relative to its folder."""
    return text if text in arm_names() else str(path.parent / text)


@functools.lru_cache(maxsize=16)
def _load(text: str) -> Arm:
    return load_arm(text)
