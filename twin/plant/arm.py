"""Arm descriptions, format ``twin arm v1``: any passive-jointed planar arm as data (no MuJoCo).

A description is a TOML file (the contract: docs/arms.md) naming the arm's joints from the
base outwards, each a ``motor`` or a ``passive`` joint (with or without a brake), and the link
each joint carries.  The paper's Sec II partition follows from it: with n joints of which r
are motors (r >= n/2), ``steer`` names the n - r motor joints z that steer the n - r passive
joints q_pas; the other 2r - n motor joints are q_act (eq. (2): theta = [z; q_act; q_pas]).

The shipped descriptions live in ``models/`` (``twin.models``) and are found by name
(:func:`load_arm`); a path loads a user's file.  Every check here is one ``ValueError`` line
naming the file and the key; the checks that need the compiled model (H21 singular at the
start state) are the generator's.

Example::

    from twin.plant.arm import load_arm

    arm = load_arm("paper")
    arm.n, arm.r, arm.steer_index, arm.passive_index   # 2, 1, (0,), (1,)
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from twin.models import MODELS_DIR

FORMAT = "twin arm v1"
PLANES = ("horizontal", "vertical")
KINDS = ("motor", "passive")
GRAVITY = 9.81  # m/s^2: a vertical arm's gravity, in its plane toward -y
MAX_JOINTS = 6  # the largest n the twin is tested for (docs/arms.md)

TOP_KEYS = ("format", "name", "model_name", "plane", "steer", "joint", "link", "validated")
COMMON_JOINT_KEYS = (
    "name",
    "kind",
    "symbol",
    "range_deg",
    "encoder_counts",
    "reference_amplitude_deg",
)
VALIDATED_KEYS = ("seconds", "why")
MOTOR_KEYS = (
    "gear",
    "rated_torque",
    "dac_bits",
    "tach_resolution",
    "tach_bits",
    "friction_coulomb",
    "friction_viscous",
    "motor_name",
)
PASSIVE_KEYS = (
    "brake_holding_torque",
    "brake_kinetic_ratio",
    "brake_engage_latency",
    "brake_release_latency",
    "brake_name",
)
LINK_KEYS = ("mass", "length", "com", "inertia", "tip_mass", "tip_name", "payload")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Joint:
    """One joint of a description, SI units (angles of ``range`` in radians).

    Attributes:
        name: The joint's name (the MJCF joint's, and the suffix of its motor's and brake's
            channels where the arm has several).
        kind: ``"motor"`` or ``"passive"``.
        symbol: The stem of its log channels (``<symbol>``, ``<symbol>d``,
            ``<symbol>_meas``, ...); default: the name (the paper's arm: ``z`` and ``q``).
        range: (lower, upper) hard stops [rad], or None (no stops).
        encoder_counts: Encoder counts per revolution (positive integer).
        reference_amplitude: The amplitude A [rad] of the tracking scenarios' cosine
            q_d = -A (1 - cos pi t) for this joint (a joint of q = [q_act; q_pas]), or None
            (the default rule of ``twin.scenarios.registry.tracking_reference``).
        gear: Motor only: gear ratio (joint torque per motor-shaft torque).
        rated_torque: Motor only: rated joint torque = the D/A's full scale [N m].
        dac_bits: Motor only: bits of the D/A.
        tach_resolution: Motor only: tachometer A/D resolution [rad/s per count], or None
            (no tachometer: the rate comes from the encoder).
        tach_bits: Motor only: bits of the tachometer A/D.
        friction_coulomb: Motor only: Coulomb friction of the drive [N m].
        friction_viscous: Motor only: viscous friction of the drive [N m s/rad].
        motor_name: Motor only: the MJCF actuator's name (default ``<joint>_motor``).
        brake_holding_torque: Passive only: static holding torque [N m], or None (no
            brake: a free passive joint).
        brake_kinetic_ratio: Passive only: kinetic / holding torque, in (0, 1].
        brake_engage_latency: Passive only: delay from engage command to lock [s].
        brake_release_latency: Passive only: delay from release command to free [s].
        brake_name: Passive only: the MJCF equality's name (default ``<joint>_brake``).
    """

    name: str
    kind: str
    symbol: str = ""
    range: tuple[float, float] | None = None
    encoder_counts: int = 1000
    reference_amplitude: float | None = None
    gear: float = 1.0
    rated_torque: float = 0.0
    dac_bits: int = 12
    tach_resolution: float | None = None
    tach_bits: int = 12
    friction_coulomb: float = 0.0
    friction_viscous: float = 0.0
    motor_name: str = ""
    brake_holding_torque: float | None = None
    brake_kinetic_ratio: float = 0.75
    brake_engage_latency: float = 0.0
    brake_release_latency: float = 0.0
    brake_name: str = ""

    @property
    def is_motor(self) -> bool:
        """True for a motor joint."""
        return self.kind == "motor"

    @property
    def has_brake(self) -> bool:
        """True for a passive joint with a brake."""
        return self.kind == "passive" and self.brake_holding_torque is not None


@dataclasses.dataclass(frozen=True, kw_only=True)
class Link:
    """The link a joint carries, SI units.

    Attributes:
        mass: Mass [kg] (positive).
        length: Joint to the link's far end (the next joint, or the tip) [m] (positive).
        com: Distance of the centre of mass from the joint along the link [m], in
            [0, length].
        inertia: Inertia about the centre of mass, axis normal to the plane [kg m^2]
            (positive).
        tip_mass: A point mass at the far end [kg] (>= 0; the paper's brake housing m3).
        tip_name: The MJCF body of the tip mass (default ``link<i>_tip``).
        payload: The payload body sits at this link's tip (exactly one link has it).
    """

    mass: float
    length: float
    com: float
    inertia: float
    tip_mass: float = 0.0
    tip_name: str = ""
    payload: bool = False


@dataclasses.dataclass(frozen=True, kw_only=True)
class Arm:
    """A passive-jointed planar arm: joints from the base outwards, the link each carries.

    Attributes:
        name: The arm's name.
        plane: ``"horizontal"`` (hinge axes vertical: gravity does no work) or
            ``"vertical"`` (gravity :data:`GRAVITY` in the plane, toward -y).
        steer: Names of the n - r motor joints z that steer the passive joints.
        joints: The n joints.
        links: The n links (link i carried by joint i).
        model_name: The MJCF model's name (default: ``name``).
        validated: Scenario name -> (seconds, why): the longest run of that scenario that
            still means what it says on this arm, measured at the default settings, and
            what ends it (``[validated.SCENARIO]`` tables; none: not validated).
        source: The file read, or None (built in code).
        sha256: sha256 of the file's bytes ("" when built in code).
    """

    name: str
    plane: str
    steer: tuple[str, ...]
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    model_name: str = ""
    validated: tuple[tuple[str, float, str], ...] = ()
    source: Path | None = None
    sha256: str = ""

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def r(self) -> int:
        """Number of motor (active) joints."""
        return len(self.motor_index)

    @property
    def names(self) -> tuple[str, ...]:
        """The joints' names, base outwards."""
        return tuple(j.name for j in self.joints)

    @property
    def symbols(self) -> tuple[str, ...]:
        """The joints' channel stems, base outwards (``symbol``, default the name)."""
        return tuple(j.symbol or j.name for j in self.joints)

    @property
    def motor_index(self) -> tuple[int, ...]:
        """Indices of the motor joints, base outwards."""
        return tuple(i for i, j in enumerate(self.joints) if j.is_motor)

    @property
    def passive_index(self) -> tuple[int, ...]:
        """Indices of the passive joints q_pas, base outwards."""
        return tuple(i for i, j in enumerate(self.joints) if not j.is_motor)

    @property
    def steer_index(self) -> tuple[int, ...]:
        """Indices of the steering joints z, in ``steer``'s order."""
        return tuple(self.names.index(s) for s in self.steer)

    @property
    def act_index(self) -> tuple[int, ...]:
        """Indices of the 2r - n motor joints q_act that do not steer, base outwards."""
        return tuple(i for i in self.motor_index if i not in self.steer_index)

    @property
    def q_index(self) -> tuple[int, ...]:
        """Indices of q = [q_act; q_pas] of eq. (2): the r joints eq. (10) controls.

        The reduced dynamics q'' = f + b u steer these r joints with the r motor torques u
        (``steer_index + act_index``); every reference and its log rows are in this order.
        """
        return self.act_index + self.passive_index

    @property
    def brake_index(self) -> tuple[int, ...]:
        """Indices of the passive joints that have a brake."""
        return tuple(i for i in self.passive_index if self.joints[i].has_brake)

    @property
    def payload_link(self) -> int:
        """Index of the link whose tip carries the payload body."""
        return next(i for i, link in enumerate(self.links) if link.payload)


def by_kind(arm: Arm, motor: float, passive: float) -> tuple[float, ...]:
    """One value per joint, base outwards: ``motor`` at motor joints, ``passive`` elsewhere.

    How a two-link scenario's z and q (states, targets) map onto any arm.
    """
    return tuple(motor if j.is_motor else passive for j in arm.joints)


def two_link(arm: Arm) -> bool:
    """Whether ``arm`` is a two-link arm of the paper's kind (n = 2, one motor, one brake)."""
    return arm.n == 2 and arm.r == 1 and len(arm.brake_index) == 1


def arm_names() -> list[str]:
    """The shipped descriptions' names (``models/*.toml``), sorted."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.toml"))


@functools.cache
def paper_arm() -> Arm:
    """The paper's arm, ``models/paper.toml`` (read once per process; the default everywhere)."""
    return load_arm("paper")


def arm_path(name_or_path: str | Path) -> Path:
    """The file of a shipped arm's name, or the path given.

    Raises:
        ValueError: Neither a shipped arm's name nor an existing file (lists the names).
    """
    text = str(name_or_path)
    if text in arm_names():
        return MODELS_DIR / f"{text}.toml"
    path = Path(text)
    if path.is_file():
        return path
    raise ValueError(f"arm {text!r}: neither a shipped arm ({', '.join(arm_names())}) nor a file")


def load_arm(name_or_path: str | Path = "paper") -> Arm:
    """Reads and checks a description (:func:`parse_arm` on a shipped arm's file or a path).

    Raises:
        ValueError: One line naming the file and the key: unreadable, not TOML, or a
            description :func:`parse_arm` refuses.
    """
    path = arm_path(name_or_path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ValueError(f"arm file {str(path)!r}: unreadable ({err.strerror})") from None
    try:
        table = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"arm file {str(path)!r}: not TOML ({err})") from None
    return parse_arm(table, source=path, sha256=hashlib.sha256(data).hexdigest())


def arm_record(arm: Arm) -> dict[str, str]:
    """What a JSON document records of the arm: name, file and sha256.

    A shipped arm's file is named relative to the package (``models/paper.toml``), a
    user's as given; an arm built in code has no file ("").
    """
    file = ""
    if arm.source is not None:
        shipped = arm.source.parent.resolve() == MODELS_DIR.resolve()
        file = f"models/{arm.source.name}" if shipped else str(arm.source)
    return {"name": arm.name, "file": file, "sha256": arm.sha256}


def arm_error(arm: Arm, key: str, why: str) -> ValueError:
    """The one-line refusal ``arm file 'F': KEY: why`` of a loaded description."""
    return _Where(arm.source).fail(key, why)


class _Where:
    """Builds the messages of one file: ``arm file 'F': KEY: why``."""

    def __init__(self, source: Path | None) -> None:
        self.prefix = f"arm file {str(source)!r}" if source is not None else "arm"

    def fail(self, key: str, why: str) -> ValueError:
        return ValueError(f"{self.prefix}: {key}: {why}")


def _number(where: _Where, key: str, value: Any, *, integer: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or (integer and not isinstance(value, int)):
        raise where.fail(key, f"must be {'an integer' if integer else 'a number'}, got {value!r}")
    if not math.isfinite(value):
        raise where.fail(key, f"must be finite, got {value!r}")
    return value


def _positive(where: _Where, key: str, value: Any, *, integer: bool = False) -> float:
    value = _number(where, key, value, integer=integer)
    if value <= 0:
        raise where.fail(key, f"must be positive, got {value!r}")
    return value


def _nonnegative(where: _Where, key: str, value: Any) -> float:
    value = _number(where, key, value)
    if value < 0:
        raise where.fail(key, f"must be >= 0, got {value!r}")
    return value


def _text(where: _Where, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip() or value != value.strip():
        raise where.fail(key, f"must be a non-empty name without surrounding spaces, got {value!r}")
    return value


def _unknown(where: _Where, key: str, table: dict, allowed: tuple[str, ...]) -> None:
    for name in table:
        if name not in allowed:
            raise where.fail(f"{key}{name}", f"unknown key; allowed: {', '.join(allowed)}")


def _range(where: _Where, key: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise where.fail(key, f"must be [lower, upper] in degrees, got {value!r}")
    low, high = (_number(where, key, v) for v in value)
    if not low < high:
        raise where.fail(key, f"lower must be below upper, got {value!r}")
    return math.radians(low), math.radians(high)


def _joint(where: _Where, i: int, table: Any) -> Joint:
    key = f"joint[{i}]"
    if not isinstance(table, dict):
        raise where.fail(key, "must be a table ([[joint]])")
    kind = table.get("kind")
    if kind not in KINDS:
        raise where.fail(f"{key}.kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    extra = MOTOR_KEYS if kind == "motor" else PASSIVE_KEYS
    _unknown(where, f"{key}.", table, COMMON_JOINT_KEYS + extra)
    if "name" not in table:
        raise where.fail(f"{key}.name", "missing")
    name = _text(where, f"{key}.name", table["name"])
    values: dict[str, Any] = {"name": name, "kind": kind, "symbol": name}
    if "symbol" in table:
        values["symbol"] = _symbol(where, f"{key}.symbol", table["symbol"])
    if "range_deg" in table:
        values["range"] = _range(where, f"{key}.range_deg", table["range_deg"])
    if "encoder_counts" in table:
        values["encoder_counts"] = int(
            _positive(where, f"{key}.encoder_counts", table["encoder_counts"], integer=True)
        )
    if "reference_amplitude_deg" in table:
        amp = _positive(where, f"{key}.reference_amplitude_deg", table["reference_amplitude_deg"])
        values["reference_amplitude"] = math.radians(amp)
    values |= (_motor if kind == "motor" else _passive)(where, key, name, table)
    return Joint(**values)


def _symbol(where: _Where, key: str, value: Any) -> str:
    text = _text(where, key, value)
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", text):
        raise where.fail(key, f"must be a letter and letters or digits, got {text!r}")
    return text


def _given(
    where: _Where, key: str, table: dict, fields: tuple[str, ...], check: Any
) -> dict[str, float]:
    """The optional number keys ``fields`` present in ``table``, each judged by ``check``."""
    return {f: float(check(where, f"{key}.{f}", table[f])) for f in fields if f in table}


def _motor(where: _Where, key: str, name: str, table: dict) -> dict[str, Any]:
    if "rated_torque" not in table:
        raise where.fail(f"{key}.rated_torque", "missing (a motor's D/A full scale [N m])")
    out: dict[str, Any] = {"motor_name": f"{name}_motor"}
    out |= _given(where, key, table, ("gear", "rated_torque", "tach_resolution"), _positive)
    out |= _given(where, key, table, ("friction_coulomb", "friction_viscous"), _nonnegative)
    for field in ("dac_bits", "tach_bits"):
        if field in table:
            bits = int(_positive(where, f"{key}.{field}", table[field], integer=True))
            if not 2 <= bits <= 24:
                raise where.fail(f"{key}.{field}", f"must be in [2, 24], got {bits}")
            out[field] = bits
    if "motor_name" in table:
        out["motor_name"] = _text(where, f"{key}.motor_name", table["motor_name"])
    return out


def _passive(where: _Where, key: str, name: str, table: dict) -> dict[str, Any]:
    brake_keys = [k for k in PASSIVE_KEYS if k != "brake_holding_torque" and k in table]
    if "brake_holding_torque" not in table:
        if brake_keys:
            raise where.fail(f"{key}.{brake_keys[0]}", "set without brake_holding_torque")
        return {}
    out: dict[str, Any] = {
        "brake_name": f"{name}_brake",
        "brake_holding_torque": float(
            _positive(where, f"{key}.brake_holding_torque", table["brake_holding_torque"])
        ),
    }
    if "brake_kinetic_ratio" in table:
        ratio = _positive(where, f"{key}.brake_kinetic_ratio", table["brake_kinetic_ratio"])
        if ratio > 1:
            raise where.fail(f"{key}.brake_kinetic_ratio", f"must be in (0, 1], got {ratio!r}")
        out["brake_kinetic_ratio"] = float(ratio)
    latencies = ("brake_engage_latency", "brake_release_latency")
    out |= _given(where, key, table, latencies, _nonnegative)
    if "brake_name" in table:
        out["brake_name"] = _text(where, f"{key}.brake_name", table["brake_name"])
    return out


def _link(where: _Where, i: int, table: Any) -> Link:
    key = f"link[{i}]"
    if not isinstance(table, dict):
        raise where.fail(key, "must be a table ([[link]])")
    _unknown(where, f"{key}.", table, LINK_KEYS)
    values: dict[str, Any] = {}
    for field in ("mass", "length", "com", "inertia"):
        if field not in table:
            raise where.fail(f"{key}.{field}", "missing")
    for field in ("mass", "length", "inertia"):
        values[field] = float(_positive(where, f"{key}.{field}", table[field]))
    com = float(_nonnegative(where, f"{key}.com", table["com"]))
    if com > values["length"]:
        length = values["length"]
        raise where.fail(f"{key}.com", f"must be in [0, length = {length!r}], got {com!r}")
    values["com"] = com
    values["tip_mass"] = float(_nonnegative(where, f"{key}.tip_mass", table.get("tip_mass", 0.0)))
    values["tip_name"] = _text(where, f"{key}.tip_name", table.get("tip_name", f"link{i + 1}_tip"))
    payload = table.get("payload", False)
    if not isinstance(payload, bool):
        raise where.fail(f"{key}.payload", f"must be true or false, got {payload!r}")
    values["payload"] = payload
    return Link(**values)


def parse_arm(table: dict[str, Any], *, source: Path | None = None, sha256: str = "") -> Arm:
    """Checks a description's table and returns the :class:`Arm`.

    Args:
        table: The TOML document as a dict.
        source: The file it came from (named in messages), or None.
        sha256: The file's sha256.

    Raises:
        ValueError: One line naming the file and the key: the wrong format, an unknown key
            or kind, a non-positive mass, length or inertia, ``com`` outside [0, length],
            duplicate names, no or two payload links, r < n/2, or ``steer`` not naming
            n - r motor joints.
    """
    where = _Where(source)
    _unknown(where, "", table, TOP_KEYS)
    if table.get("format") != FORMAT:
        raise where.fail("format", f"must be {FORMAT!r}, got {table.get('format')!r}")
    name = _text(where, "name", table.get("name"))
    plane = table.get("plane", "horizontal")
    if plane not in PLANES:
        raise where.fail("plane", f"must be one of {', '.join(PLANES)}, got {plane!r}")
    joints, links = table.get("joint", []), table.get("link", [])
    if not isinstance(joints, list) or not 2 <= len(joints) <= MAX_JOINTS:
        raise where.fail("joint", f"need 2 to {MAX_JOINTS} [[joint]] tables")
    if not isinstance(links, list) or len(links) != len(joints):
        raise where.fail("link", f"need one [[link]] per joint ({len(joints)})")
    arm = Arm(
        name=name,
        model_name=_text(where, "model_name", table.get("model_name", name)),
        plane=plane,
        steer=_steer(where, table.get("steer")),
        joints=tuple(_joint(where, i, t) for i, t in enumerate(joints)),
        links=tuple(_link(where, i, t) for i, t in enumerate(links)),
        validated=_validated(where, table.get("validated", {})),
        source=source,
        sha256=sha256,
    )
    _check_whole(where, arm)
    return arm


def _validated(where: _Where, table: Any) -> tuple[tuple[str, float, str], ...]:
    """The ``[validated.SCENARIO]`` tables: (scenario, seconds, why) each."""
    if not isinstance(table, dict):
        raise where.fail("validated", "must be a table of [validated.SCENARIO] tables")
    out = []
    for name, entry in table.items():
        key = f"validated.{name}"
        if not isinstance(entry, dict):
            raise where.fail(key, "must be a table with seconds and why")
        _unknown(where, f"{key}.", entry, VALIDATED_KEYS)
        if "seconds" not in entry or "why" not in entry:
            raise where.fail(key, "needs seconds and why")
        seconds = float(_positive(where, f"{key}.seconds", entry["seconds"]))
        out.append((str(name), seconds, _text(where, f"{key}.why", entry["why"])))
    return tuple(out)


def _steer(where: _Where, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise where.fail("steer", f"must be a list of motor joints' names, got {value!r}")
    return tuple(value)


def _check_whole(where: _Where, arm: Arm) -> None:
    """The checks across joints and links."""
    names = [*arm.names, *(j.motor_name for j in arm.joints if j.is_motor)]
    names += [j.brake_name for j in arm.joints if j.has_brake]
    dup = next((x for x in names if names.count(x) > 1), None)
    if dup is not None:
        raise where.fail("joint", f"the name {dup!r} is used twice")
    tips = [link.tip_name for link in arm.links]
    dup = next((x for x in tips if tips.count(x) > 1), None)
    if dup is not None:
        raise where.fail("link", f"the tip_name {dup!r} is used twice")
    if sum(link.payload for link in arm.links) != 1:
        raise where.fail("link", "exactly one [[link]] must have payload = true")
    if 2 * arm.r < arm.n:
        raise where.fail("joint", f"r = {arm.r} motor joints of n = {arm.n}: need r >= n/2")
    need = arm.n - arm.r
    motors = {arm.names[i] for i in arm.motor_index}
    bad = [s for s in arm.steer if s not in motors]
    if bad or len(set(arm.steer)) != len(arm.steer) or len(arm.steer) != need:
        raise where.fail(
            "steer",
            f"must name n - r = {need} distinct motor joints (of {', '.join(sorted(motors))}), "
            f"got {list(arm.steer)}",
        )
