"""Rerun recordings read back with rerun.chunk.RrdReader: entities, rows, blueprint."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from rerun.chunk import RrdReader

from twin.cli.output import write_rrd
from twin.scenarios.runs import run_scenario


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
