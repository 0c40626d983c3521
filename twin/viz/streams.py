"""Rerun recordings (.rrd) of twin runs, written headlessly (no viewer, no display).

Visualization only receives data: every ``log_*`` function takes arrays and writes one
stream with ``send_columns`` on the single timeline ``sim_time`` (the 2.9 kHz samples), and
returns what it wrote (the plotted values, or the phase portrait's frame) so that the
layout (``twin.viz.recording``) can fit its axes to the data.  Entity layout, per run ``C``
of the recording (a controller; the payload scenario adds ``C_nominal``)::

    /C/joints/{q, q_ref, q_meas, z, z_ref, z_meas}  angles: true, reference, encoder [deg]
    /C/rates/{qd, qd_meas, zd, zd_meas}  rates: true, filtered, tachometer [deg/s]
    /C/error                     elbow tracking error q - q_d [deg]
    /C/torque/{command, applied} shoulder torque [N m]
    /C/sliding/{s, phi_plus, phi_minus}  sliding variable and the layer +-Phi [rad/s]
    /C/brake/{engaged, slipping, torque}  brake state and slip (0/1), its torque [N m]
    /C/sil/{latency, missed}     ``twin serve``: each sample's round trip [us], missed (0/1)
    /C/phase/{trajectory, path, target, layer, axes, labels}   phase portrait (2D)
    /C/arm/...                   the arm in 3D: links, brake mass, payload, end-effector trail
    /C/events                    brake engage/release/slip/hold, stop hits, saturation, faults

``q_ref`` only with an elbow reference, ``z_ref`` only when the controller logs one (the
position task), ``sliding/*`` only when the controller logs ``s``, ``sil/*`` only for a
controller across the wire (``twin.sil.remote``).  Every angle in an event
text is in degrees (the events of the run itself keep the engine's radians).

Colours: each series kind has its slot in a :class:`Palette` (``main``: true values,
applied torque, s; ``second``: measurements, command, slip; references black, the layer
gray).  One run uses blue and orange; a comparison gives each controller a colour family
(smc red/orange, ctc blue/cyan, pd green/olive, none and pulse purple/pink), its nominal
run (payload) the same family lighter and thinner.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import rerun as rr

from twin.plant.params import ArmParams
from twin.rig.faults import FAULTS, parse_fault
from twin.sim.log import Event
from twin.viz.colors import BLACK, BLUE, FAMILIES, GRAY, ORANGE, SPARE_FAMILIES, Hue

TIMELINE = "sim_time"
DEG = 180.0 / math.pi


@dataclasses.dataclass(frozen=True)
class Palette:
    """The colours of one run's series.

    Attributes:
        main: True values, applied torque, s, brake torque, the trajectory.
        second: Measurements, the commanded torque, the brake's slip.
        width: Line width of the main series [UI points]; the others are thinner.
        label: The run's name in a comparison ("smc", "smc nominal"); "" for a lone run.
    """

    main: Hue
    second: Hue
    width: float = 2.0
    label: str = ""

    def hue(self, slot: str) -> Hue:
        """The colour of a series slot: ``main``, ``second``, ``ref`` (black), ``band`` (gray)."""
        return {"main": self.main, "second": self.second, "ref": BLACK, "band": GRAY}[slot]


def _light(hue: Hue) -> Hue:
    """The hue halfway to white, named "light ..."."""
    return Hue(f"light {hue.name}", tuple(int(c + 0.5 * (255 - c)) for c in hue.rgb))  # type: ignore[arg-type]


def palettes(names: Sequence[str]) -> dict[str, Palette]:
    """A palette per run: blue/orange for one run, a colour family per controller otherwise.

    A run named ``C_nominal`` (the payload scenario's nominal design) takes ``C``'s family,
    lighter and thinner.  Controllers without a family of their own take the next unused one.
    """
    if len(names) == 1:
        return {names[0]: Palette(BLUE, ORANGE)}
    bases = [n.removesuffix("_nominal") for n in names]
    families = {b: FAMILIES[b] for b in bases if b in FAMILIES}
    spare = [f for f in SPARE_FAMILIES if f not in families.values()]
    for b in bases:
        if b not in families:
            families[b] = spare.pop(0) if spare else (GRAY, BLACK)
    out = {}
    for name, base in zip(names, bases, strict=True):
        main, second = families[base]
        if name != base:
            out[name] = Palette(_light(main), _light(second), 1.2, f"{base} nominal")
        else:
            out[name] = Palette(main, second, 2.0, name)
    return out


class Series(NamedTuple):
    """How a scalar stream is drawn: its name, its palette slot, its relative width."""

    label: str
    slot: str
    width: float = 1.0


#: Every scalar stream of a run (entity below ``/C``): name (for hover and titles), slot.
SERIES: dict[str, Series] = {
    "joints/q": Series("q true", "main"),
    "joints/q_ref": Series("q_d", "ref", 0.6),
    "joints/q_meas": Series("q encoder", "second", 0.6),
    "joints/z": Series("z true", "main"),
    "joints/z_ref": Series("z_d", "ref", 0.6),
    "joints/z_meas": Series("z encoder", "second", 0.6),
    "rates/qd": Series("q' true", "main"),
    "rates/qd_meas": Series("q' filtered", "second", 0.6),
    "rates/zd": Series("z' true", "main"),
    "rates/zd_meas": Series("z' tachometer", "second", 0.6),
    "error": Series("q - q_d", "main"),
    "torque/command": Series("u command", "second", 0.6),
    "torque/applied": Series("u applied", "main"),
    "sliding/s": Series("s", "main"),
    "sliding/phi_plus": Series("+Phi", "band", 0.6),
    "sliding/phi_minus": Series("-Phi", "band", 0.6),
    "brake/engaged": Series("engaged", "main"),
    "brake/slipping": Series("slipping", "second", 0.8),
    "brake/torque": Series("brake torque", "main"),
    "sil/latency": Series("round trip", "main"),
    "sil/missed": Series("missed", "second", 0.8),
}


def time_columns(t: np.ndarray) -> list[rr.TimeColumn]:
    """The timeline column of sample times ``t`` [s], (N,), for ``send_columns``."""
    return [rr.TimeColumn(TIMELINE, duration=t)]


def _series(
    rec: rr.RecordingStream,
    prefix: str,
    key: str,
    t: np.ndarray,
    values: np.ndarray,
    palette: Palette,
    out: dict[str, np.ndarray],
) -> None:
    """One scalar stream ``/prefix/key`` (styled by :data:`SERIES`), noted in ``out``."""
    style = SERIES[key]
    name = f"{palette.label} {style.label}" if palette.label else style.label
    width = palette.width * style.width
    path = f"{prefix}/{key}"
    rec.log(
        path,
        rr.SeriesLines(names=name, colors=[palette.hue(style.slot).rgb], widths=width),
        static=True,
    )
    rec.send_columns(path, indexes=time_columns(t), columns=rr.Scalars.columns(scalars=values))
    out[key] = values


def zquat(angle: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by ``angle`` [rad] about the vertical axis."""
    half = 0.5 * np.asarray(angle)
    zeros = np.zeros_like(half)
    return np.column_stack([zeros, zeros, np.sin(half), np.cos(half)])


def _finite_channel(log: Any, name: str) -> bool:
    """Whether the log has channel ``name`` with finite values (NaN: the run had none)."""
    return name in log.arrays and log.length > 0 and bool(np.isfinite(log.arrays[name]).all())


def _has_reference(log: Any) -> bool:
    """Whether the run had an elbow reference (the engine logs NaN when it had none)."""
    return _finite_channel(log, "q_ref")


def log_joint_motion(
    rec: rr.RecordingStream, prefix: str, log: Any, palette: Palette
) -> dict[str, np.ndarray]:
    """q, q_d, z, z_d and their rates, true and measured [deg, deg/s]; returns them by key."""
    out: dict[str, np.ndarray] = {}
    channels = {
        "joints/q": "q",
        "joints/q_ref": "q_ref",
        "joints/q_meas": "q_meas",
        "joints/z": "z",
        "joints/z_ref": "z_ref",
        "joints/z_meas": "z_meas",
        "rates/qd": "qd",
        "rates/qd_meas": "qd_meas",
        "rates/zd": "zd",
        "rates/zd_meas": "zd_meas",
    }
    for key, channel in channels.items():
        if channel.endswith("_ref") and not _finite_channel(log, channel):
            continue  # no reference for this joint
        _series(rec, prefix, key, log.t, log.arrays[channel] * DEG, palette, out)
    return out


def log_error(
    rec: rr.RecordingStream, prefix: str, log: Any, palette: Palette
) -> dict[str, np.ndarray]:
    """Elbow tracking error q - q_d [deg] (nothing without a reference)."""
    out: dict[str, np.ndarray] = {}
    if _has_reference(log):
        _series(rec, prefix, "error", log.t, (log.q - log.q_ref) * DEG, palette, out)
    return out


def log_torque(
    rec: rr.RecordingStream, prefix: str, log: Any, palette: Palette
) -> dict[str, np.ndarray]:
    """Commanded and applied (post-D/A) shoulder torque [N m]."""
    out: dict[str, np.ndarray] = {}
    _series(rec, prefix, "torque/command", log.t, log.u_cmd, palette, out)
    _series(rec, prefix, "torque/applied", log.t, log.u_applied, palette, out)
    return out


def log_sliding(
    rec: rr.RecordingStream, prefix: str, log: Any, phi: float, palette: Palette
) -> dict[str, np.ndarray]:
    """The sliding variable s = e' + lambda e [rad/s] with the +-Phi band (when logged)."""
    out: dict[str, np.ndarray] = {}
    if "s" not in log.arrays:
        return out
    _series(rec, prefix, "sliding/s", log.t, log.s, palette, out)
    band = log.phi if "phi" in log.arrays else np.full(log.length, phi)  # the run's own Phi
    _series(rec, prefix, "sliding/phi_plus", log.t, band, palette, out)
    _series(rec, prefix, "sliding/phi_minus", log.t, -band, palette, out)
    return out


def log_sil(rec: rr.RecordingStream, prefix: str, log: Any, palette: Palette) -> dict:
    """A remote controller's round trip per sample [us] and its missed samples (0/1)."""
    out: dict[str, np.ndarray] = {}
    if "sil_latency_us" not in log.arrays:
        return out
    _series(rec, prefix, "sil/latency", log.t, log.sil_latency_us, palette, out)
    _series(rec, prefix, "sil/missed", log.t, log.sil_missed, palette, out)
    return out


def log_brake(
    rec: rr.RecordingStream, prefix: str, log: Any, palette: Palette
) -> dict[str, np.ndarray]:
    """Brake engaged (0/1), slipping (0/1, when logged) and its torque [N m]."""
    out: dict[str, np.ndarray] = {}
    _series(rec, prefix, "brake/engaged", log.t, log.brake.astype(float), palette, out)
    if "brake_slip" in log.arrays:
        _series(rec, prefix, "brake/slipping", log.t, log.brake_slip.astype(float), palette, out)
    _series(rec, prefix, "brake/torque", log.t, log.brake_torque, palette, out)
    return out


@dataclasses.dataclass(frozen=True)
class PhaseFrame:
    """What a phase portrait shows, for its view (display coordinates: y points down).

    Attributes:
        x_range: Horizontal bounds [rad], fitted to the trajectory and the target.
        y_range: Vertical bounds [rad] (of -q'/lambda or -e'/lambda).
        plane: ``(q, q'/lambda)`` for a fixed target, ``(e, e'/lambda)`` for a moving one.
        in_layer: The whole frame lies inside the boundary layer |s| < Phi (no line shows).
    """

    x_range: tuple[float, float]
    y_range: tuple[float, float]
    plane: str
    in_layer: bool


def _frame(x: np.ndarray, y: np.ndarray, target: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lo, hi) of x and of the display's -y, around the trajectory and the target."""
    xs = np.array([np.min(x), np.max(x), target])
    ys = np.array([np.min(-y), np.max(-y), 0.0])
    size = max(float(np.ptp(xs)), float(np.ptp(ys)), 1e-6)  # a run at rest: a small frame
    lo = np.array([xs.min(), ys.min()]) - 0.08 * size
    hi = np.array([xs.max(), ys.max()]) + 0.08 * size
    return lo, hi


def _clip_line(offset: float, target: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """The part of the display line Y = (x - target) - offset inside the box, or None."""
    x0 = max(lo[0], lo[1] + target + offset)
    x1 = min(hi[0], hi[1] + target + offset)
    if x1 <= x0:
        return None
    xs = np.array([x0, x1])
    return np.column_stack([xs, xs - target - offset])


def log_phase_portrait(
    rec: rr.RecordingStream, prefix: str, log: Any, lam: float, phi: float, palette: Palette
) -> PhaseFrame | None:
    """Fig. 10: the trajectory in the (q, q') plane, the target, and the lines s = +-Phi.

    With a constant reference (the step) the plane is (q, q'); with a moving one it is the
    error plane (e, e'), whose target is the origin.  A 2D view has one scale for both axes,
    so the vertical axis is q' / lambda [rad] (the lines s = +-Phi then have slope -1 and sit
    +-Phi/lambda from the target) and it points up.  Units on both axes: rad.  The frame
    returned fits the trajectory; the layer's lines are drawn where they cross it.
    """
    if not _has_reference(log):
        return None
    fixed = bool(np.ptp(log.q_ref) == 0.0)
    if fixed:
        x, y, target = log.q, log.qd / lam, float(log.q_ref[0])
    else:
        x, y, target = log.q - log.q_ref, (log.qd - log.qd_ref) / lam, 0.0
    pts = np.column_stack([x, -y])  # 2D views have y down: flip so q' grows upwards
    lo, hi = _frame(x, y, target)
    base = f"{prefix}/phase"
    rec.send_columns(
        f"{base}/trajectory",
        indexes=time_columns(log.t),
        columns=rr.Points2D.columns(positions=pts),
    )
    rec.log(
        f"{base}/trajectory",
        rr.Points2D.from_fields(radii=-1.5, colors=[palette.main.rgb]),
        static=True,
    )
    path = pts[:: max(1, len(pts) // 4000)]
    rec.log(
        f"{base}/path",
        rr.LineStrips2D([path], colors=[_light(palette.main).rgb], radii=-0.75),
        static=True,
    )
    rec.log(
        f"{base}/target",
        rr.Points2D([[target, 0.0]], radii=-4.0, colors=[BLACK.rgb]),
        static=True,
    )
    _phase_guides(rec, base, path, target, lam, phi, lo, hi, fixed)
    corners = [(cx, cy) for cx in (lo[0], hi[0]) for cy in (lo[1], hi[1])]
    in_layer = all(abs(lam * ((cx - target) - cy)) < phi for cx, cy in corners)  # s(x, Y)
    return PhaseFrame(
        (float(lo[0]), float(hi[0])),
        (float(lo[1]), float(hi[1])),
        "(q, q'/lambda)" if fixed else "(e, e'/lambda)",
        in_layer,
    )


def _free_spot(candidates: np.ndarray, path: np.ndarray, width: float) -> np.ndarray:
    """The candidate (display coordinates, (k, 2)) farthest from the path ((n, 2)).

    A label is a wide box: horizontal distances count a third (``width`` scales x to y).
    """
    dx = (candidates[:, None, 0] - path[None, :, 0]) / (3.0 * width)
    dy = candidates[:, None, 1] - path[None, :, 1]
    return candidates[int(np.argmax(np.min(dx * dx + dy * dy, axis=1)))]


def _phase_guides(
    rec: rr.RecordingStream,
    base: str,
    path: np.ndarray,
    target: float,
    lam: float,
    phi: float,
    lo: np.ndarray,
    hi: np.ndarray,
    fixed: bool,
) -> None:
    """The layer's lines s = +-Phi inside the frame, the axes through the target, labels.

    Labels sit where the trajectory (``path``, display coordinates) is farthest: each line's
    name along it, the axes' names and ranges on a 3 x 3 grid of spots in the frame.
    """
    span = hi - lo
    aspect = float(span[0] / span[1])
    lines, names, spots = [], [], []
    for sign, name in ((1.0, "s = +Phi"), (-1.0, "s = -Phi")):
        seg = _clip_line(sign * phi / lam, target, lo, hi)
        if seg is not None:
            lines.append(seg)
            names.append(name)
            along = seg[0] + np.linspace(0.1, 0.9, 9)[:, None] * (seg[1] - seg[0])
            spots.append(_free_spot(along, path, aspect))
    rec.log(f"{base}/layer", rr.LineStrips2D(lines, colors=[GRAY.rgb], radii=-1.0), static=True)
    axes = [[[lo[0], 0.0], [hi[0], 0.0]], [[target, lo[1]], [target, hi[1]]]]
    rec.log(
        f"{base}/axes",
        rr.LineStrips2D(axes, colors=[(190, 190, 190)], radii=-0.5),
        static=True,
    )
    x_name, y_name = ("q", "q'/lambda") if fixed else ("e", "e'/lambda")
    grid = np.array(
        [
            [lo[0] + fx * span[0], lo[1] + fy * span[1]]
            for fx in (0.2, 0.5, 0.8)
            for fy in (0.06, 0.5, 0.9)
        ]
    )
    spots.append(_free_spot(grid, np.vstack([path, [[target, 0.0]], *spots]), aspect))
    text = (
        f"{x_name} {lo[0]:.3g} .. {hi[0]:.3g} rad (right)\n"
        f"{y_name} {-hi[1]:.3g} .. {-lo[1]:.3g} rad (up)"
    )
    rec.log(
        f"{base}/labels",
        rr.Points2D(spots, radii=0.0, colors=[(90, 90, 90)], labels=[*names, text]),
        static=True,
    )


def log_arm(
    rec: rr.RecordingStream,
    prefix: str,
    log: Any,
    params: ArmParams,
    payload_mass: float,
    palette: Palette,
) -> np.ndarray:
    """The arm animated in 3D: link 1 turns by z, link 2 by q; brake mass, payload, trail.

    Returns:
        The box the arm swept in the horizontal plane [m], ``[[x_lo, y_lo], [x_hi, y_hi]]``
        (shoulder, elbow and tip over the run), for the 3D view's camera.
    """
    base = f"{prefix}/arm"
    rec.log(
        base,
        rr.Points3D([[0, 0, 0]], radii=0.03, colors=[(60, 60, 60)], labels=["shoulder"]),
        static=True,
    )
    rec.send_columns(
        f"{base}/link1",
        indexes=time_columns(log.t),
        columns=rr.Transform3D.columns(quaternion=zquat(log.z)),
    )
    rec.log(
        f"{base}/link1/geom",
        rr.LineStrips3D([[[0, 0, 0], [params.l1, 0, 0]]], radii=0.015, colors=[palette.main.rgb]),
        static=True,
    )
    rec.log(
        f"{base}/link1/brake",
        rr.Points3D([[params.l1, 0, 0]], radii=0.035, colors=[(70, 70, 70)], labels=["brake m3"]),
        static=True,
    )
    rec.send_columns(
        f"{base}/link1/link2",
        indexes=time_columns(log.t),
        columns=rr.Transform3D.columns(
            translation=np.tile([params.l1, 0.0, 0.0], (log.length, 1)), quaternion=zquat(log.q)
        ),
    )
    rec.log(
        f"{base}/link1/link2/geom",
        rr.LineStrips3D([[[0, 0, 0], [params.l2, 0, 0]]], radii=0.012, colors=[palette.second.rgb]),
        static=True,
    )
    radius = 0.02 + 0.02 * min(payload_mass, 2.0)
    rec.log(
        f"{base}/link1/link2/payload",
        rr.Points3D(
            [[params.l2, 0, 0]],
            radii=radius,
            colors=[(230, 180, 30)],
            labels=[f"payload {payload_mass:.2f} kg"],
        ),
        static=True,
    )
    tip = np.column_stack(
        [
            params.l1 * np.cos(log.z) + params.l2 * np.cos(log.z + log.q),
            params.l1 * np.sin(log.z) + params.l2 * np.sin(log.z + log.q),
            np.zeros(log.length),
        ]
    )
    rec.send_columns(
        f"{base}/trail", indexes=time_columns(log.t), columns=rr.Points3D.columns(positions=tip)
    )
    rec.log(
        f"{base}/trail",
        rr.Points3D.from_fields(radii=0.006, colors=[_light(palette.main).rgb]),
        static=True,
    )
    elbow = params.l1 * np.column_stack([np.cos(log.z), np.sin(log.z)])
    swept = np.vstack([[0.0, 0.0], elbow, tip[:, :2]])
    return np.array([swept.min(axis=0), swept.max(axis=0)])


_NUMBER = r"(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)"
#: Angles and rates in the engine's event texts: ``X rad/s``, ``X rad`` and the unit-less
#: rates of the tachometer (``shoulder rate X``) and of the brake (``re-lock rate X``).
_RATE = re.compile(rf"{_NUMBER} rad/s\b|(?<=shoulder rate ){_NUMBER}|(?<=re-lock rate ){_NUMBER}")
_ANGLE = re.compile(rf"{_NUMBER} rad\b(?!/)")


def _in_degrees(detail: str) -> str:
    """``detail`` with every angle [rad] and rate [rad/s] written in deg and deg/s."""

    def rate(m: re.Match[str]) -> str:
        value = next(g for g in m.groups() if g is not None)
        return f"{float(value) * DEG:.3f} deg/s"

    detail = _RATE.sub(rate, detail)
    return _ANGLE.sub(lambda m: f"{float(m.group(1)) * DEG:.4f} deg", detail)


def event_text(prefix: str, event: Event) -> str:
    """The text-log line of an event: ``prefix: kind detail``, angles in degrees.

    A fault's detail is its specification (``tach_bias=0.05@1+0.5``); a value in rad/s gets
    its degrees beside it.
    """
    detail = event.detail
    if event.kind in ("fault_start", "fault_end"):
        try:
            fault = parse_fault(detail)
        except ValueError:
            fault = None
        if fault is not None and FAULTS[fault.name].unit == "rad/s":
            detail = f"{detail} ({fault.amount * DEG:.3f} deg/s)"
    else:
        detail = _in_degrees(detail)
    return f"{prefix}: {event.kind} {detail}".rstrip()


def log_events(rec: rr.RecordingStream, prefix: str, events: Sequence[Event]) -> None:
    """Events as a text log on the timeline (brake, stop hits, saturation, faults)."""
    if not events:
        return
    t = np.array([e.t for e in events])
    text = [event_text(prefix, e) for e in events]
    level = [
        "WARN"
        if e.kind in ("stop_hit", "brake_slip", "dac_saturation", "tach_saturation", "fault_start")
        else "INFO"
        for e in events
    ]
    rec.send_columns(
        f"{prefix}/events",
        indexes=time_columns(t),
        columns=rr.TextLog.columns(text=text, level=level),
    )
