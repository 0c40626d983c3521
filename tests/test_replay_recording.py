"""The replay recording (twin.viz.replay_recording) and the replay error (twin.rig.compare)."""

from __future__ import annotations

import math
import uuid

import numpy as np
import pytest
from rerun.chunk import RrdReader

from twin.rig.compare import COMPARED, channel_errors, common_length, pooled_errors
from twin.rig.logs import RigLog
from twin.scenarios.registry import get_scenario
from twin.scenarios.runs import run_scenario
from twin.sim.export import log_from_run
from twin.viz.recording import recording_problem
from twin.viz.replay_recording import (
    ReplayPair,
    held_samples,
    replay_recording_id,
    write_replay_recording,
)

RATE = 2900.0  # the format's sample rate [Hz]
ABSOLUTE = 2  # the type code of an absolute time in rerun's TimeRangeBoundary union


def _exported(scenario: str, duration: float, **values: float) -> RigLog:
    """A twin run as a rig log, as `twin export-log` writes it."""
    controller = get_scenario(scenario).controllers[0]
    done = run_scenario(scenario, [controller], duration=duration, values=values)
    return log_from_run(next(iter(done.runs.values())).result)


def _head(log: RigLog, n: int) -> RigLog:
    """The first n samples of a log (a replay that failed at sample n)."""
    return log.head(n)


@pytest.fixture(scope="module")
def logs():
    """Rig logs (nominal twins) and their 'replays' by perturbed twins (payload 0.3 kg)."""
    return {
        "tracking": (_exported("tracking", 0.5), _exported("tracking", 0.5, payload_mass=0.3)),
        "brake-catch": (
            _exported("brake-catch", 0.4),
            _exported("brake-catch", 0.4, payload_mass=0.3),
        ),
    }


@pytest.fixture(scope="module")
def two_logs(logs, tmp_path_factory):
    """A recording of two logs, the second's name needing escapes, its replay cut short."""
    rig, twin = logs["tracking"]
    rig2, twin2 = logs["brake-catch"]
    pairs = [
        ReplayPair("tracking", rig, twin, note="before calibration"),
        ReplayPair("catch log.v1", rig2, _head(twin2, 500), note="before calibration"),
    ]
    path = tmp_path_factory.mktemp("replay") / "replay.rrd"
    write_replay_recording(path, pairs)
    return path, pairs


def streams(path) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, dict]]:
    """Per entity: (times [ns], scalars) of its rows, and the static components."""
    data: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    static: dict[str, dict] = {}
    for chunk in RrdReader(str(path)).store().stream():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            for name in batch.schema.names:
                if ":" in name:
                    static.setdefault(chunk.entity_path, {})[name] = batch.column(name).to_pylist()
            continue
        assert chunk.timeline_names == ["sim_time"], chunk.entity_path  # one timeline
        times = batch.column("sim_time").cast("int64").to_numpy()
        values = np.array([v[0] for v in batch.column("Scalars:scalars").to_pylist()])
        data.setdefault(chunk.entity_path, []).append((times, values))
    joined = {}
    for entity, parts in data.items():
        times = np.concatenate([p[0] for p in parts])
        order = np.argsort(times, kind="stable")
        joined[entity] = (times[order], np.concatenate([p[1] for p in parts])[order])
    return joined, static


def filled(times_ns: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The stream's value at every sample of ``t`` (latest at or before, as the viewer)."""
    k = (times_ns * 1e-9 - t[0]) * RATE
    index = np.rint(k).astype(int)
    # the timeline holds whole nanoseconds: a sample is within 1e-9 s * RATE of a sample
    assert np.allclose(k, index, atol=1e-5)
    assert index[0] == 0  # every stream starts at the log's first sample
    out = np.full(index[-1] + 1, np.nan)
    out[index] = values
    keep = np.maximum.accumulate(np.where(np.isnan(out), 0, np.arange(len(out))))
    return out[keep]


def test_recording_holds_every_sample_of_every_stream(two_logs):
    path, pairs = two_logs
    assert recording_problem(path) is None
    data, static = streams(path)
    for pair, base in zip(pairs, ["/tracking", "/catch\\ log.v1"], strict=True):
        n = common_length(pair.rig, pair.twin)
        for channel in COMPARED:
            rig = getattr(pair.rig, channel)
            twin = getattr(pair.twin, channel)[:n]
            expected = {"rig": rig, "twin": twin, "residual": twin - rig[:n]}
            for kind, values in expected.items():
                times, got = data[f"{base}/{channel}/{kind}"]
                assert len(got) == len(held_samples(values)) <= len(values)
                # the held samples redraw the whole stream exactly, sample by sample
                np.testing.assert_array_equal(filled(times, got, pair.rig.t), values)
        times, got = data[f"{base}/inputs/dac"]
        np.testing.assert_array_equal(filled(times, got, pair.rig.t), pair.rig.dac)
        times, got = data[f"{base}/inputs/brake"]
        np.testing.assert_array_equal(filled(times, got, pair.rig.t), pair.rig.brake)
        assert f"{base}/summary" in static
    # the brake-catch log engages the brake: its command column has a 0 -> 1 step
    assert pairs[1].rig.brake.any() and not pairs[1].rig.brake[0]


def test_counts_are_held_not_resent(two_logs):
    """Encoders hold each count for many samples: only run ends are stored."""
    path, pairs = two_logs
    data, _ = streams(path)
    rig = pairs[0].rig
    stored = len(data["/tracking/enc_passive/rig"][1])
    assert stored < 0.5 * len(rig.t)  # 0.5 s of tracking: the elbow moves < 1 count/sample


def test_held_samples_keep_run_ends():
    rng = np.random.default_rng(3)
    values = np.cumsum(rng.random(5000) < 0.05).astype(float)  # a slow integer staircase
    kept = held_samples(values)
    assert kept[0] == 0 and kept[-1] == len(values) - 1
    assert len(kept) < 0.15 * len(values)  # 5 % steps: about 2 kept per step
    t = np.arange(len(values)) / RATE
    ns = np.rint(t[kept] * 1e9)
    np.testing.assert_array_equal(filled(ns, values[kept], t), values)
    assert held_samples(np.zeros(2)).tolist() == [0, 1]
    assert held_samples(np.zeros(0)).tolist() == []


def layout(path) -> dict:
    """The blueprint as a tree: containers (kind, name, shares, children) and views."""
    reader = RrdReader(str(path))
    (store,) = reader.blueprints()
    rows: dict[str, dict] = {}
    for chunk in reader.store(store=store).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" not in name:
                continue
            column = batch.column(name)
            value = column.to_pylist()[-1]
            if name == "TimeAxis:view_range":  # (start, end) [ns], with their kinds
                ends = column.values
                value = [
                    {
                        **value[0],
                        "kinds": [
                            int(ends.field(e).type_codes[-1].as_py()) for e in ("start", "end")
                        ],
                    }
                ]
            rows.setdefault(chunk.entity_path, {})[name.split(":")[1]] = value

    def node(entity: str) -> dict:
        r = rows[entity]
        if entity.startswith("/container/"):
            return {
                "kind": r["container_kind"][0],
                "name": (r.get("display_name") or [None])[0],
                "rows": r.get("row_shares"),
                "cols": r.get("col_shares"),
                "children": [node("/" + c) for c in r["contents"]],
            }
        part = rows.get
        return {
            "class": r["class_identifier"][0],
            "name": r["display_name"][0],
            "origin": r["space_origin"][0],
            "contents": part(f"{entity}/ViewContents", {}).get("query"),
            "y": (part(f"{entity}/ScalarAxis", {}).get("range") or [None])[0],
            "x": (part(f"{entity}/TimeAxis", {}).get("view_range") or [None])[0],
            "legend": (part(f"{entity}/PlotLegend", {}).get("visible") or [None])[0],
        }

    root = uuid.UUID(bytes=bytes(rows["/viewport"]["root_container"][0]))
    return node(f"/container/{root}")


def _views(tree: dict) -> list[dict]:
    if "class" in tree:
        return [tree]
    return [v for child in tree["children"] for v in _views(child)]


def test_a_tab_per_log_channels_with_their_residual_under_them(two_logs):
    path, pairs = two_logs
    tree = layout(path)
    assert [t["name"] for t in tree["children"]] == ["tracking", "catch log.v1"]
    data, _ = streams(path)
    for tab, pair in zip(tree["children"], pairs, strict=True):
        left, right = tab["children"]
        assert left["rows"] == [3.0, 2.0] * 3  # residual plots shorter than their channel
        plots = left["children"]
        assert [p["class"] for p in plots] == ["TimeSeries"] * 6
        base = "/" + ("tracking" if pair.name == "tracking" else "catch\\ log.v1")
        for k, channel in enumerate(COMPARED):
            overlay, residual = plots[2 * k], plots[2 * k + 1]
            assert overlay["contents"] == [f"{base}/{channel}/rig", f"{base}/{channel}/twin"]
            assert residual["contents"] == [f"{base}/{channel}/residual"]
            assert overlay["name"].startswith(channel)
            assert "rig (blue), twin (orange" in overlay["name"]
            assert residual["name"].startswith(f"{channel} residual r = twin - rig [counts")
            assert residual["name"].endswith("(purple)")
        kinds = [v["class"] for v in right["children"]]
        assert kinds == ["TextDocument", "TimeSeries", "TimeSeries"]
        assert right["children"][1]["name"].startswith("dac code [1 code = 0.1121 N m")
        assert right["children"][2]["y"] == [-0.1, 1.1]  # the brake's 0/1: a fixed frame
        every = [v for v in _views(tab) if v["class"] == "TimeSeries"]
        for view in every:
            assert view["legend"] is False  # the titles name the colours
            values = np.concatenate([data[e][1] for e in view["contents"]])
            lo, hi = view["y"]
            assert lo <= values.min() and values.max() <= hi, view["name"]
            # one time span for every plot of a log: residuals line up under their channel
            assert view["x"]["kinds"] == [ABSOLUTE, ABSOLUTE]
        assert {(v["x"]["start"], v["x"]["end"]) for v in every} == {
            (round(pair.rig.t[0] * 1e9), round(pair.rig.t[-1] * 1e9))
        }
    overlay = layout(path)["children"][0]["children"][0]["children"][0]
    rig, twin = (data[e][1] for e in overlay["contents"])
    lo, hi = overlay["y"]
    # fitted as the run recordings: rig and twin fill 1 / 1.12 of the range (6 % margins)
    span = max(rig.max(), twin.max()) - min(rig.min(), twin.min())
    assert span / (hi - lo) == pytest.approx(1 / 1.12)
    residual = layout(path)["children"][0]["children"][0]["children"][1]
    values = data[residual["contents"][0]][1]
    # symmetric about 0: +-1.06 max |r|
    assert residual["y"] == pytest.approx(
        [-1.06 * np.abs(values).max(), 1.06 * np.abs(values).max()]
    )


def test_summary_states_the_errors_and_a_cut_replay(two_logs):
    path, pairs = two_logs
    _, static = streams(path)
    full = static["/tracking/summary"]["TextDocument:text"][0][0]
    cut = static["/catch\\ log.v1/summary"]["TextDocument:text"][0][0]
    errors = channel_errors(pairs[0].rig, pairs[0].twin)
    for channel in COMPARED:
        line = next(r for r in full.splitlines() if r.startswith(f"| {channel} |"))
        assert f"| {errors[channel]['nrmse']:.3g} |" in line
        assert f"| {errors[channel]['max_abs']:.0f} counts" in line
    assert "before calibration" in full and "All 2 logs pooled" in full
    assert "ends at" not in full
    t_end = pairs[1].rig.t[499]
    assert f"The twin's replay ends at t = {t_end:.4g} s** (500 of 1160 samples)" in cut
    assert "over 500 samples" in cut
    title = layout(path)["children"][1]["children"][0]["children"][0]["name"]
    assert title.endswith(f"twin (orange, ends at {t_end:.3g} s)")


def test_recording_ids_follow_the_data(logs):
    rig, twin = logs["tracking"]
    a = replay_recording_id("twin replay", [ReplayPair("x", rig, twin)])
    assert a == replay_recording_id("twin replay", [ReplayPair("x", rig, twin)])
    assert a != replay_recording_id("twin replay", [ReplayPair("x", rig, rig)])
    assert a != replay_recording_id("twin replay", [ReplayPair("x", rig, twin, "after")])


def test_bad_pairs_are_refused(logs, tmp_path):
    rig, twin = logs["tracking"]
    with pytest.raises(ValueError, match="no logs"):
        write_replay_recording(tmp_path / "a.rrd", [])
    with pytest.raises(ValueError, match="unique"):
        write_replay_recording(tmp_path / "a.rrd", [ReplayPair("x", rig, twin)] * 2)
    assert not (tmp_path / "a.rrd").exists()


def _synthetic(seconds: float, offset: int = 0, seed: int = 0) -> RigLog:
    """A log of ``seconds`` at 2.9 kHz: swinging encoders, a noisy tachometer."""
    n = round(seconds * RATE)
    t = np.arange(n) / RATE
    rng = np.random.default_rng(seed)
    z = 0.8 * np.sin(2.0 * t)
    tach = np.rint(1.6 * np.cos(2.0 * t) / 0.0005411 + rng.normal(0, 1, n)) + offset
    counts = {
        "dac_shoulder": np.rint(200 * np.sin(3.0 * t)).astype(np.int64),
        "enc_shoulder": np.floor(z / (2 * math.pi / 1000)).astype(np.int64),
        "enc_elbow": np.floor(np.sin(3.1 * t) / (2 * math.pi / 1000)).astype(np.int64),
        "tach_shoulder": tach.astype(np.int64),
        "brake_elbow": t > seconds / 2,
    }
    return RigLog(t=t, counts=counts, sample_rate_hz=RATE)


def test_a_six_second_log_is_small_and_quick(tmp_path):
    rig, twin = _synthetic(6.0), _synthetic(6.0, offset=3, seed=1)
    path = tmp_path / "six.rrd"
    write_replay_recording(path, [ReplayPair("six", rig, twin)])
    assert recording_problem(path) is None
    # the brief's bound: a few MB (measured: 1.3 MB).  Its speed (0.1 s measured on 2
    # shared cores) is not asserted here: a wall-time bound fails by chance on a loaded
    # machine; the size is what keeps the work small (only the ends of constant stretches).
    assert path.stat().st_size < 3e6


def test_channel_errors_of_identical_logs_are_zero(logs):
    rig, _ = logs["tracking"]
    errors = channel_errors(rig, rig)
    assert errors == {c: {"nrmse": 0.0, "max_abs": 0.0} for c in COMPARED}


def test_channel_errors_of_a_known_offset():
    rig = _synthetic(1.0)
    twin = rig.with_counts(tach=rig.tach + 3, enc_active=rig.enc_active - 2)
    errors = channel_errors(rig, twin)
    assert errors["tach"]["max_abs"] == 3.0
    assert errors["tach"]["nrmse"] == pytest.approx(3.0 / np.ptp(rig.tach), rel=1e-12)
    assert errors["enc_active"] == {
        "nrmse": pytest.approx(2.0 / np.ptp(rig.enc_active)),
        "max_abs": 2.0,
    }
    assert errors["enc_passive"] == {"nrmse": 0.0, "max_abs": 0.0}


def test_channel_errors_over_the_common_length_and_of_a_still_channel():
    rig = _synthetic(1.0)
    still = rig.with_counts(enc_active=np.zeros_like(rig.enc_active))
    twin = _head(still.with_counts(tach=rig.tach + 1), 1000)  # failed at 1000
    errors = channel_errors(still, twin)
    assert errors["enc_active"] == {"nrmse": None, "max_abs": 0.0}  # range 0: no scale
    # the rig's range over the 1000 samples compared, not the whole log
    assert errors["tach"]["nrmse"] == pytest.approx(1.0 / np.ptp(rig.tach[:1000]))
    empty = channel_errors(still, _head(twin, 0))
    assert empty == {c: {"nrmse": None, "max_abs": None} for c in COMPARED}


def test_pooled_errors_by_hand():
    zeros4, zeros2 = np.zeros(4), np.zeros(2)
    a_rig = {"enc_active": [0, 1, 2, 3], "enc_passive": zeros4, "tach": [5, 5, 5, 5]}
    a_twin = {"enc_active": [0, 1, 2, 5], "enc_passive": zeros4, "tach": [5, 5, 5, 5]}
    b_rig = {"enc_active": [10, 10], "enc_passive": zeros2, "tach": [7, 9]}
    b_twin = {"enc_active": [9, 10, 99], "enc_passive": zeros2, "tach": [7, 9]}  # 1 extra
    pooled = pooled_errors([(a_rig, a_twin), (b_rig, b_twin)])
    # residuals 0, 0, 0, 2 | -1, 0 (the twin's third sample has no rig sample): RMS
    # sqrt(5 / 6) over the rig's range over both logs, 10 - 0
    assert pooled["enc_active"]["nrmse"] == pytest.approx(math.sqrt(5 / 6) / 10, rel=1e-15)
    assert pooled["enc_active"]["max_abs"] == 2.0
    assert pooled["enc_passive"] == {"nrmse": None, "max_abs": 0.0}  # never moved
    assert pooled["tach"] == {"nrmse": 0.0, "max_abs": 0.0}  # range 9 - 5 = 4 pooled
    # each log alone: RMS 1 over range 3; the second's rig is flat (10, 10)
    assert channel_errors(a_rig, a_twin)["enc_active"]["nrmse"] == pytest.approx(1 / 3)
    assert channel_errors(b_rig, b_twin)["enc_active"] == {"nrmse": None, "max_abs": 1.0}
    assert channel_errors(a_rig, a_twin) == pooled_errors([(a_rig, a_twin)])


def test_pooled_per_note(logs, tmp_path):
    """Before and after calibration are pooled apart: a note's logs only with each other."""
    rig, twin = logs["tracking"]
    path = tmp_path / "cal.rrd"
    pairs = [
        ReplayPair("a before", rig, twin, "before calibration"),
        ReplayPair("b before", rig, rig, "before calibration"),
        ReplayPair("a after", rig, rig, "after calibration"),
    ]
    write_replay_recording(path, pairs)
    _, static = streams(path)
    before = static["/a\\ before/summary"]["TextDocument:text"][0][0]
    after = static["/a\\ after/summary"]["TextDocument:text"][0][0]
    assert "All 2 logs pooled (before calibration)" in before
    assert "pooled" not in after  # one log after: nothing to pool
