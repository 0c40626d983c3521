"""Scheduled faults of the rig: ``NAME[:JOINT][=VALUE]@START[+DURATION]``, batched over B arms.

A fault acts at control-sample resolution: on at every sample t_k in [START, START +
DURATION) (no DURATION: to the end of the run), the first sample being the first t_k >=
START (as for a scheduled brake command).  Each start and end is an event
(``fault_start`` / ``fault_end``, detail = the fault's text) in the run's events.

The table :data:`FAULTS` is the whole catalogue.  Each kind names the *stage* of a control
sample it acts in and a small function that applies it there, in place, to the variants
``on`` (a (B,) mask):

* ``encoder``: the encoder readings (rows z, q of the (4, B) measurement) right after the
  counters are read, before the elbow rate is differentiated from them;
* ``tach``: the tachometer signal [rad/s] before the A/D (noise included), shape (B,);
* ``loop``: the (B,) mask of samples whose D/A update is missed (the D/A holds);
* ``output``: the torque the motor applies [N m] after the D/A, shape (B,);
* ``brake``: the (B,) mask of brakes whose engage commands have no effect (evaluated when
  a fault starts or ends, not per sample).

Adding a fault is one :class:`FaultKind` entry in :data:`FAULTS` (its stage, summary,
optional joint and VALUE) and, if no existing function fits, one function of
``(slot, x, on, k)``.  With no fault scheduled none of this runs; a scheduled but inactive
fault costs one check per stage and sample.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from twin.plant.arm import Arm, paper_arm
from twin.plant.config import MAX_ENCODER_COUNTS
from twin.rig.frame import Event
from twin.rig.timing import TIME_EPS

#: What a kind's ``:JOINT`` names: any joint (``joint``, required), a motor joint
#: (``motor``) or a braked joint (``brake``), either optional where the arm has one.
TARGETS = ("joint", "motor", "brake", "")
STAGES = ("encoder", "tach", "loop", "output", "brake", "holding")
SYNTAX = "NAME[:JOINT][=VALUE]@START[+DURATION]"


class Slot:
    """One fault kind (on one joint) for the B variants of a batch.

    Attributes:
        name: The kind's name, with ``:joint`` for joint faults.
        kind: Its :class:`FaultKind`.
        row: The row of its joint in the stage's (k, B) array: the joint's encoder row
            (``joint``), the motor's row among the motors, the tachometer's among the
            tachometers, the brake's among the brakes (0 with one).
        mask: (B,) bool, the fault is on.
        value: (B,) the fault's VALUE in SI units (counts times the encoder resolution).
        held: (B,) the value a stuck fault holds, taken at the window's first sample.
        fresh: (B,) bool, the window started and ``held`` is still to be taken.
        k0: (B,) the sample the window started at.
        count: Variants with the fault on.
    """

    def __init__(self, name: str, kind: FaultKind, row: int, size: int) -> None:
        self.name, self.kind = name, kind
        self.row = row
        self.mask = np.zeros(size, dtype=bool)
        self.value = np.zeros(size)
        self.held = np.zeros(size)
        self.fresh = np.zeros(size, dtype=bool)
        self.k0 = np.zeros(size, dtype=np.int64)
        self.count = 0


Apply = Callable[[Slot, np.ndarray, np.ndarray, int], None]


def _row(slot: Slot, x: np.ndarray) -> np.ndarray:
    return x[slot.row] if x.ndim == 2 else x


def _hold(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    """The value at the window's first sample, held over the window."""
    row = _row(slot, x)
    if slot.fresh.any():
        take = slot.fresh & on
        np.copyto(slot.held, row, where=take)
        slot.fresh &= ~take
    np.copyto(row, slot.held, where=on)


def _lower(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    """The reading minus VALUE (lost counts)."""
    row = _row(slot, x)
    np.subtract(row, slot.value, out=row, where=on)


def _zero(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    np.copyto(_row(slot, x), 0.0, where=on)


def _add(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    row = _row(slot, x)
    np.add(row, slot.value, out=row, where=on)


def _every_other(slot: Slot, missed: np.ndarray, on: np.ndarray, k: int) -> None:
    """Samples k0, k0 + 2, k0 + 4, ... of the window are missed."""
    np.logical_or(missed, on & ((k - slot.k0) % 2 == 0), out=missed)


def _flag(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    row = _row(slot, x)
    np.logical_or(row, on, out=row)


def _scale(slot: Slot, x: np.ndarray, on: np.ndarray, k: int) -> None:
    """Multiplies x by VALUE where on (the holding torque of a worn or oily brake lining)."""
    row = _row(slot, x)
    np.multiply(row, np.where(on, slot.value, 1.0), out=row)


@dataclasses.dataclass(frozen=True)
class FaultKind:
    """One entry of the catalogue.

    Attributes:
        summary: One line for ``twin list`` and the README.
        stage: Where it acts (:data:`STAGES`).
        apply: ``apply(slot, x, on, k)`` changes the stage's array ``x`` in place where ``on``.
        target: What its ``:JOINT`` names (:data:`TARGETS`): ``joint`` any joint (required),
            ``motor`` a motor joint, ``brake`` a braked joint (optional on an arm with one),
            empty: it takes none.
        unit: Unit of its ``=VALUE`` (empty: it takes none).
        default: VALUE when none is given.
        integer: VALUE must be a whole number.
        low, high: VALUE's documented plausible range (refused outside it).
    """

    summary: str
    stage: str
    apply: Apply
    target: str = ""
    unit: str = ""
    default: float = 0.0
    integer: bool = False
    low: float = 0.0
    high: float = 0.0


#: The fault catalogue: name -> kind.
FAULTS: dict[str, FaultKind] = {
    "motor_loss": FaultKind(
        "the motor applies no torque (the active joint turns passive)",
        "output",
        _zero,
        target="motor",
    ),
    "dac_stuck": FaultKind(
        "the D/A output freezes at its value at the window's first sample",
        "output",
        _hold,
        target="motor",
    ),
    "encoder_stuck": FaultKind(
        "the joint's encoder reading freezes at its first reading in the window",
        "encoder",
        _hold,
        target="joint",
    ),
    "encoder_glitch": FaultKind(
        "the joint's encoder reads VALUE counts low (missed counts)",
        "encoder",
        _lower,
        target="joint",
        unit="counts",
        default=1.0,
        integer=True,
        low=-MAX_ENCODER_COUNTS,  # a revolution of the finest encoder, either way
        high=MAX_ENCODER_COUNTS,
    ),
    "tach_dropout": FaultKind("the tachometer reads 0", "tach", _zero, target="motor"),
    "tach_bias": FaultKind(
        "VALUE rad/s added to the tachometer signal before the A/D",
        "tach",
        _add,
        target="motor",
        unit="rad/s",
        default=0.05,
        low=-1.0,  # the tach_bias parameter's range
        high=1.0,
    ),
    "brake_no_engage": FaultKind(
        "brake engage commands have no effect (an engaged brake stays engaged)",
        "brake",
        _flag,
        target="brake",
    ),
    "brake_slip": FaultKind(
        "the brake holds only VALUE x its rating (and slips at VALUE x its kinetic torque)",
        "holding",
        _scale,
        target="brake",
        unit="x",
        default=0.25,
        low=0.0,  # from no hold at all to the full rating
        high=1.0,
    ),
    "loop_overrun": FaultKind(
        "every other sample overruns: the D/A holds the previous command", "loop", _every_other
    ),
}


def _number(x: float) -> str:
    short = f"{x:g}"
    return short if float(short) == x else repr(x)


@dataclasses.dataclass(frozen=True)
class Fault:
    """One scheduled fault (validated on construction; ``str`` gives its text).

    Attributes:
        name: A key of :data:`FAULTS`.
        start: Start time [s], >= 0.
        duration: Length [s], > 0; None lasts to the end of the run.
        joint: The joint it acts on (``:JOINT``; an encoder fault needs one, a motor's or a
            brake's needs one where the arm has several), else None.  The names are checked
            against the run's arm (:func:`check_joints`).
        value: VALUE in the kind's unit; None takes the kind's default.
    """

    name: str
    start: float
    duration: float | None = None
    joint: str | None = None
    value: float | None = None

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise ValueError(f"unknown fault {self.name!r}; known: {', '.join(FAULTS)}")
        kind = FAULTS[self.name]
        if not kind.target and self.joint is not None:
            raise ValueError(f"fault {self.name} takes no joint, got :{self.joint}")
        if self.value is not None:
            if not kind.unit:
                raise ValueError(f"fault {self.name} takes no =VALUE")
            if not _finite(self.value) or (kind.integer and self.value != int(self.value)):
                what = "a whole number of" if kind.integer else "a finite number in"
                raise ValueError(f"fault {self.name}: VALUE must be {what} {kind.unit}")
            if not kind.low <= self.value <= kind.high:
                raise ValueError(
                    f"fault {self.name}: VALUE must be in [{_number(kind.low)}, "
                    f"{_number(kind.high)}] {kind.unit}, got {_number(self.value)}"
                )
        if not _finite(self.start) or self.start < 0:
            raise ValueError(f"fault {self}: START must be a finite time >= 0 s")
        if self.duration is not None and not (_finite(self.duration) and self.duration > 0):
            raise ValueError(f"fault {self}: DURATION must be a finite time > 0 s")

    def __str__(self) -> str:
        text = self.name + (f":{self.joint}" if self.joint else "")
        text += "" if self.value is None else f"={_number(self.value)}"
        text += f"@{_number(self.start)}" if _finite(self.start) else f"@{self.start!r}"
        return text + ("" if self.duration is None else f"+{_number(self.duration)}")

    @property
    def slot(self) -> str:
        """The kind with its joint: at most one fault per slot is on at a time."""
        return self.name + (f":{self.joint}" if self.joint else "")

    @property
    def amount(self) -> float:
        """VALUE, or the kind's default."""
        return FAULTS[self.name].default if self.value is None else float(self.value)

    @property
    def end(self) -> float:
        """End time [s] (inf: the end of the run)."""
        return math.inf if self.duration is None else self.start + self.duration

    def replace(self, **changes: object) -> Fault:
        """A copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_SPEC = re.compile(
    rf"(?P<name>\w+)(?::(?P<joint>\w+))?(?:=(?P<value>{_NUM}))?"
    rf"@(?P<start>{_NUM})(?:\+(?P<duration>{_NUM}))?"
)


def parse_fault(text: str) -> Fault:
    """``NAME[:JOINT][=VALUE]@START[+DURATION]`` (seconds) as a :class:`Fault`.

    Raises:
        ValueError: Unknown name or bad syntax or values (one line).
    """
    text = text.strip()
    name = re.match(r"[^:=@+]*", text).group(0)  # type: ignore[union-attr]
    if name not in FAULTS:
        raise ValueError(f"unknown fault {name!r} in {text!r}; known: {', '.join(FAULTS)}")
    m = _SPEC.fullmatch(text)
    if m is None:
        raise ValueError(
            f"fault {text!r}: expected {SYNTAX} with times in seconds, "
            f"e.g. motor_loss@2.0 or tach_dropout@1.0+0.5"
        )
    value, duration = m["value"], m["duration"]
    return Fault(
        name=name,
        start=float(m["start"]),
        duration=None if duration is None else float(duration),
        joint=m["joint"],
        value=None if value is None else float(value),
    )


def targets(kind: FaultKind, arm: Arm) -> tuple[str, ...]:
    """The joints a kind's ``:JOINT`` may name on ``arm`` (its row order)."""
    names = arm.names
    if kind.target == "joint":
        return names
    if kind.target == "motor":
        motors = [names[i] for i in arm.motor_index]
        if kind.stage == "tach":  # a tachometer's motor
            motors = [m for m in motors if arm.joints[names.index(m)].tach_resolution]
        return tuple(motors)
    if kind.target == "brake":
        return tuple(names[i] for i in arm.brake_index)
    return ()


def fault_row(fault: Fault, arm: Arm) -> int:
    """The row of a fault's joint in its stage's array on ``arm`` (:func:`check_joints`)."""
    kind = FAULTS[fault.name]
    return targets(kind, arm).index(fault.joint) if fault.joint else 0


def check_joints(faults: Iterable[Fault], arm: Arm) -> None:
    """Each fault's joint is one its kind can act on in ``arm``.

    Raises:
        ValueError: ``fault NAME needs a joint: NAME:J1 or NAME:J2`` (one line).
    """
    for f in faults:
        kind = FAULTS[f.name]
        allowed = targets(kind, arm)
        if not kind.target or (f.joint is None and kind.target != "joint" and len(allowed) == 1):
            continue
        if f.joint not in allowed:
            got = "" if f.joint is None else f", got {f.joint!r}"
            what = " or ".join(f"{f.name}:{j}" for j in allowed) or f"(arm {arm.name!r} has none)"
            raise ValueError(f"fault {f.name} needs a joint: {what}{got}")


def as_faults(items: Iterable[Fault | str], arm: Arm | None = None) -> tuple[Fault, ...]:
    """Faults from texts or :class:`Fault` objects; two of one slot may not overlap.

    ``arm``: the joints are checked against it (:func:`check_joints`; None: not yet, the
    run's rig checks them against its arm).

    Raises:
        ValueError: A bad fault, or two faults of one kind and joint whose windows overlap.
    """
    out: list[Fault] = []
    for item in items:
        if isinstance(item, str):
            out.append(parse_fault(item))
        elif isinstance(item, Fault):
            out.append(item)
        else:
            raise ValueError(f"a fault is a text {SYNTAX} or a Fault, got {item!r}")
    for i, a in enumerate(out):
        for b in out[i + 1 :]:
            if a.slot == b.slot and a.start < b.end and b.start < a.end:
                raise ValueError(
                    f"faults {a} and {b} overlap (one {a.slot} at a time: shorten the first)"
                )
    if arm is not None:
        check_joints(out, arm)
    return tuple(out)


def never_acting(faults: Iterable[Fault], duration: float, rate: float) -> list[str]:
    """A warning line for each fault that can never act in a run of ``duration`` [s].

    A fault acts from its first sample at or after START; a run of N = duration x rate
    samples has none at or after N (``motor_loss@100`` on a 3 s run).
    """
    n = round(duration * rate)
    return [
        f"fault {f} starts at {_number(f.start)} s, after the run ends at "
        f"{_number(duration)} s: it never acts"
        for f in faults
        if first_sample(f.start, rate) >= n
    ]


def first_sample(t: float, rate: float) -> int:
    """The first sample index k with k / rate >= t (within ``TIME_EPS``)."""
    k = max(0, math.ceil(t * rate))
    while k > 0 and (k - 1) / rate >= t - TIME_EPS:
        k -= 1
    while k / rate < t - TIME_EPS:
        k += 1
    return k


class FaultSchedule:
    """The faults of B variants: their windows in samples, their state, their effects.

    Args:
        faults: The faults of each variant (B sequences).
        rate: Sample rate [Hz].
        units: Unit -> (B,) or (n, B) (per joint) SI factor of a VALUE in that unit
            (``counts``: the encoder
            resolution [rad]); a unit not named here is SI already (factor 1).
    """

    def __init__(
        self,
        faults: Sequence[Sequence[Fault]],
        rate: float,
        units: Mapping[str, np.ndarray],
        arm: Arm | None = None,
    ) -> None:
        arm = arm or paper_arm()
        size = self.size = len(faults)
        self.slots: dict[str, Slot] = {}
        steps = []
        for i, mine in enumerate(faults):
            check_joints(mine, arm)
            for f in mine:
                if f.slot not in self.slots:
                    row = fault_row(f, arm)
                    self.slots[f.slot] = Slot(f.slot, FAULTS[f.name], row, size)
                k0 = first_sample(f.start, rate)
                factor = units.get(FAULTS[f.name].unit)  # SI factor per variant, else 1
                if factor is not None and factor.ndim == 2:  # per joint: the fault's row
                    factor = factor[self.slots[f.slot].row]
                scale = 1.0 if factor is None else float(factor[i])
                steps.append((k0, 1, i, f, f.amount * scale))
                if f.duration is not None:  # a window holding no sample (k1 == k0) ends
                    k1 = first_sample(f.end, rate)  # right after it starts (order 2)
                    steps.append((max(k0, k1), 0 if k1 > k0 else 2, i, f, 0.0))
        steps.sort(key=lambda s: (s[0], s[1]))  # ends of one window before the next's start
        self.steps, self.rate, self._next = steps, rate, 0
        self.by_stage = {s: [x for x in self.slots.values() if x.kind.stage == s] for s in STAGES}
        self.active = dict.fromkeys(STAGES, 0)
        self.events: list[tuple[int, Event]] = []
        self.brake_blocked: np.ndarray | None = None
        self._brakes = len(arm.brake_index)

    def has(self, *stages: str) -> bool:
        """Whether any fault of the run acts in one of ``stages``."""
        return any(self.by_stage[s] for s in stages)

    @property
    def next_k(self) -> float:
        """The sample of the next start or end (inf: none left)."""
        return self.steps[self._next][0] if self._next < len(self.steps) else math.inf

    def advance(self, k: int) -> float:
        """Starts and ends the windows due at sample ``k``; returns the next one's sample."""
        t = k / self.rate
        while self._next < len(self.steps) and self.steps[self._next][0] <= k:
            _, kind, i, f, value = self.steps[self._next]
            self._next += 1
            slot = self.slots[f.slot]
            if kind == 1:
                slot.mask[i], slot.value[i], slot.k0[i], slot.fresh[i] = True, value, k, True
                slot.count += 1
            else:
                slot.mask[i], slot.fresh[i] = False, False
                slot.count -= 1
            self.events.append((i, Event(t, "fault_start" if kind == 1 else "fault_end", str(f))))
        for stage, slots in self.by_stage.items():
            self.active[stage] = sum(s.count for s in slots)
        self.brake_blocked = None
        if self.active["brake"]:  # (nb, B): each brake's blocked variants
            self.brake_blocked = np.zeros((self._brakes, self.size), dtype=bool)
            self.apply("brake", self.brake_blocked, k)
        return self.next_k

    def apply(self, stage: str, x: np.ndarray, k: int, where: np.ndarray | None = None) -> None:
        """The active faults of ``stage`` on its array ``x`` at sample ``k`` (in place).

        ``where`` (B,) limits them to some variants (the sensors apply them in two passes
        when a batch mixes ideal and realistic sensors).
        """
        if not self.active[stage]:
            return
        for slot in self.by_stage[stage]:
            if slot.count:
                slot.kind.apply(slot, x, slot.mask if where is None else slot.mask & where, k)


def fault_report(faults: Sequence[Fault], events: Iterable[Event]) -> list[dict[str, object]]:
    """Each scheduled fault with the sample times [s] it started and ended.

    ``start_s`` is None if the run ended before the fault started; ``end_s`` is None if it
    lasted to the end of the run.
    """
    starts: dict[str, float] = {}
    ends: dict[str, float] = {}
    for e in events:
        if e.kind == "fault_start":
            starts[e.detail] = e.t
        elif e.kind == "fault_end":
            ends[e.detail] = e.t
    return [
        {"fault": str(f), "start_s": starts.get(str(f)), "end_s": ends.get(str(f))} for f in faults
    ]


def catalogue() -> list[str]:
    """One line per fault kind (``twin list``): name, what it does, VALUE, an example."""
    lines = []
    for name, kind in FAULTS.items():
        example = name + (":elbow" if kind.target == "joint" else "")
        value = ""
        if kind.unit:
            value = (
                f"; VALUE in {kind.unit}, default {_number(kind.default)}, "
                f"range [{_number(kind.low)}, {_number(kind.high)}]"
            )
            example += f"={_number(kind.default)}"
        lines.append(f"{name:16s} {kind.summary}{value}; e.g. {example}@1.0+0.5")
    return lines
