"""Rig log format v2 (docs/rig-logs.md): :class:`RigLog`, :func:`read_log`, :func:`write_log`.

A rig log holds what the rig's data acquisition sees, in its own integer units, one row per
control sample: each motor's D/A code, each joint's encoder count, each tachometer's A/D
count and each brake (columns named by the arm's joints, :func:`columns_of`; metadata
``arm`` and ``arm_sha256`` name the description).  Version 1 files (the paper's arm,
columns ``dac enc_active enc_passive tach brake``) still read, as the paper's arm.
``twin.sim.export.log_from_run`` turns a twin run into such a log (``twin export-log``; in
the simulation's layer, above this one).  Every unit of the format is the arm description's
(``twin.sim.export.units``; the paper's: :func:`format_constants`).
"""

from __future__ import annotations

import dataclasses
import functools
import io
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.fileio import atomic_path, atomic_write
from twin.plant.arm import Arm, Joint, arm_names, load_arm, paper_arm
from twin.plant.config import PlantConfig

#: The format's version, written as the ``format`` metadata line.
FORMAT = "rig-log v2"
#: The first version (the paper's arm only), still read as the paper's arm.
FORMAT_V1 = "rig-log v1"
#: Version 1's columns, in the order of its CSV header.
COLUMNS_V1 = ("t", "dac", "enc_active", "enc_passive", "tach", "brake")


def v1_names(arm: Arm) -> dict[str, str]:
    """The v1 names of a two-link arm's v2 columns: v1 name -> v2 column.

    ``dac``, ``enc_active`` and ``tach`` are the steering joint z's, ``enc_passive`` and
    ``brake`` the (first) passive joint q's.
    """
    z, q = arm.names[arm.steer_index[0]], arm.names[arm.passive_index[0]]
    return {"dac": f"dac_{z}", "enc_active": f"enc_{z}", "enc_passive": f"enc_{q}",
            "tach": f"tach_{z}", "brake": f"brake_{q}"}  # fmt: skip


#: Allowed timing error of a sample: |t_k - (t_0 + k / sample_rate)| <= this fraction of
#: the period.  The twin replays at its nominal rate, so a sample off by more than 1 % of
#: a period (3.4 us at 2.9 kHz) is not a sample of a regular clock (a DAQ writing times with
#: 6 decimals, 0.5 us, passes).
T_TOLERANCE = 0.01
#: An encoder column's range: a 32-bit DAQ counter register (the counts of 2 million
#: revolutions at 1000 counts per revolution).
ENCODER_MAX = 2**31 - 1
#: The largest log read [bytes]: 256 MiB, some 9 M rows (50 min at 2.9 kHz); a larger file
#: is refused (split it).  Reading 3.6 M rows takes some 30 s (the bar shows it).
MAX_LOG_BYTES = 256 * 2**20

IntArray = NDArray[np.int64]


def columns_of(arm: Arm) -> tuple[str, ...]:
    """An arm's v2 columns, in the CSV header's order.

    ``t``, then ``dac_<motor>`` per motor, ``enc_<joint>`` per joint, ``tach_<motor>`` per
    motor with a tachometer and ``brake_<joint>`` per braked passive joint, each group base
    outwards (the paper's arm: ``t, dac_shoulder, enc_shoulder, enc_elbow, tach_shoulder,
    brake_elbow``).
    """
    names, joints = arm.names, arm.joints
    return (
        "t",
        *(f"dac_{names[i]}" for i in arm.motor_index),
        *(f"enc_{n}" for n in names),
        *(f"tach_{names[i]}" for i in arm.motor_index if joints[i].tach_resolution),
        *(f"brake_{names[i]}" for i in arm.brake_index),
    )


def start_key(joint: str) -> str:
    """The metadata key of a joint's encoder zero: ``start_<joint>_rad``."""
    return f"start_{joint}_rad"


@dataclasses.dataclass(frozen=True)
class RigLog:
    """One rig log of an arm, N samples, every count column by its v2 name.

    Attributes:
        t: Sample times [s], shape (N,), float64, regular at ``sample_rate_hz``.
        counts: Every column but ``t`` (:func:`columns_of`): ``dac_<motor>`` D/A codes,
            ``enc_<joint>`` encoder counts floor((theta - theta_0) / (2 pi / counts)),
            ``tach_<motor>`` tachometer A/D counts, int64 (N,); ``brake_<joint>`` bool
            (N,), row 0 the state at t_0, later rows commands.
        sample_rate_hz: Sample rate [Hz].
        arm: The arm it is a log of (a v1 log: the paper's).
        start: Joint name -> its encoder zero, the angle at t_0 [rad], for the joints the
            log says.
        metadata: Every metadata line, key -> text (the known ones included).

    On a two-link arm of the paper's kind the v1 names are properties: ``dac``,
    ``enc_active`` (z), ``enc_passive`` (q), ``tach``, ``brake``, ``z0``, ``q0``.
    """

    t: NDArray[np.float64]
    counts: dict[str, NDArray[Any]]
    sample_rate_hz: float
    arm: Arm = dataclasses.field(default_factory=paper_arm)
    start: dict[str, float] = dataclasses.field(default_factory=dict)
    metadata: dict[str, str] = dataclasses.field(default_factory=dict)

    def v2_name(self, name: str) -> str:
        """The v2 column a v1 name (``dac``, ``enc_active``, ...) is on this two-link arm."""
        return v1_names(self.arm)[name]

    def _paper(self, name: str) -> NDArray[Any]:
        return self.counts[self.v2_name(name)]

    @property
    def dac(self) -> IntArray:
        """The z motor's D/A codes (two-link arms)."""
        return self._paper("dac")

    @property
    def enc_active(self) -> IntArray:
        """The z joint's encoder counts (two-link arms)."""
        return self._paper("enc_active")

    @property
    def enc_passive(self) -> IntArray:
        """The q joint's encoder counts (two-link arms)."""
        return self._paper("enc_passive")

    @property
    def tach(self) -> IntArray:
        """The z motor's tachometer counts (two-link arms)."""
        return self._paper("tach")

    @property
    def brake(self) -> NDArray[np.bool_]:
        """The q joint's brake (two-link arms)."""
        return self._paper("brake")

    @property
    def z0(self) -> float | None:
        """The z joint's start angle [rad], None if the log does not say."""
        return self.start.get(self.arm.names[self.arm.steer_index[0]])

    @property
    def q0(self) -> float | None:
        """The q joint's start angle [rad], None if the log does not say."""
        return self.start.get(self.arm.names[self.arm.passive_index[0]])

    def columns(self) -> dict[str, NDArray[Any]]:
        """Every column by name, ``t`` first (``brake_*`` as int64 0/1)."""
        out: dict[str, NDArray[Any]] = {"t": self.t}
        for k, v in self.counts.items():
            out[k] = v.astype(np.int64) if k.startswith("brake_") else v
        return out

    def head(self, n: int) -> RigLog:
        """The first ``n`` samples."""
        cut = {k: v[:n] for k, v in self.counts.items()}
        return dataclasses.replace(self, t=self.t[:n], counts=cut)

    def with_counts(self, **columns: NDArray[Any]) -> RigLog:
        """A copy with some columns replaced (v2 names, or the v1 names on two-link arms)."""
        counts = dict(self.counts)
        for name, values in columns.items():
            counts[name if name in counts else self.v2_name(name)] = np.asarray(values)
        return dataclasses.replace(self, counts=counts)

    def equals(self, other: RigLog) -> bool:
        """Same arm, columns (``t`` bit for bit), rate and start angles."""
        mine, theirs = self.columns(), other.columns()
        same = mine.keys() == theirs.keys() and all(
            np.array_equal(mine[k], theirs[k]) for k in mine
        )
        return same and (self.sample_rate_hz, self.start, self.arm.sha256) == (
            other.sample_rate_hz,
            other.start,
            other.arm.sha256,
        )


def format_constants(config: PlantConfig | None = None) -> dict[str, float]:
    """The format's numbers from the twin's sources (the defaults: ``PlantConfig()``).

    Returns:
        ``sample_rate_hz`` [Hz], ``code_min``/``code_max`` (D/A and A/D codes),
        ``torque_per_code`` [N m at the joint], ``full_scale_torque`` [N m] (the MJCF motor
        rating times its gear), ``encoder_resolution`` [rad per count],
        ``tach_resolution`` [rad/s per count].  A copy: the caller may change it.
    """
    return dict(_constants(PlantConfig() if config is None else config))


@functools.lru_cache(maxsize=8)
def _constants(config: PlantConfig) -> dict[str, float]:
    """:func:`format_constants` of one config, compiled once.

    A model build costs ~1.3 ms and the calibration's residual reads the constants at
    every evaluation.
    """
    from twin.plant.mjcf import build_model, resolve

    half = 2.0 ** (config.of("dac_bits") - 1)
    full = resolve(build_model(config)).torque_max
    return {
        "sample_rate_hz": config.sample_rate_hz,
        "code_min": -half,
        "code_max": half - 1,
        "full_scale_torque": full,
        "torque_per_code": full / half,
        "encoder_resolution": 2.0 * math.pi / config.of("encoder_counts"),
        "tach_resolution": config.of("tach_resolution"),
    }


def _fail(row: int | None, column: str, message: str) -> ValueError:
    where = "header" if row is None else f"row {row}"
    return ValueError(f"{where}, column {column!r}: {message}")


def _integers(column: str, values: NDArray[Any], lo: int, hi: int) -> IntArray:
    """Whole numbers in [lo, hi] as int64; the first bad value is named.

    The range is checked before the cast, which wraps a count past int64 silently.
    """
    bad = ~np.isfinite(values) | (values != np.round(values))
    if bad.any():
        k = int(np.argmax(bad))
        raise _fail(k + 1, column, f"expected an integer count, got {values[k]!r}")
    out = (values < lo) | (values > hi)
    if out.any():
        k = int(np.argmax(out))
        raise _fail(k + 1, column, f"count {values[k]:.17g} outside {lo}..{hi}")
    return values.astype(np.int64)


def validate(
    columns: dict[str, NDArray[Any]], meta: dict[str, str], arm: Arm | None = None
) -> RigLog:
    """Checks parsed columns and metadata against the format and builds the :class:`RigLog`.

    Args:
        columns: Column name -> (N,) float array (every cell already a number).
        meta: Metadata key -> text.
        arm: The arm the log must be of (None: the one its ``arm`` line names, a shipped
            arm; a v1 log: the paper's).

    Raises:
        ValueError: Naming the 1-based data row (or ``header``/``metadata``) and column.
    """
    version = meta.get("format", FORMAT_V1 if "dac" in columns else FORMAT)
    if version not in (FORMAT, FORMAT_V1):
        raise ValueError(
            f"metadata 'format': {version!r}, this reader reads {FORMAT!r} and {FORMAT_V1!r}"
        )
    arm, columns, meta = _version(version, columns, meta, arm)
    names = columns_of(arm)
    # messages name the file's own columns (a v1 file's v1 names)
    shown = {v: k for k, v in v1_names(paper_arm()).items()} if version == FORMAT_V1 else {}
    for name in names:
        if name not in columns:
            raise _fail(None, name, f"missing column (expected {','.join(names)})")
    n = len(columns["t"])
    if n == 0:
        raise ValueError("the log has no data rows")
    floats = _meta_floats(meta, arm)
    rate = floats.get("sample_rate_hz")
    if rate is None or rate <= 0:
        raise ValueError("metadata 'sample_rate_hz' is missing or not positive (a '#' line)")
    t = _floats("t", columns["t"])
    _check_time(t, rate)
    limits = code_limits(arm)
    counts = {
        k: _integers(
            shown.get(k, k),
            _floats(shown.get(k, k), columns[k]),
            *limits.get(k, (-ENCODER_MAX, ENCODER_MAX)),
        )
        for k in names[1:]
    }
    for name in names:
        if name.startswith("enc_") and counts[name][0] != 0:
            raise _fail(
                1,
                shown.get(name, name),
                f"the first count must be 0 (zero at the start angle), got {counts[name][0]}",
            )
    for name in names:
        if name.startswith("brake_"):
            counts[name] = counts[name].astype(bool)
    start = {j: floats[start_key(j)] for j in arm.names if start_key(j) in floats}
    return RigLog(t=t, counts=counts, sample_rate_hz=rate, arm=arm, start=start, metadata=meta)


def _version(
    version: str, columns: dict[str, NDArray[Any]], meta: dict[str, str], arm: Arm | None
) -> tuple[Arm, dict[str, NDArray[Any]], dict[str, str]]:
    """The arm, the v2 columns and the metadata of a v1 or v2 log."""
    if version == FORMAT_V1:  # the paper's arm, its columns renamed
        for name in COLUMNS_V1:
            if name not in columns:
                raise _fail(None, name, f"missing column (expected {','.join(COLUMNS_V1)})")
        if arm is not None and arm.sha256 != paper_arm().sha256:
            raise ValueError(f"a {FORMAT_V1} log is of the paper's arm, not of {arm.name!r}")
        renamed = {v1_names(paper_arm()).get(k, k): v for k, v in columns.items()}
        meta = dict(meta)
        for old, joint in (("z0_rad", "shoulder"), ("q0_rad", "elbow")):
            if old in meta:
                meta[start_key(joint)] = meta[old]
        return paper_arm(), renamed, meta
    named = meta.get("arm")
    if named is None:
        raise ValueError("metadata 'arm' is missing (a '# arm: NAME' line; twin list names them)")
    if arm is None:
        if named not in arm_names():
            raise ValueError(
                f"metadata 'arm': {named!r} is not a shipped arm: give its description (--arm FILE)"
            )
        arm = load_arm(named)
    if named != arm.name:
        raise ValueError(f"metadata 'arm': the log is of {named!r}, not of {arm.name!r}")
    logged = meta.get("arm_sha256")
    if logged is not None and logged != arm.sha256:
        raise ValueError(
            f"metadata 'arm_sha256': the log's description {logged[:12]}... is not the "
            f"given one {arm.sha256[:12]}... (the arm was edited since)"
        )
    return arm, columns, meta


def _meta_floats(meta: dict[str, str], arm: Arm) -> dict[str, float]:
    """The metadata's numbers: the sample rate and the joints' start angles."""
    floats = {}
    for key in ("sample_rate_hz", *(start_key(j) for j in arm.names)):
        if key in meta:
            try:
                floats[key] = float(meta[key])
            except ValueError:
                raise ValueError(f"metadata {key!r}: not a number: {meta[key]!r}") from None
            if not math.isfinite(floats[key]):
                raise ValueError(f"metadata {key!r}: not finite: {meta[key]!r}")
    return floats


def code_limits(arm: Arm, config: PlantConfig | None = None) -> dict[str, tuple[int, int]]:
    """The (lowest, highest) count of each D/A, tachometer and brake column."""
    config = config or PlantConfig()
    out: dict[str, tuple[int, int]] = {}
    for i in arm.motor_index:
        j = arm.joints[i]
        half = 2 ** (config.of("dac_bits", j) - 1)
        out[f"dac_{j.name}"] = (-half, half - 1)
        half = 2 ** (config.of("tach_bits", j) - 1)
        out[f"tach_{j.name}"] = (-half, half - 1)
    out.update({f"brake_{arm.names[i]}": (0, 1) for i in arm.brake_index})
    return out


def _check_time(t: NDArray[np.float64], rate: float) -> None:
    """``t`` finite, increasing and regular at ``rate`` within :data:`T_TOLERANCE`."""
    bad = ~np.isfinite(t)
    if bad.any():
        k = int(np.argmax(bad))
        raise _fail(k + 1, "t", f"not a finite time: {t[k]!r}")
    step = np.diff(t)
    if (step <= 0).any():
        k = int(np.argmax(step <= 0)) + 1
        raise _fail(k + 1, "t", f"time {t[k]!r} s does not increase (previous {t[k - 1]!r} s)")
    period = 1.0 / rate
    drift = np.abs(t - (t[0] + np.arange(len(t)) * period))
    off = drift > T_TOLERANCE * period
    if off.any():
        k = int(np.argmax(off))
        raise _fail(
            k + 1,
            "t",
            f"irregular: {t[k]!r} s is {drift[k] * 1e6:.3g} us off t0 + k / {rate:g} Hz "
            f"(tolerance {T_TOLERANCE * period * 1e6:.3g} us)",
        )


def _parse_csv(text: str) -> tuple[dict[str, NDArray[Any]], dict[str, str]]:
    """Metadata lines, header and rows of a CSV log (cells as text; :func:`validate` parses)."""
    lines = text.splitlines()
    meta: dict[str, str] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        body = lines[i][1:].strip()
        if body:
            key, sep, value = body.partition(":")
            if not sep or not key.strip():
                raise ValueError(
                    f"line {i + 1}: metadata must read '# key: value', got {lines[i]!r}"
                )
            meta[key.strip()] = value.strip()
        i += 1
    if i == len(lines):
        raise ValueError("no header row (expected t and the arm's columns, docs/rig-logs.md)")
    header = [h.strip() for h in lines[i].split(",")]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise _fail(None, twice[0], "the column is named twice (which one is meant?)")
    rows = [line.split(",") for line in lines[i + 1 :] if line.strip()]
    for r, cells in enumerate(rows):
        if len(cells) != len(header):
            raise ValueError(f"row {r + 1}: {len(cells)} cells, the header has {len(header)}")
    columns = {n: np.array([row[j] for row in rows], dtype=object) for j, n in enumerate(header)}
    return columns, meta


def _floats(name: str, values: NDArray[Any]) -> NDArray[np.float64]:
    """A column as float64; the first cell that is not a number is named."""
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        for r, cell in enumerate(values):
            try:
                float(cell)
            except (TypeError, ValueError):
                raise _fail(r + 1, name, f"not a number: {str(cell).strip()!r}") from None
        raise


def _parse_npz(path: Path) -> tuple[dict[str, NDArray[Any]], dict[str, str]]:
    """Columns and metadata (0-d entries) of an .npz log."""
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as f:
            head = f.read(8)
        raise ValueError(
            f"{str(path)!r} is not a readable .npz log: not a zip archive of .npy arrays, it "
            f"starts with {head!r} (a CSV log needs the .csv suffix)"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (ValueError, EOFError, zipfile.BadZipFile) as err:  # not an .npz, or pickled
        raise ValueError(f"{str(path)!r} is not a readable .npz log: {err}") from None
    columns, meta = {}, {}
    for key, value in arrays.items():
        if value.ndim == 0:
            meta[key] = str(value.item())
            continue
        if value.ndim != 1:
            raise _fail(None, key, f"expected a 1-d array, got shape {value.shape}")
        try:
            columns[key] = value.astype(float)
        except (TypeError, ValueError):
            raise _fail(None, key, f"not numbers (dtype {value.dtype})") from None
    lengths = {len(v) for v in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of different lengths: {sorted(lengths)}")
    return columns, meta


def read_log(path: Path | str, arm: Arm | None = None) -> RigLog:
    """Reads and validates a log (``.csv`` or ``.npz``; v2, or v1 as the paper's arm).

    ``arm``: the description the log must be of (None: the shipped arm its metadata names).

    Raises:
        ValueError: A malformed log, naming the 1-based data row and the column.
        OSError: The file cannot be read.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_LOG_BYTES:
        raise ValueError(
            f"{size / 2**20:.0f} MiB is past the largest log read, {MAX_LOG_BYTES // 2**20} MiB "
            "(docs/rig-logs.md): split it"
        )
    if path.suffix.lower() == ".npz":
        columns, meta = _parse_npz(path)
    else:  # utf-8-sig: Excel's "CSV UTF-8" starts with a byte-order mark
        columns, meta = _parse_csv(path.read_text(encoding="utf-8-sig", errors="replace"))
    return validate(columns, meta, arm)


def _meta(log: RigLog) -> dict[str, str]:
    """The metadata lines a log is written with (format, arm, rate, start angles first)."""
    known = {"format", "arm", "arm_sha256", "sample_rate_hz", "z0_rad", "q0_rad"}
    known |= {start_key(j) for j in log.arm.names}
    meta = {"format": FORMAT, "arm": log.arm.name, "arm_sha256": log.arm.sha256}
    meta |= {k: v for k, v in log.metadata.items() if k not in known}
    meta["sample_rate_hz"] = repr(log.sample_rate_hz)
    meta |= {start_key(j): repr(a) for j, a in log.start.items()}
    return meta


def csv_text(log: RigLog) -> str:
    """The log as v2 CSV text (metadata lines, header, one row per sample)."""
    out = io.StringIO()
    for key, value in _meta(log).items():
        out.write(f"# {key}: {value}\n")
    columns = log.columns()
    out.write(",".join(columns) + "\n")
    ints = np.column_stack([v for k, v in columns.items() if k != "t"])
    for t, row in zip(log.t, ints, strict=True):
        out.write(f"{float(t)!r}," + ",".join(str(int(v)) for v in row) + "\n")
    return out.getvalue()


def write_log(path: Path | str, log: RigLog) -> None:
    """Writes the log atomically (``twin.fileio``): CSV, or arrays if the name ends .npz.

    The .npz holds the columns (``t`` float64 as is, the counts int64) and the metadata as
    0-d text entries.  CSV times are written with Python's shortest exact repr, so a CSV
    read back equals the .npz bit for bit.

    Raises:
        twin.fileio.OutputError: The file cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        atomic_write(path, csv_text(log))
        return
    meta = {k: np.asarray(v) for k, v in _meta(log).items()}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **log.columns(), **meta)


def brake_commands(
    applied: NDArray[np.bool_], config: PlantConfig, joint: Joint | None = None
) -> NDArray[np.bool_]:
    """The brake column from a run's applied brake state: row 0 as is, changes as commands.

    A command at sample k_c takes effect at the first sample at or after k_c + L f
    (``twin.rig.brake``), so an applied change at sample k_a was commanded at
    k_a - ceil(L f) (L the engage or release latency, f the sample rate); a change less
    than that after the start is put at index 1 (data row 2, the earliest a command can be).
    """
    out = np.empty_like(applied)
    out[:] = applied[0]
    changes = np.flatnonzero(applied[1:] != applied[:-1]) + 1
    rate = config.sample_rate_hz
    for k in changes:
        latency = config.engage_latency(joint) if applied[k] else config.release_latency(joint)
        # 1e-6 samples: L f is a whole number up to rounding (0.02 s * 2900 Hz = 58).
        out[max(1, k - math.ceil(latency * rate - 1e-6)) :] = applied[k]
    return out
