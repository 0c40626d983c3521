"""Rig log format v1 (docs/rig-logs.md): :class:`RigLog`, :func:`read_log`, :func:`write_log`.

A rig log holds what the rig's data acquisition sees, in its own integer units, one row per
control sample: the D/A code sent to the amplifier, both encoder counts, the tachometer's
A/D count and the brake.  ``twin.sim.export.log_from_run`` turns a twin run into such a log
(``twin export-log``; in the simulation's layer, above this one).  Every number of the format
comes from the twin's own defaults (:class:`twin.plant.config.PlantConfig`, the MJCF motor
rating), see :func:`format_constants`.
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
from twin.plant.config import PlantConfig

#: The format's version, written as the ``format`` metadata line.
FORMAT = "rig-log v1"
#: The columns, in the order of the CSV header.
COLUMNS = ("t", "dac", "enc_active", "enc_passive", "tach", "brake")
#: Integer columns (everything but ``t``).
COUNTS = COLUMNS[1:]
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
#: Metadata keys the reader knows (others are kept as text).
META_FLOATS = ("sample_rate_hz", "z0_rad", "q0_rad")

IntArray = NDArray[np.int64]


@dataclasses.dataclass(frozen=True)
class RigLog:
    """One rig log, N samples.

    Attributes:
        t: Sample times [s], shape (N,), float64, regular at ``sample_rate_hz``.
        dac: D/A codes, shape (N,), int64 in [-2048, 2047]; joint torque code * 229.585 / 2048
            N m.
        enc_active: Shoulder (z) encoder counts, (N,) int64, floor((z - z0) / (2 pi / 1000)).
        enc_passive: Elbow (q) encoder counts, (N,) int64, floor((q - q0) / (2 pi / 1000)).
        tach: Tachometer A/D counts, (N,) int64 in [-2048, 2047], rint(z' / 0.0005411 rad/s).
        brake: Brake, (N,) bool: row 0 the state at t_0, later changes commands.
        sample_rate_hz: Sample rate [Hz].
        z0: Initial shoulder angle [rad] (encoder zero), None if the log does not say.
        q0: Initial elbow angle [rad] (encoder zero), None if the log does not say.
        metadata: Every metadata line, key -> text (the known ones included).
    """

    t: NDArray[np.float64]
    dac: IntArray
    enc_active: IntArray
    enc_passive: IntArray
    tach: IntArray
    brake: NDArray[np.bool_]
    sample_rate_hz: float
    z0: float | None = None
    q0: float | None = None
    metadata: dict[str, str] = dataclasses.field(default_factory=dict)

    def columns(self) -> dict[str, NDArray[Any]]:
        """The six columns by name (``brake`` as int64 0/1)."""
        out: dict[str, NDArray[Any]] = {k: getattr(self, k) for k in COLUMNS}
        out["brake"] = self.brake.astype(np.int64)
        return out

    def equals(self, other: RigLog) -> bool:
        """Same columns (``t`` bit for bit), rate and initial angles."""
        same = all(
            np.array_equal(a, b)
            for a, b in zip(self.columns().values(), other.columns().values(), strict=True)
        )
        return same and (self.sample_rate_hz, self.z0, self.q0) == (
            other.sample_rate_hz,
            other.z0,
            other.q0,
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


def validate(columns: dict[str, NDArray[Any]], meta: dict[str, str]) -> RigLog:
    """Checks parsed columns and metadata against format v1 and builds the :class:`RigLog`.

    Args:
        columns: Column name -> (N,) float array (every cell already a number).
        meta: Metadata key -> text.

    Raises:
        ValueError: Naming the 1-based data row (or ``header``/``metadata``) and column.
    """
    for name in COLUMNS:
        if name not in columns:
            raise _fail(None, name, f"missing column (expected {','.join(COLUMNS)})")
    n = len(columns["t"])
    if n == 0:
        raise ValueError("the log has no data rows")
    floats = {}
    for key in META_FLOATS:
        if key in meta:
            try:
                floats[key] = float(meta[key])
            except ValueError:
                raise ValueError(f"metadata {key!r}: not a number: {meta[key]!r}") from None
            if not math.isfinite(floats[key]):
                raise ValueError(f"metadata {key!r}: not finite: {meta[key]!r}")
    if meta.get("format", FORMAT) != FORMAT:
        raise ValueError(f"metadata 'format': {meta['format']!r}, this reader reads {FORMAT!r}")
    rate = floats.get("sample_rate_hz")
    if rate is None or rate <= 0:
        raise ValueError("metadata 'sample_rate_hz' is missing or not positive (a '#' line)")
    t = np.asarray(columns["t"], dtype=float)
    _check_time(t, rate)
    constants = format_constants()
    code = int(constants["code_min"]), int(constants["code_max"])
    ranges = {"dac": code, "tach": code, "brake": (0, 1)}
    counts = {
        k: _integers(
            k, np.asarray(columns[k], dtype=float), *ranges.get(k, (-ENCODER_MAX, ENCODER_MAX))
        )
        for k in COUNTS
    }
    for name in ("enc_active", "enc_passive"):
        if counts[name][0] != 0:
            raise _fail(
                1,
                name,
                f"the first count must be 0 (zero at the start angle), got {counts[name][0]}",
            )
    brake = counts["brake"]
    if ((brake != 0) & (brake != 1)).any():
        k = int(np.argmax((brake != 0) & (brake != 1)))
        raise _fail(k + 1, "brake", f"expected 0 or 1, got {brake[k]}")
    return RigLog(
        t=t,
        dac=counts["dac"],
        enc_active=counts["enc_active"],
        enc_passive=counts["enc_passive"],
        tach=counts["tach"],
        brake=brake.astype(bool),
        sample_rate_hz=rate,
        z0=floats.get("z0_rad"),
        q0=floats.get("q0_rad"),
        metadata=dict(meta),
    )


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
    """Metadata lines, header and rows of a CSV log (cells parsed as floats)."""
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
        raise ValueError("no header row (expected " + ",".join(COLUMNS) + ")")
    header = [h.strip() for h in lines[i].split(",")]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise _fail(None, twice[0], "the column is named twice (which one is meant?)")
    for name in COLUMNS:
        if name not in header:
            raise _fail(None, name, f"missing column (expected {','.join(COLUMNS)})")
    rows = [line.split(",") for line in lines[i + 1 :] if line.strip()]
    for r, cells in enumerate(rows):
        if len(cells) != len(header):
            raise ValueError(f"row {r + 1}: {len(cells)} cells, the header has {len(header)}")
    columns = {}
    for name in COLUMNS:
        j = header.index(name)
        cells = [row[j] for row in rows]
        try:
            columns[name] = np.array(cells, dtype=float)
        except ValueError:
            for r, cell in enumerate(cells):
                try:
                    float(cell)
                except ValueError:
                    raise _fail(r + 1, name, f"not a number: {cell.strip()!r}") from None
    return columns, meta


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
        if key in COLUMNS:
            if value.ndim != 1:
                raise _fail(None, key, f"expected a 1-d array, got shape {value.shape}")
            try:
                columns[key] = value.astype(float)
            except (TypeError, ValueError):
                raise _fail(None, key, f"not numbers (dtype {value.dtype})") from None
        elif value.ndim == 0:
            meta[key] = str(value.item())
    lengths = {len(v) for v in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of different lengths: {sorted(lengths)}")
    return columns, meta


def read_log(path: Path | str) -> RigLog:
    """Reads and validates a format v1 log (``.csv`` or ``.npz``).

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
    return validate(columns, meta)


def csv_text(log: RigLog) -> str:
    """The log as format v1 CSV text (metadata lines, header, one row per sample)."""
    out = io.StringIO()
    meta = {"format": FORMAT, **log.metadata, "sample_rate_hz": repr(log.sample_rate_hz)}
    if log.z0 is not None:
        meta["z0_rad"] = repr(log.z0)
    if log.q0 is not None:
        meta["q0_rad"] = repr(log.q0)
    for key, value in meta.items():
        out.write(f"# {key}: {value}\n")
    out.write(",".join(COLUMNS) + "\n")
    ints = np.column_stack([log.columns()[k] for k in COUNTS])
    for t, row in zip(log.t, ints, strict=True):
        out.write(f"{float(t)!r}," + ",".join(str(int(v)) for v in row) + "\n")
    return out.getvalue()


def write_log(path: Path | str, log: RigLog) -> None:
    """Writes the log atomically (``twin.fileio``): CSV, or arrays if the name ends .npz.

    The .npz holds the six columns (``t`` float64 as is, the counts int64) and the metadata
    as 0-d entries.  CSV times are written with Python's shortest exact repr, so a CSV read
    back equals the .npz bit for bit.

    Raises:
        twin.fileio.OutputError: The file cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz":
        atomic_write(path, csv_text(log))
        return
    meta: dict[str, Any] = {"format": FORMAT, **log.metadata}
    meta["sample_rate_hz"] = log.sample_rate_hz
    meta.update({k: v for k, v in (("z0_rad", log.z0), ("q0_rad", log.q0)) if v is not None})
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **log.columns(), **{k: np.asarray(v) for k, v in meta.items()})


def brake_commands(applied: NDArray[np.bool_], config: PlantConfig) -> NDArray[np.bool_]:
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
        latency = config.engage_latency() if applied[k] else config.release_latency()
        # 1e-6 samples: L f is a whole number up to rounding (0.02 s * 2900 Hz = 58).
        out[max(1, k - math.ceil(latency * rate - 1e-6)) :] = applied[k]
    return out
