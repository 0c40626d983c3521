"""One Rerun recording per scenario run: the writer and its default layout.

``write_recording`` calls the ``log_*`` functions of ``twin.viz.streams`` (one per stream)
for every run, then builds the layout once from what they wrote: tabs of few, tall views,
sized for a 1600 x 900 window (side panels and the time panel start collapsed).

* ``tracking`` (``motion`` without a reference): the arm(s) in 3D and the events on the
  left; on the right the elbow angle q against q_d, the tracking error q - q_d and the
  shoulder torque (the position task adds the shoulder z against z_d; runs without a
  reference show z, or, without torque, the elbow rate and the brake torque).
* ``sensors``: angles and rates, true against measured (encoder, filter, tachometer), and
  the commanded against the applied torque.
* ``sliding mode`` (runs that log s): the phase portraits, framed to their trajectories,
  and s with the layer +-Phi.
* ``brake & events``: the brake's state and torque, the events (angles in degrees).

Every plot's y range is fitted to its data and its legend is hidden: the view's title names
each series and its colour.  In a comparison each controller has its colour family.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import uuid
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.controllers.passive import LAMBDA, PHI
from twin.fileio import atomic_write
from twin.plant.params import ArmParams
from twin.sim.log import Event
from twin.viz.streams import (
    SERIES,
    TIMELINE,
    Palette,
    PhaseFrame,
    log_arm,
    log_brake,
    log_error,
    log_events,
    log_joint_motion,
    log_phase_portrait,
    log_sil,
    log_sliding,
    log_torque,
    palettes,
)

Entry = tuple[str, str]  # (run, series key of twin.viz.streams.SERIES)


@dataclasses.dataclass(frozen=True)
class RunStreams:
    """What was written for one run: its colours, its scalar streams, its phase portrait.

    Attributes:
        palette: The run's colours.
        series: Plotted values per series key (``joints/q`` ...), each (N,).
        phase: The phase portrait's frame (None: the run has no reference).
        arm_box: The box the arm swept [m], ``[[x_lo, y_lo], [x_hi, y_hi]]``.
    """

    palette: Palette
    series: dict[str, np.ndarray]
    phase: PhaseFrame | None
    arm_box: np.ndarray


def _each(streams: Mapping[str, RunStreams], key: str, runs: Sequence[str] = ()) -> list[Entry]:
    """(run, key) for every run (or those of ``runs``) that wrote ``key``."""
    return [(r, key) for r in (runs or streams) if key in streams[r].series]


def _shared(streams: Mapping[str, RunStreams], key: str) -> list[Entry]:
    """A reference every run shares (q_d, +-Phi) once; all of them if they differ."""
    entries = _each(streams, key)
    if entries:
        first = streams[entries[0][0]].series[key]
        if all(np.array_equal(streams[r].series[key], first) for r, _ in entries):
            return entries[:1]
    return entries


def _legend(streams: Mapping[str, RunStreams], entries: Sequence[Entry]) -> str:
    """Which line is which, by colour: ``smc (red), ctc (blue), q_d (black)``.

    Lines of the runs are named by the run when several are shown, and by the series
    when a run shows several; references (q_d, +-Phi) by their name.  References of one
    colour share one item.
    """
    kinds = {k for _, k in entries if SERIES[k].slot in ("main", "second")}
    runs = {r for r, k in entries if SERIES[k].slot in ("main", "second")}
    items: dict[str, list[str]] = {}  # colour -> names
    for run, key in entries:
        style = SERIES[key]
        hue = streams[run].palette.hue(style.slot)
        if style.slot in ("ref", "band"):
            names = [style.label]
        else:
            names = [streams[run].palette.label] if len(runs) > 1 else []
            names += [style.label] if len(kinds) > 1 or not names else []
        items.setdefault(hue.name, []).append(" ".join(names))
    return ", ".join(f"{' / '.join(dict.fromkeys(n))} ({hue})" for hue, n in items.items())


def data_range(
    values: Sequence[np.ndarray], fixed: tuple[float, float] | None
) -> tuple[float, float]:
    """The y range of a plot: its data with 6 % margins (a flat line: +-1 around it)."""
    if fixed is not None:
        return fixed
    data = np.concatenate([np.ravel(v) for v in values]) if values else np.zeros(1)
    data = data[np.isfinite(data)]
    lo, hi = (float(data.min()), float(data.max())) if data.size else (0.0, 0.0)
    span = hi - lo
    if span <= 1e-9 * max(1.0, abs(lo), abs(hi)):
        return lo - 1.0, hi + 1.0
    return lo - 0.06 * span, hi + 0.06 * span


def _plot(
    streams: Mapping[str, RunStreams],
    quantity: str,
    entries: Sequence[Entry],
    fixed: tuple[float, float] | None = None,
) -> rrb.TimeSeriesView:
    """A time-series view of ``entries``: y fitted to them, no legend, colours in the title."""
    lo, hi = data_range([streams[r].series[k] for r, k in entries], fixed)
    return rrb.TimeSeriesView(
        name=f"{quantity}: {_legend(streams, entries)}",
        origin="/",
        contents=[f"/{r}/{k}" for r, k in entries],
        axis_y=rrb.ScalarAxis(range=(lo, hi), zoom_lock=False),
        plot_legend=rrb.PlotLegend(visible=False),
    )


def events_view() -> rrb.TextLogView:
    """The events of every run (the text names the run: no entity-path column)."""
    return rrb.TextLogView(
        name="events",
        origin="/",
        columns=rrb.TextLogColumns(
            text_log_columns=[
                rrb.encodings.TextLogColumn(kind, visible=kind.name != "EntityPath")
                for kind in rrb.encodings.TextLogColumnKind
            ]
        ),
    )


def _main_runs(streams: Mapping[str, RunStreams]) -> list[str]:
    """The runs shown as arms and phase portraits: the payload scenario's nominal runs not."""
    main = [r for r in streams if not r.endswith("_nominal")]
    return main or list(streams)


def eye(box: np.ndarray) -> rrb.EyeControls3D:
    """A camera above the swept box, tilted 30 deg towards -y, far enough to see all of it."""
    centre = box.mean(axis=0)
    reach = max(float(np.max(box[1] - box[0])) / 2, 0.2)  # [m]; a still arm: its links
    distance = 2.8 * reach  # fits the box into the ~55 deg view cone, with a margin
    tilt = np.radians(30.0)
    return rrb.EyeControls3D(
        position=(
            float(centre[0]),
            float(centre[1] - distance * np.sin(tilt)),
            float(distance * np.cos(tilt)),
        ),
        look_target=(float(centre[0]), float(centre[1]), 0.0),
        eye_up=(0.0, 0.0, 1.0),
    )


def _first_tab(streams: Mapping[str, RunStreams]) -> rrb.Container:
    """The tab a run opens on: arms and events left, 3 or 4 tall plots right."""
    single = len(streams) == 1
    has_ref = bool(_each(streams, "error"))
    torque = any(np.any(s.series["torque/applied"] != 0.0) for s in streams.values())
    plots = [
        _plot(
            streams,
            "elbow angle q [deg]",
            _each(streams, "joints/q") + _shared(streams, "joints/q_ref"),
        )
    ]
    if has_ref:
        plots.append(_plot(streams, "tracking error q - q_d [deg]", _each(streams, "error")))
    if _each(streams, "joints/z_ref") or (torque and not has_ref):
        z = _each(streams, "joints/z") + _shared(streams, "joints/z_ref")
        plots.append(_plot(streams, "shoulder angle z [deg]", z))
    if torque:
        applied = _each(streams, "torque/applied")
        plots.append(_plot(streams, "shoulder torque, applied [N m]", applied))
    else:
        plots.append(_plot(streams, "elbow rate q' [deg/s]", _each(streams, "rates/qd")))
        plots.append(_plot(streams, "brake torque [N m]", _each(streams, "brake/torque")))
    trail = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-1.0),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    arms = [
        rrb.Spatial3DView(
            name=f"arm, {r} (tip trail: last 1 s)" if not single else "arm (tip trail: last 1 s)",
            origin=f"/{r}/arm",
            time_ranges=[trail],
            eye_controls=eye(streams[r].arm_box),
        )
        for r in _main_runs(streams)
    ]
    left = rrb.Vertical(*arms, events_view(), row_shares=[3] * len(arms) + [2])
    if len(plots) == 4:  # the position task: angles above, error and torque below
        right: rrb.Container = rrb.Grid(plots[0], plots[2], plots[1], plots[3], grid_columns=2)
    else:
        right = rrb.Vertical(*plots)
    return rrb.Horizontal(
        left,
        right,
        column_shares=[1, 2],
        name="tracking" if has_ref else "motion",
    )


def _sensor_tab(streams: Mapping[str, RunStreams]) -> rrb.Container:
    """True against measured angles and rates, commanded against applied torque."""

    def pair(quantity: str, true: str, measured: str) -> rrb.TimeSeriesView:
        entries = [e for r in streams for k in (true, measured) for e in _each(streams, k, [r])]
        return _plot(streams, quantity, entries)

    return rrb.Vertical(
        rrb.Horizontal(
            pair("elbow q [deg]", "joints/q", "joints/q_meas"),
            pair("shoulder z [deg]", "joints/z", "joints/z_meas"),
        ),
        rrb.Horizontal(
            pair("elbow rate q' [deg/s]", "rates/qd", "rates/qd_meas"),
            pair("shoulder rate z' [deg/s]", "rates/zd", "rates/zd_meas"),
        ),
        pair("shoulder torque [N m]", "torque/command", "torque/applied"),
        name="sensors",
    )


def _phase_view(streams: Mapping[str, RunStreams], run: str) -> rrb.Spatial2DView:
    """Phase portrait of ``run``, framed to its trajectory; the whole past up to the cursor."""
    frame = streams[run].phase
    assert frame is not None
    past = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    who = f" {run}" if len(streams) > 1 else ""
    layer = "all inside the layer |s| < Phi" if frame.in_layer else "s = +-Phi (gray)"
    return rrb.Spatial2DView(
        name=f"phase portrait{who} {frame.plane} [rad]: trajectory "
        f"({streams[run].palette.main.name}), target (black), {layer}",
        origin=f"/{run}/phase",
        time_ranges=[past],
        visual_bounds=rrb.VisualBounds2D(x_range=frame.x_range, y_range=frame.y_range),
    )


def _sliding_tab(streams: Mapping[str, RunStreams]) -> rrb.Container | None:
    """Phase portraits above, s with its layer below (None: no run logs s or has a target)."""
    portraits = [_phase_view(streams, r) for r in _main_runs(streams) if streams[r].phase]
    s = _each(streams, "sliding/s")
    parts: list[rrb.Container | rrb.View] = []
    if portraits:
        parts.append(rrb.Horizontal(*portraits))
    if s:
        band = _shared(streams, "sliding/phi_plus") + _shared(streams, "sliding/phi_minus")
        parts.append(_plot(streams, "sliding variable s [rad/s]", s + band))
    if not parts:
        return None
    return rrb.Vertical(*parts, row_shares=[3, 2][: len(parts)], name="sliding mode")


def _brake_tab(streams: Mapping[str, RunStreams]) -> rrb.Container:
    """Brake engaged / slipping (0/1) and its torque, and the events."""
    state = [
        e
        for r in streams
        for k in ("brake/engaged", "brake/slipping")
        for e in _each(streams, k, [r])
    ]
    return rrb.Vertical(
        _plot(streams, "brake state (1 = on)", state, fixed=(-0.1, 1.1)),
        _plot(streams, "brake torque on the elbow [N m]", _each(streams, "brake/torque")),
        events_view(),
        row_shares=[2, 2, 1],
        name="brake & events",
    )


def _sil_tab(streams: Mapping[str, RunStreams]) -> rrb.Container | None:
    """A remote controller's round trip per sample and its missed samples (None: none)."""
    latency = _each(streams, "sil/latency")
    if not latency:
        return None
    return rrb.Vertical(
        _plot(streams, "round trip frame -> command [us]", latency),
        _plot(
            streams, "missed sample (1 = D/A held)", _each(streams, "sil/missed"), fixed=(-0.1, 1.1)
        ),
        row_shares=[3, 1],
        name="SIL timing",
    )


def blueprint(streams: Mapping[str, RunStreams], tab: str | None = None) -> rrb.Blueprint:
    """The default layout of a recording: tabs, the first (or ``tab``) active, panels collapsed.

    Raises:
        ValueError: ``tab`` is not one of the recording's tabs (their names are listed).
    """
    tabs = [_first_tab(streams), _sensor_tab(streams), _sliding_tab(streams), _brake_tab(streams)]
    tabs.append(_sil_tab(streams))
    return tabbed([t for t in tabs if t is not None], tab)


def tabbed(tabs: Sequence[rrb.Container], tab: str | None = None) -> rrb.Blueprint:
    """Every recording's layout: its tabs, the first (or ``tab``) active, panels collapsed.

    Raises:
        ValueError: No tab is named ``tab`` (the names are listed).
    """
    names = [str(t.name) for t in tabs]
    if tab is not None and tab not in names:
        raise ValueError(f"no tab {tab!r} in this recording; its tabs: {', '.join(names)}")
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0 if tab is None else names.index(tab)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )


def save(rec: rr.RecordingStream, memory: Any, path: str | Path, layout: Any) -> None:
    """Sends the layout (built last, from what was logged), then writes the stream atomically.

    Args:
        rec: The recording, its streams logged.
        memory: Its ``memory_recording()``.
        path: The file.
        layout: Returns the blueprint; if it raises (an unknown tab) the stream is dropped
            quietly (no "Dropping data" warning) and no file is written.

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
    """
    try:
        blueprint_ = layout()
    except ValueError:
        memory.drain_as_bytes()
        rec.disconnect()
        raise
    rec.send_blueprint(blueprint_, make_active=True, make_default=True)
    rec.flush()
    data = memory.drain_as_bytes()  # the whole stream, its footer included
    rec.disconnect()
    atomic_write(path, data)


def recording_id(title: str, runs: Mapping[str, tuple[Any, Sequence[Event]]]) -> str:
    """A recording id unique to the recorded data and deterministic in it.

    Two recordings of different runs (say, two seeds) never share an id, so the viewer
    never merges them when both are opened; the same run recorded twice gets the same id
    (and the same bytes).
    """
    digest = hashlib.sha256(title.encode())
    for name, (log, _) in runs.items():
        digest.update(name.encode())
        for channel, values in sorted(log.as_dict().items()):  # every channel: seeds differ
            digest.update(channel.encode())
            digest.update(np.ascontiguousarray(values).tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def write_recording(
    path: str | Path,
    *,
    title: str,
    runs: Mapping[str, tuple[Any, Sequence[Event]]],
    params: ArmParams,
    payload_mass: float = 0.0,
    lam: float = LAMBDA,
    phi: float = PHI,
    tab: str | None = None,
) -> None:
    """Writes one .rrd with every run in ``runs`` (controller -> (log, events)).

    The streams are written first; the layout, built once from what they hold, follows.

    Args:
        path: Output file.
        title: Recording name (the scenario).
        runs: Logs and events per controller; several controllers make a comparison.
        params: Arm geometry for the 3D view (the plant's: payload folded in is fine).
        payload_mass: Payload mass shown at the tip [kg].
        lam: lambda of the sliding surface (phase-portrait lines).
        phi: Boundary layer Phi [rad/s].
        tab: The tab the viewer opens on (its name, e.g. ``sliding mode``); the first one by
            default.

    The stream is kept in memory and written with :func:`twin.fileio.atomic_write`:
    ``RecordingStream.save`` writes from a background thread, which on a full disk logs
    several lines on stderr and raises a ``RuntimeError`` without the reason, leaving a cut
    file in place.

    Raises:
        twin.fileio.OutputError: The file cannot be written (one line).
        ValueError: ``tab`` is not one of the recording's tabs.
    """
    rec = rr.RecordingStream(
        application_id="passive_arm_twin", recording_id=recording_id(title, runs)
    )
    memory = rec.memory_recording()
    colours = palettes(list(runs))
    streams: dict[str, RunStreams] = {}
    for name, (log, events) in runs.items():
        palette = colours[name]
        series = log_joint_motion(rec, name, log, palette)
        series |= log_error(rec, name, log, palette)
        series |= log_torque(rec, name, log, palette)
        series |= log_sliding(rec, name, log, phi, palette)
        series |= log_brake(rec, name, log, palette)
        series |= log_sil(rec, name, log, palette)
        frame = log_phase_portrait(rec, name, log, lam, phi, palette)
        box = log_arm(rec, name, log, params, payload_mass, palette)
        log_events(rec, name, events)
        streams[name] = RunStreams(palette, series, frame, box)
    save(rec, memory, path, lambda: blueprint(streams, tab))


#: How an .rrd file starts and ends (rerun 0.41: a FourCC header, a footer marker and
#: its 4-byte version at the very end).
RRD_HEADER, RRD_FOOTER = b"RRF2", b"RRF2FOOT"


def recording_problem(path: str | Path) -> str | None:
    """What is wrong with a recording file, or None if rerun reads it whole.

    Checks the header and the footer (a cut file has none: an interrupted write), then
    reads the recording twice with ``rerun.chunk.RrdReader``: every chunk through the
    footer's index (its byte spans and CRC), and the file front to back as a stream.  The
    stream stops silently at a damaged frame (rerun logs it and ends the stream), so the
    two must hold the same number of chunks.  A changed number inside a chunk's column
    decodes: rerun 0.41 keeps no checksum of chunk data (docs/changes.md).

    Args:
        path: The file.

    Returns:
        One line naming the problem (``not a Rerun recording ...``, ``truncated ...``,
        ``cannot be decoded: ...``, ``cannot be read whole: ...``), or None.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(RRD_HEADER))
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - len(RRD_FOOTER) - 4))
            tail = fh.read()
    except OSError as err:
        return f"cannot be read: {err.strerror}"
    if size == 0:
        return "is empty"
    if head != RRD_HEADER:
        kind = " (a zip file: an .npz?)" if head.startswith(b"PK") else ""
        return f"is not a Rerun recording{kind}: it starts with {head!r}, not {RRD_HEADER!r}"
    if not tail.startswith(RRD_FOOTER):
        return f"is truncated ({size} bytes, no end-of-recording footer): an interrupted write?"
    try:
        with _quiet_stderr():
            return _decode_problem(path)
    except Exception as err:  # rerun raises RuntimeError (and ValueError) on bad data
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        return f"cannot be decoded: {first}"


def _decode_problem(path: str | Path) -> str | None:
    """Decodes every store of the file by index and as a stream; the problem or None.

    Raises:
        RuntimeError: rerun could not decode a chunk (ValueError: a store it cannot open).
    """
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(str(path))
        recordings = reader.recordings()
        for store in [*recordings, *reader.blueprints()]:
            indexed = sum(1 for _ in reader.store(store=store).stream())
            streamed = sum(1 for _ in reader.stream(store=store))
            if streamed != indexed:
                return (
                    f"cannot be read whole: its stream breaks after {streamed} of the "
                    f"{indexed} chunks of a {store.kind} (damaged bytes in the middle?)"
                )
    if not recordings:
        return "holds no recording (a blueprint only?)"
    return None


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """File descriptor 2 on /dev/null: rerun's Rust log lines do not reach the user."""
    import os
    import sys

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
