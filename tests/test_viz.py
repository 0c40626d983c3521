"""Rerun recordings read back with rerun.chunk.RrdReader: entities, rows, blueprint."""

from __future__ import annotations

import colorsys
import math
import os
import re
import subprocess
import sys
import uuid

import numpy as np
import pytest
from rerun.chunk import RrdReader

from twin.cli.output import write_rrd
from twin.plant.arm import load_arm
from twin.scenarios.runs import run_scenario
from twin.sim.log import Event
from twin.viz.streams import event_text, palettes


@pytest.fixture(scope="module")
def tracking_rrd(tmp_path_factory):
    runs = run_scenario("tracking", duration=0.5)
    path = tmp_path_factory.mktemp("rrd") / "tracking.rrd"
    write_rrd(path, runs)
    return path, runs


def rows_by_entity(path):
    rows: dict[str, int] = {}
    static: set[str] = set()
    for chunk in RrdReader(path).store().stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            assert chunk.timeline_names == ["sim_time"], chunk.entity_path  # one timeline
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows, static


def test_time_series_have_one_row_per_sample(tracking_rrd):
    path, runs = tracking_rrd
    rows, _ = rows_by_entity(path)
    n = runs.runs["smc"].result.log.length
    assert n == 1450
    series = [
        "joints/q",
        "joints/q_ref",
        "joints/q_meas",
        "joints/z",
        "joints/z_meas",
        "rates/qd",
        "rates/qd_meas",
        "rates/zd",
        "rates/zd_meas",
        "error",
        "torque/command",
        "torque/applied",
        "brake/engaged",
        "brake/torque",
        "phase/trajectory",
        "arm/link1",
        "arm/link1/link2",
        "arm/trail",
    ]
    for c in ("smc", "ctc"):  # a comparison puts both controllers in one recording
        for s in series:
            assert rows.get(f"/{c}/{s}") == n, (c, s)
        for s in ("sliding/s", "sliding/phi_plus", "sliding/phi_minus"):
            assert rows.get(f"/{c}/{s}") == n  # both laws define s = e' + lambda e


def test_static_scene_and_events(tracking_rrd):
    path, runs = tracking_rrd
    rows, static = rows_by_entity(path)
    for e in (
        "/smc/arm/link1/geom",
        "/smc/arm/link1/brake",
        "/smc/arm/link1/link2/payload",
        "/smc/phase/target",
        "/smc/phase/layer",
    ):
        assert e in static, e
    n_events = len(runs.runs["smc"].result.events)
    assert rows.get("/smc/events", 0) == n_events


def test_blueprint_is_present(tracking_rrd):
    path, _ = tracking_rrd
    reader = RrdReader(path)
    assert len(reader.blueprints()) == 1
    entities = {c.entity_path for c in reader.store(store=reader.blueprints()[0]).stream()}
    assert any("view" in e for e in entities) and any("container" in e for e in entities)


def test_cli_writes_rrd_without_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "step.rrd"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.cli.main",
            "run",
            "step",
            "--duration",
            "0.3",
            "--rrd",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    rows, _ = rows_by_entity(out)
    assert rows["/smc/joints/q"] == 870


def test_recording_ids_are_unique_per_run_and_deterministic(tmp_path):
    """Two step.rrd from different seeds never merge in the viewer; the same run repeats."""

    def rid(seed, name):
        path = tmp_path / name
        write_rrd(path, run_scenario("step", duration=0.2, seed=seed))
        (entry,) = [e for e in RrdReader(path).recordings() if e.kind == "recording"]
        return entry.recording_id

    a, b, again = rid(0, "a.rrd"), rid(1, "b.rrd"), rid(0, "c.rrd")
    assert a != b
    assert a == again


def test_brake_catch_recording_shows_the_slip(tmp_path):
    runs = run_scenario("brake-catch")
    path = tmp_path / "catch.rrd"
    write_rrd(path, runs)
    rows, _ = rows_by_entity(path)
    n = runs.runs["none"].result.log.length
    for s in ("brake/engaged", "brake/slipping", "brake/torque"):
        assert rows.get(f"/none/{s}") == n, s
    assert rows.get("/none/events") == len(runs.runs["none"].result.events)  # engage, slip, hold


# --- The layout and the styling, read back from the files --------------------------------

KINDS = {1: "tabs", 2: "horizontal", 3: "vertical", 4: "grid"}


def _last(values):
    """The last row of a blueprint column (a list: one element for a mono component)."""
    return values[-1]


def blueprint_rows(path):
    """The recording's default blueprint: per entity, each component's last row."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    rows: dict[str, dict] = {}
    for chunk in reader.store(store=store).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                rows.setdefault(chunk.entity_path, {})[name.split(":")[1]] = _last(
                    batch.column(name).to_pylist()
                )
    return rows


def root_container(rows):
    """The entity of the blueprint's root container (the viewport's)."""
    return f"/container/{uuid.UUID(bytes=bytes(rows['/viewport']['root_container'][0]))}"


def layout(path):
    """The default blueprint of a recording as a tree of dicts (containers and views)."""
    rows = blueprint_rows(path)

    def one(entity, component):
        value = rows.get(entity, {}).get(component)
        return None if value is None else value[0]

    def node(entity):
        r = rows[entity]
        if entity.startswith("/container/"):
            return {
                "kind": KINDS[r["container_kind"][0]],
                "name": one(entity, "display_name"),
                "children": [node("/" + c) for c in r["contents"]],
            }
        return {
            "class": r["class_identifier"][0],
            "name": r["display_name"][0],
            "origin": r["space_origin"][0],
            "contents": rows.get(f"{entity}/ViewContents", {}).get("query"),
            "range": one(f"{entity}/ScalarAxis", "range"),
            "legend": one(f"{entity}/PlotLegend", "visible"),
            "bounds": one(f"{entity}/VisualBounds2D", "range"),
        }

    return node(root_container(rows))


def views(tree, cls=None):
    """Every view below ``tree`` (of class ``cls``: TimeSeries, 2D, 3D, TextLog)."""
    if "class" in tree:
        return [tree] if cls in (None, tree["class"]) else []
    return [v for child in tree["children"] for v in views(child, cls)]


def recorded(path):
    """Per entity: its static components and its time-indexed rows (component -> list)."""
    static: dict[str, dict] = {}
    data: dict[str, dict] = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        target = static if chunk.is_static else data
        for name in batch.schema.names:
            if ":" in name:
                column = target.setdefault(chunk.entity_path, {}).setdefault(name, [])
                column.extend(batch.column(name).to_pylist())
    return static, data


def rgb(packed):
    """(r, g, b) of a packed 0xRRGGBBAA colour."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def test_first_tab_has_three_tall_plots_beside_the_arms(tracking_rrd):
    path, _ = tracking_rrd
    tree = layout(path)
    assert tree["kind"] == "tabs"
    names = [t["name"] for t in tree["children"]]
    assert names == ["tracking", "sensors", "sliding mode", "brake & events"]
    first = tree["children"][0]
    plots = views(first, "TimeSeries")
    assert len(plots) == 3  # q vs q_d, error, torque: each about a third of the height
    assert [p["name"].split(":")[0] for p in plots] == [
        "elbow angle q [deg]",
        "tracking error q - q_d [deg]",
        "shoulder torque, applied [N m]",
    ]
    # the reference both controllers share is drawn once
    assert plots[0]["contents"] == ["/smc/joints/q", "/ctc/joints/q", "/smc/joints/q_ref"]
    assert [v["origin"] for v in views(first, "3D")] == ["/smc/arm", "/ctc/arm"]
    assert len(views(first, "TextLog")) == 1
    every = views(tree, "TimeSeries")
    assert len(every) == 11  # 3 + sensors 5 + s + brake 2
    assert all(v["legend"] is False for v in every)  # no legend over the data
    # ... the title names the lines by colour instead
    assert plots[1]["name"].endswith(": smc (red), ctc (blue)")


def test_y_ranges_fit_the_data_they_show(tracking_rrd):
    path, _ = tracking_rrd
    _, data = recorded(path)
    for view in views(layout(path), "TimeSeries"):
        values = np.concatenate([np.ravel(data[e]["Scalars:scalars"]) for e in view["contents"]])
        lo, hi = view["range"]
        assert lo <= values.min() and values.max() <= hi, view["name"]
        if view["name"].startswith("brake state"):
            assert (lo, hi) == (-0.1, 1.1)  # 0/1 signals: a fixed frame
        elif np.ptp(values) > 0:
            # 6 % margins each side: the data fill 1 / 1.12 of the range
            assert np.ptp(values) / (hi - lo) == pytest.approx(1 / 1.12), view["name"]
        else:
            assert (lo, hi) == (values[0] - 1.0, values[0] + 1.0)  # flat (no brake torque)


def _hue(colour):
    return colorsys.rgb_to_hsv(*(c / 255 for c in colour))[0] * 360


def _series_colours(path):
    static, _ = recorded(path)
    for view in views(layout(path), "TimeSeries"):
        yield view, [rgb(static[e]["SeriesLines:colors"][0][0]) for e in view["contents"]]


def test_series_in_a_view_have_distinct_colours(tracking_rrd, tmp_path):
    single = tmp_path / "step.rrd"
    write_rrd(single, run_scenario("step", duration=0.3))
    for path in (single, tracking_rrd[0]):
        for view, colours in _series_colours(path):
            lines = [c for c in colours if c != (127, 127, 127)]  # +-Phi share the gray
            assert len(set(lines)) == len(lines), view["name"]
    # a lone run: true vs measured are different hues, not shades of one colour
    for view, colours in _series_colours(single):
        if view["name"].startswith(("elbow q [deg]", "shoulder z [deg]")):
            true, measured = colours
            gap = abs(_hue(true) - _hue(measured))
            assert min(gap, 360 - gap) > 90, view["name"]


def test_comparison_colour_families():
    pal = palettes(["smc", "smc_nominal", "ctc", "ctc_nominal"])
    assert pal["smc"].main.name == "red" and pal["ctc"].main.name == "blue"
    assert pal["smc_nominal"].main.name == "light red"
    assert pal["smc_nominal"].width < pal["smc"].width
    mains = {p.main.rgb for p in pal.values()}
    seconds = {p.second.rgb for p in pal.values()}
    assert len(mains) == 4 and len(seconds) == 4 and not mains & seconds
    lone = palettes(["smc"])["smc"]
    assert (lone.main.name, lone.second.name, lone.label) == ("blue", "orange", "")
    # unknown controllers get a family nobody else uses
    assert palettes(["smc", "mine"])["mine"].main not in (pal["smc"].main, pal["ctc"].main)


def test_event_texts_are_in_degrees(tmp_path):
    runs = run_scenario("brake-catch")
    path = tmp_path / "catch.rrd"
    write_rrd(path, runs)
    _, data = recorded(path)
    texts = [t[0] for t in data["/none/events"]["TextLog:text"]]
    events = runs.runs["none"].result.events
    assert len(texts) == len(events) == 3
    for text in texts:
        assert not re.search(r"\brad\b", text), text
    engage = events[0].detail.split()[-2]  # "elbow at X rad"
    assert f"elbow at {float(engage) * 180 / math.pi:.4f} deg" in texts[0]
    assert "deg/s (re-lock rate" in texts[1] and texts[1].endswith("deg/s)")


def test_event_text_converts_every_angle():
    stop = Event(1.0, "stop_hit", "upper stop at 1.00 rad/s, penetration 0.500 deg, out at 1.2 s")
    assert event_text("smc", stop) == (
        "smc: stop_hit upper stop at 57.296 deg/s, penetration 0.500 deg, out at 1.2 s"
    )
    tach = Event(1.0, "tach_saturation", "shoulder rate -1.110")
    assert event_text("smc", tach) == "smc: tach_saturation shoulder rate -63.598 deg/s"
    bias = Event(1.0, "fault_start", "tach_bias=0.05@1+0.5")
    assert event_text("smc", bias) == "smc: fault_start tach_bias=0.05@1+0.5 (2.865 deg/s)"
    glitch = Event(1.0, "fault_start", "encoder_glitch:elbow=2@1")  # counts: unchanged
    assert event_text("smc", glitch) == "smc: fault_start encoder_glitch:elbow=2@1"


def test_phase_portrait_is_framed_to_its_trajectory(tracking_rrd):
    path, _ = tracking_rrd
    static, data = recorded(path)
    for view in views(layout(path), "2D"):
        run = view["origin"].split("/")[1]
        pts = np.array([p[0] for p in data[f"/{run}/phase/trajectory"]["Points2D:positions"]])
        (x0, x1), (y0, y1) = view["bounds"]["x_range"], view["bounds"]["y_range"]
        assert x0 <= pts[:, 0].min() and pts[:, 0].max() <= x1
        assert y0 <= pts[:, 1].min() and pts[:, 1].max() <= y1
        # the trajectory fills the frame (8 % margins), it is no squiggle in a corner
        fill = max(np.ptp(pts[:, 0]) / (x1 - x0), np.ptp(pts[:, 1]) / (y1 - y0))
        assert fill >= 0.8, view["name"]
        # the target carries no label; the labels keep off it
        target = np.array(static[f"/{run}/phase/target"]["Points2D:positions"][0][0])
        assert "Points2D:labels" not in static[f"/{run}/phase/target"]
        spots = np.array(static[f"/{run}/phase/labels"]["Points2D:positions"][0])
        size = max(x1 - x0, y1 - y0)
        assert np.min(np.hypot(*(spots - target).T)) > 0.1 * size


def test_position_first_tab_shows_the_shoulder_reference(tmp_path):
    path = tmp_path / "position.rrd"
    write_rrd(path, run_scenario("position", duration=0.3))
    first = layout(path)["children"][0]
    grid = first["children"][1]
    assert grid["kind"] == "grid" and len(grid["children"]) == 4  # 2 x 2 plots
    z = [v for v in views(grid) if v["name"].startswith("shoulder angle z")]
    assert z[0]["contents"] == ["/smc/joints/z", "/smc/joints/z_ref"]


def test_report_without_matplotlib_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    """A wheel installed without [report]: one line, exit 2, and no simulation first."""
    import mujoco.batch

    from twin.cli.main import main

    def no_simulation(*_args, **_kwargs):
        raise AssertionError("the report simulated before finding matplotlib missing")

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib: ImportError
    monkeypatch.setattr(mujoco.batch, "Batch", no_simulation)
    assert main(["report", "--out", str(tmp_path / "png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "twin report: error: twin report needs matplotlib: "
        "pip install 'matplotlib>=3.8' (the [report] extra)"
    ], err
    assert not (tmp_path / "png").exists()


def _active_tab(path):
    """The name of the tab the recording's default blueprint opens on."""
    rows = blueprint_rows(path)
    (active,) = rows[root_container(rows)]["active_tab"]
    return rows["/" + active]["display_name"][0]


def test_a_recording_opens_on_the_tab_asked_for(tmp_path):
    """``write_rrd(..., tab=NAME)`` (how docs/figures/recording_step_phase.png is made):
    the blueprint's active tab is that one; an unknown name is refused with the tab names
    and writes no file."""
    runs = run_scenario("step", duration=0.2)
    write_rrd(tmp_path / "first.rrd", runs)
    write_rrd(tmp_path / "sliding.rrd", runs, tab="sliding mode")
    assert _active_tab(tmp_path / "first.rrd") == "tracking"
    assert _active_tab(tmp_path / "sliding.rrd") == "sliding mode"
    with pytest.raises(ValueError, match="no tab 'nope' in this recording; its tabs: tracking,"):
        write_rrd(tmp_path / "bad.rrd", runs, tab="nope")
    assert not (tmp_path / "bad.rrd").exists()
    arm = run_scenario("step", duration=0.05, arm=load_arm("planar-3r"))  # an n-link layout
    write_rrd(tmp_path / "arm.rrd", arm, tab="phase portraits")
    assert _active_tab(tmp_path / "arm.rrd") == "phase portraits"
    with pytest.raises(ValueError, match="no tab 'nope' in this recording; its tabs: arm, "):
        write_rrd(tmp_path / "bad-arm.rrd", arm, tab="nope")
    assert not (tmp_path / "bad-arm.rrd").exists()
