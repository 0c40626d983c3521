"""The replay recording: rig and twin overlaid, channel by channel, the residual under each.

``twin replay`` (and ``twin calibrate``) hand :func:`write_replay_recording` one
:class:`ReplayPair` per log: the rig's log as read and the twin's replay of it in the same
format (``twin.sim.export.log_from_run``).  Visualization only receives data: nothing here
simulates or reads files.  One timeline, ``sim_time`` (the run recordings' name), in
seconds of the rig log's own ``t``: sample k of the twin is drawn at the rig's ``t[k]``.
Entity layout, per log ``L`` (its name, escaped as an entity-path part)::

    /L/{enc_active, enc_passive, tach}/rig       the rig's counts
    /L/{enc_active, enc_passive, tach}/twin      the twin's counts (its length: may be shorter)
    /L/{enc_active, enc_passive, tach}/residual  twin - rig [counts], over the common length
    /L/inputs/{dac, brake}                       the logged D/A code and brake command (0/1)
    /L/summary                                   markdown: NRMSE and max |twin - rig|

The layout, built once: a tab per log.  Left, six plots stacked: each channel (rig and twin
overlaid) with its residual under it, shorter; right, the summary (the numbers of
``twin.rig.compare.channel_errors``, the same function as the replay's JSON, and with
several logs the pooled numbers too), the D/A code and the brake command.  Colours are the
same in every plot: rig blue, twin orange, residual purple; legends are hidden, the titles
name the colours.  Channel plots are fitted to rig and twin together (6 % margins, as the
run recordings); residual plots are symmetric about zero (a bias shows as an offset from
the middle), +-1.06 max |residual|; every plot of a tab spans the log's whole time.

Counts hold their value for many samples, so each stream carries only the first and the
last sample of each run of equal values (:func:`held_samples`): the lines drawn and the
value at any time are those of the full stream, and a 6 s log (17 400 samples) takes about
1.3 MB instead of 3.1 MB.  The viewer's aggregation is off for these streams: it merges a
fixed number of consecutive points, and across a long held run it would draw a slope.
"""

from __future__ import annotations

import dataclasses
import hashlib
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike

from twin.rig.compare import COMPARED, Errors, channel_errors, common_length, pooled_errors
from twin.rig.logs import RigLog, format_constants
from twin.viz.colors import BLUE, ORANGE, PURPLE, Hue
from twin.viz.recording import data_range, save, tabbed
from twin.viz.streams import DEG, TIMELINE

#: Series colours and line widths [UI points]: the same in every plot.
RIG, TWIN, RESIDUAL = BLUE, ORANGE, PURPLE
WIDTHS = {"rig": 2.0, "twin": 1.2, "residual": 1.0}
#: Who each channel is for people: (joint and quantity, unit of its degree equivalent).
CHANNEL_NAMES = {
    "enc_active": ("shoulder angle z, encoder", "deg"),
    "enc_passive": ("elbow angle q, encoder", "deg"),
    "tach": ("shoulder rate z', tachometer", "deg/s"),
}


@dataclasses.dataclass(frozen=True)
class ReplayPair:
    """One log and the twin's replay of it.

    Attributes:
        name: The log's name (its file stem), unique within the pairs given together.
        rig: The rig's log as read (:class:`twin.rig.logs.RigLog`), N samples.
        twin: The twin's replay in the same format, at most N samples (fewer: the twin run
            failed part way; more are not drawn).
        note: One line shown with the numbers ("before calibration", the parameters used).
    """

    name: str
    rig: RigLog
    twin: RigLog
    note: str = ""


def _units() -> dict[str, float]:
    """The format's units: a count of each channel in deg (deg/s), a D/A code in N m.

    Keys: the channels of :data:`COMPARED` and ``dac`` (joint torque per code).
    """
    c = format_constants()
    return {
        "enc_active": c["encoder_resolution"] * DEG,
        "enc_passive": c["encoder_resolution"] * DEG,
        "tach": c["tach_resolution"] * DEG,
        "dac": c["torque_per_code"],
    }


def held_samples(values: np.ndarray) -> np.ndarray:
    """Indices of the samples a line of ``values`` needs: the first and last of each run.

    Counts hold their value for many samples (an encoder moving at 1 rad/s changes every
    18 samples at 2.9 kHz), and a line drawn through the first and the last sample of each
    run of equal values is the line through all of them; the latest value at or before any
    sample time is also the same.  So nothing shown is lost, and the file shrinks.

    Args:
        values: (N,) samples.

    Returns:
        Increasing indices into ``values``, (M,), M <= N; the first and last sample always.
    """
    n = len(values)
    keep = np.ones(n, dtype=bool)
    if n > 2:
        same = values[1:] == values[:-1]  # (N - 1,): sample k + 1 repeats sample k
        keep[1:-1] = ~(same[:-1] & same[1:])  # inside a run: equal to both neighbours
    return np.flatnonzero(keep)


def _line(
    rec: rr.RecordingStream,
    path: str,
    label: str,
    hue: Hue,
    width: float,
    t: np.ndarray,
    y: ArrayLike,
) -> None:
    """One scalar stream: its style (static), its held samples on the timeline (columns)."""
    values = np.asarray(y, dtype=np.float64)
    kept = held_samples(values)
    style = rr.SeriesLines(names=label, colors=[hue.rgb], widths=width, aggregation_policy="off")
    rec.log(path, style, static=True)
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=t[kept])],
        columns=rr.Scalars.columns(scalars=values[kept]),
    )


def _log_pair(rec: rr.RecordingStream, base: str, pair: ReplayPair) -> None:
    """The streams of one log: each channel rig, twin, residual; the inputs."""
    n = common_length(pair.rig, pair.twin)
    t = pair.rig.t
    for channel in COMPARED:
        rig = getattr(pair.rig, channel)
        twin = getattr(pair.twin, channel)[:n]
        _line(rec, f"{base}/{channel}/rig", f"rig {channel}", RIG, WIDTHS["rig"], t, rig)
        _line(rec, f"{base}/{channel}/twin", f"twin {channel}", TWIN, WIDTHS["twin"], t[:n], twin)
        residual = twin.astype(np.float64) - rig[:n]
        label = f"twin - rig {channel}"
        _line(
            rec, f"{base}/{channel}/residual", label, RESIDUAL, WIDTHS["residual"], t[:n], residual
        )
    _line(rec, f"{base}/inputs/dac", "dac code", RIG, WIDTHS["rig"], t, pair.rig.dac)
    _line(rec, f"{base}/inputs/brake", "brake command", RIG, WIDTHS["rig"], t, pair.rig.brake)


def _number(value: float | None, digits: str = ".3g") -> str:
    return "n/a" if value is None else format(value, digits)


def _table(errors: Errors, units: dict[str, float]) -> list[str]:
    """Markdown rows: per channel its NRMSE and max |twin - rig| in counts and degrees."""
    rows = ["| channel | NRMSE | max \\|twin - rig\\| |", "|---|---|---|"]
    for channel in COMPARED:
        e = errors[channel]
        largest = e["max_abs"]
        flat = e["nrmse"] is None and largest is not None  # compared, but the rig never moved
        nrmse = "n/a (rig range 0)" if flat else _number(e["nrmse"])
        worst = "n/a"
        if largest is not None:
            unit = CHANNEL_NAMES[channel][1]
            worst = f"{largest:.0f} counts ({largest * units[channel]:.3g} {unit})"
        rows.append(f"| {channel} | {nrmse} | {worst} |")
    return rows


def _cut_note(pair: ReplayPair) -> str | None:
    """What a shorter replay means, or None when the twin covers the whole log."""
    n, total = common_length(pair.rig, pair.twin), len(pair.rig.t)
    if n >= total:
        return None
    end = f"t = {pair.rig.t[n - 1]:.4g} s" if n else "its start"
    return (
        f"**The twin's replay ends at {end}** ({n} of {total} samples): the twin run failed "
        "there. Its lines stop; the numbers cover the common part only."
    )


def _summary(pair: ReplayPair, units: dict[str, float], pooled: tuple[int, Errors] | None) -> str:
    """The markdown panel of one log."""
    n = common_length(pair.rig, pair.twin)
    lines = [f"## {pair.name}"]
    if pair.note:
        lines += ["", pair.note]
    cut = _cut_note(pair)
    if cut:
        lines += ["", cut]
    seconds = n / pair.rig.sample_rate_hz
    lines += ["", f"Twin against rig over {n} samples ({seconds:.4g} s):", ""]
    lines += _table(channel_errors(pair.rig, pair.twin), units)
    if pooled is not None:
        count, errors = pooled
        which = f" ({pair.note})" if pair.note else ""
        lines += ["", f"All {count} logs pooled{which}:", "", *_table(errors, units)]
    lines += [
        "",
        "NRMSE = RMS(twin - rig) / (max(rig) - min(rig)), over the common samples "
        "(`twin.rig.compare`).",
    ]
    return "\n".join(lines)


def _symmetric(values: np.ndarray) -> tuple[float, float]:
    """A residual plot's y range: +-1.06 max |values| (all zero: +-1)."""
    top = float(np.max(np.abs(values))) if values.size else 0.0
    top = 1.06 * top if top > 0 else 1.0
    return -top, top


def _time_axis(t: np.ndarray) -> rrb.TimeAxis:
    """The x axis of every plot of a log: the log's whole span.

    So a residual lines up under its channel even where the twin's replay stops early.
    """
    return rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=float(t[0])),
            end=rrb.TimeRangeBoundary.absolute(seconds=float(t[-1])),
        ),
        zoom_lock=False,
    )


def _plot(
    name: str, paths: list[str], y_range: tuple[float, float], x_axis: rrb.TimeAxis
) -> rrb.TimeSeriesView:
    """A time-series view of ``paths``: given axes, no legend (the title names colours)."""
    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=paths,
        axis_x=x_axis,
        axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False),
        plot_legend=rrb.PlotLegend(visible=False),
    )


def _channel_views(base: str, pair: ReplayPair, units: dict[str, float]) -> list[rrb.View]:
    """Per channel its overlay and, under it, its residual."""
    n = common_length(pair.rig, pair.twin)
    ends = f", ends at {pair.rig.t[n - 1]:.3g} s" if 0 < n < len(pair.rig.t) else ""
    x_axis = _time_axis(pair.rig.t)
    out: list[rrb.View] = []
    for channel in COMPARED:
        rig = getattr(pair.rig, channel)
        twin = getattr(pair.twin, channel)[:n]
        who, unit = CHANNEL_NAMES[channel]
        scale = f"[counts; 1 count = {units[channel]:.3g} {unit}]"
        overlay = f"{channel}, {who} {scale}: rig ({RIG.name}), twin ({TWIN.name}{ends})"
        paths = [f"{base}/{channel}/rig", f"{base}/{channel}/twin"]
        out.append(_plot(overlay, paths, data_range([rig, twin], None), x_axis))
        residual = twin.astype(np.float64) - rig[:n]
        largest = f", max |r| = {np.max(np.abs(residual)):.0f}" if n else ""
        title = f"{channel} residual r = twin - rig [counts{largest}] ({RESIDUAL.name})"
        out.append(_plot(title, [f"{base}/{channel}/residual"], _symmetric(residual), x_axis))
    return out


def _tab(base: str, pair: ReplayPair, units: dict[str, float], pooled: bool) -> rrb.Container:
    """One log's tab: the six channel plots left; numbers and inputs right."""
    x_axis = _time_axis(pair.rig.t)
    per_code = units["dac"]
    peak = float(np.max(np.abs(pair.rig.dac))) * per_code
    dac = f"dac code [1 code = {per_code:.4f} N m; peak {peak:.3g} N m] ({RIG.name})"
    brake = f"brake command (1 = engage) ({RIG.name})"
    right = rrb.Vertical(
        rrb.TextDocumentView(name="twin against rig", origin=f"{base}/summary"),
        _plot(dac, [f"{base}/inputs/dac"], data_range([pair.rig.dac], None), x_axis),
        _plot(brake, [f"{base}/inputs/brake"], (-0.1, 1.1), x_axis),
        row_shares=[6, 2, 1] if pooled else [3, 2, 1],  # pooled: a second table
    )
    left = rrb.Vertical(*_channel_views(base, pair, units), row_shares=[3, 2] * len(COMPARED))
    return rrb.Horizontal(left, right, column_shares=[5, 2], name=pair.name)


def replay_recording_id(title: str, pairs: Sequence[ReplayPair]) -> str:
    """A recording id unique to the logs shown and deterministic in them (cf. recording.py)."""
    digest = hashlib.sha256(title.encode())
    for pair in pairs:
        digest.update(f"{pair.name}\0{pair.note}\0".encode())
        for log in (pair.rig, pair.twin):
            digest.update(np.ascontiguousarray(log.t).tobytes())
            for values in log.columns().values():
                digest.update(np.ascontiguousarray(values).tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def write_replay_recording(
    path: Path | str,
    pairs: Sequence[ReplayPair],
    *,
    title: str = "twin replay",
    application_id: str = "passive_arm_twin",
) -> None:
    """Writes one .rrd showing each log's replay: rig and twin overlaid, residuals under.

    Args:
        path: Output file.
        pairs: One per log (unique names), in tab order.
        title: What the recording shows (part of its id: another title, another id).
        application_id: Rerun application id (the run recordings' by default).

    The stream is kept in memory and written with :func:`twin.fileio.atomic_write`, as
    :func:`twin.viz.recording.write_recording` does.

    Raises:
        ValueError: No pairs, or two with the same name.
        twin.fileio.OutputError: The file cannot be written (one line).
    """
    names = [p.name for p in pairs]
    if not names:
        raise ValueError("no logs to record")
    if len(set(names)) < len(names):
        raise ValueError(f"log names must be unique, got {names}")
    units = _units()
    groups: dict[str, list[ReplayPair]] = {}
    for pair in pairs:  # pooled over the logs of one note ("before" / "after" calibration)
        groups.setdefault(pair.note, []).append(pair)
    pooled = {
        note: (len(group), pooled_errors([(p.rig, p.twin) for p in group]))
        for note, group in groups.items()
        if len(group) > 1
    }
    rec = rr.RecordingStream(
        application_id=application_id, recording_id=replay_recording_id(title, pairs)
    )
    memory = rec.memory_recording()
    tabs = []
    for pair in pairs:
        base = "/" + rr.escape_entity_path_part(pair.name)
        _log_pair(rec, base, pair)
        summary = _summary(pair, units, pooled.get(pair.note))
        rec.log(
            f"{base}/summary", rr.TextDocument(summary, media_type="text/markdown"), static=True
        )
        tabs.append(_tab(base, pair, units, pair.note in pooled))
    save(rec, memory, path, lambda: tabbed(tabs))
