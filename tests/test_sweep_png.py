"""The sweep's PNGs: layout, units, failures drawn, file names, and no matplotlib."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from twin.cli.main import main
from twin.sweeps.run import run_sweep
from twin.sweeps.spec import SweepSpec
from twin.viz.sweep_data import cells, layout, metric_label, parameter_label, plotted_metrics
from twin.viz.sweep_png import sweep_figures, write_sweep_pngs

PNG = b"\x89PNG\r\n\x1a\n"


def _row(variant, controller, params, failed=False, **metrics):
    return {"variant": variant, "controller": controller, **params, "failed": failed,
            "reason": "diverged" if failed else "", **({} if failed else metrics)}  # fmt: skip


def _line_rows():
    """payload_mass x seed (repeats); ctc fails at 1.5 kg, smc once at 1.0 kg."""
    rows, v = [], 0
    for mass in (0.0, 0.5, 1.0, 1.5):
        for seed in range(5):
            for c in ("smc", "ctc"):
                failed = (c == "ctc" and mass == 1.5) or (c == "smc" and mass == 1.0 and seed == 2)
                rms = 0.5 + mass * (1.0 if c == "ctc" else 0.2) + 0.01 * seed
                reach = 0.1 if c == "smc" else None  # ctc has no sliding surface
                params = {"payload_mass": mass, "seed": seed}
                rows.append(_row(v, c, params, failed, rms_error_deg=rms, reach_time_s=reach))
            v += 1
    return rows


def _texts(fig):
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [t.get_text() for t in ax.texts] + [ax.get_title(), ax.get_xlabel()]
        out += [ax.get_ylabel()]
        if ax.get_legend():
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [*out, fig.get_suptitle()]


def test_layout_by_the_grid():
    assert layout({"payload_mass": (0, 1)}, []).kind == "line"
    seeds = layout({"payload_mass": (1, 0), "seed": (0, 1, 2)}, [])
    assert seeds.kind == "line" and seeds.others == ("seed",)  # seeds are repeats, not an axis
    assert seeds.levels["payload_mass"] == (0, 1)  # ascending
    two = layout({"friction_coulomb": (0, 2), "fault": ("none", "motor_loss@1")}, [])
    assert two.kind == "heatmap" and two.levels["fault"] == ("none", "motor_loss@1")
    assert layout({}, ["payload_mass"]).kind == "distribution"
    assert layout({"payload_mass": (0.5,)}, ["friction_coulomb"]).kind == "distribution"
    assert layout({"seed": (0, 1, 2)}, []).kind == "distribution"


def test_units_on_the_axes():
    assert parameter_label("payload_mass") == "payload_mass [kg]"
    assert parameter_label("friction_coulomb") == "friction_coulomb [N m]"
    assert parameter_label("compute_delay") == "compute_delay [samples]"
    assert parameter_label("ctrl.kd", ["smc", "ctc"]) == "ctrl.kd [1/s]"
    assert parameter_label("ctrl.kd", ["smc", "MyLaw"]) == "ctrl.kd"  # a user's law: unknown
    assert metric_label("rms_error_deg") == "rms error [deg]"
    assert metric_label("rms_torque_nm") == "rms torque [N m]"
    assert metric_label("reach_time_s") == "reach time [s]"


def test_cells_keep_the_failures():
    rows = _line_rows()
    by = cells(rows, "smc", "rms_error_deg", ("payload_mass",))
    assert by[(1.0,)].failed == 1 and by[(1.0,)].values.size == 4
    assert by[(0.0,)].median == pytest.approx(0.52)  # 0.5 + 0.01 x median seed 2
    assert cells(rows, "ctc", "rms_error_deg", ("payload_mass",))[(1.5,)].values.size == 0
    assert plotted_metrics(rows) == ["rms_error_deg", "reach_time_s"]


def test_a_reach_time_of_zero_everywhere_is_not_drawn():
    """Tracking starts on its reference (s = 0): a reach time of 0 in every row is no picture."""
    rows = [{**r, "reach_time_s": 0.0 if r.get("reach_time_s") else None} for r in _line_rows()]
    assert plotted_metrics(rows) == ["rms_error_deg"]
    rows[0] = {**rows[0], "reach_time_s": 0.05}  # one run that started off the surface
    assert plotted_metrics(rows) == ["rms_error_deg", "reach_time_s"]


def test_line_draws_medians_bands_and_failures():
    figs = sweep_figures(_line_rows(), {"payload_mass": (0, 0.5, 1.0, 1.5), "seed": range(5)},
                         [], title="payload")  # fmt: skip
    assert list(figs) == ["rms_error_deg", "reach_time_s"]
    ax = figs["rms_error_deg"].axes[0]
    texts = _texts(figs["rms_error_deg"])
    assert "payload: rms error [deg] vs payload_mass (6 of 40 runs failed)" in texts
    assert "1 failed" in texts and "5 failed" in texts  # smc at 1.0 kg, ctc at 1.5 kg
    assert ax.get_xlabel() == "payload_mass [kg]"
    smc = next(line for line in ax.lines if line.get_label() == "smc median")
    np.testing.assert_allclose(smc.get_xdata(), [0, 0.5, 1.0, 1.5])
    ctc = next(line for line in ax.lines if line.get_label() == "ctc median")
    assert np.isnan(ctc.get_ydata()[-1])  # every ctc run failed there: a gap, not a value
    assert len(ax.collections) == 2  # one 5-95 % band per controller
    assert "not defined for ctc" in _texts(figs["reach_time_s"])


def test_heatmap_hatches_failed_cells():
    rows, v = [], 0
    for a in (0, 2, 4):
        for fault in ("none", "motor_loss@1"):
            for c in ("smc", "ctc"):
                failed = fault == "motor_loss@1" and a == 4
                rows.append(_row(v, c, {"friction_coulomb": a, "fault": fault}, failed,
                                 rms_error_deg=1.0 + a))  # fmt: skip
            v += 1
    grid = {"friction_coulomb": (0, 2, 4), "fault": ("none", "motor_loss@1")}
    fig = sweep_figures(rows, grid, [])["rms_error_deg"]
    panels = [ax for ax in fig.axes if ax.images]
    assert [ax.get_title() for ax in panels] == [
        "smc (1 of 6 runs failed)",
        "ctc (1 of 6 runs failed)",
    ]
    for ax in panels:
        hatched = [p for p in ax.patches if p.get_hatch() == "///"]
        assert len(hatched) == 1 and hatched[0].get_xy() == (1.5, 0.5)  # x = 4 N m, y = fault
        assert np.ma.is_masked(ax.images[0].get_array()[1, 2])  # NaN: no colour
        assert ax.get_xlabel() == "friction_coulomb [N m]" and ax.get_ylabel() == "fault"
    colorbar = next(ax for ax in fig.axes if not ax.images and ax.get_ylabel())
    assert colorbar.get_ylabel() == "rms error [deg]"


def test_monte_carlo_histogram_and_scatter():
    rng = np.random.default_rng(0)
    rows = []
    for v in range(20):
        mass = float(rng.uniform(0, 1.5))
        for c in ("smc", "ctc"):
            rows.append(_row(v, c, {"payload_mass": mass}, c == "ctc" and mass > 1.2,
                             rms_error_deg=0.5 + mass))  # fmt: skip
    lost = sum(r["failed"] for r in rows)
    fig = sweep_figures(rows, {}, ["payload_mass"])["rms_error_deg"]
    _, scatter = fig.axes
    assert f"ctc (n = {20 - lost}, {lost} failed)" in _texts(fig)
    assert scatter.get_xlabel() == "payload_mass [kg]" and scatter.get_title().endswith("failed)")
    crosses = [line for line in scatter.lines if line.get_marker() == "x"]
    assert len(crosses) == lost  # each failed variant at its payload


def test_files_are_named_by_metric_and_stale_ones_go(tmp_path):
    (tmp_path / "sweep_time_s.png").write_bytes(b"old")  # from an earlier sweep here
    paths = write_sweep_pngs(tmp_path, _line_rows(), {"payload_mass": (0, 1.5)}, [])
    assert [p.name for p in paths] == ["sweep_rms_error_deg.png", "sweep_reach_time_s.png"]
    assert all(p.read_bytes()[:8] == PNG for p in paths)
    assert not (tmp_path / "sweep_time_s.png").exists()


def test_sweep_without_matplotlib_keeps_its_data(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    spec = SweepSpec(scenario="tracking", controllers=("smc",), grid={"payload_mass": (0.0, 0.5)},
                     duration=0.1)  # fmt: skip
    summary = run_sweep(spec, tmp_path / "lib")
    assert summary["pictures"] is None and (tmp_path / "lib" / "summary.json").is_file()
    argv = ["sweep", "tracking", "--controller", "smc", "--grid", "payload_mass=0,0.5",
            "--duration", "0.1", "--out", str(tmp_path / "cli")]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "twin sweep: note: no PNGs, they need matplotlib: "
        "pip install 'matplotlib>=3.8' (the [report] extra)"
    ]
    rows = (tmp_path / "cli" / "variants.jsonl").read_text().splitlines()
    assert [json.loads(r)["payload_mass"] for r in rows] == [0.0, 0.5]
    assert not list((tmp_path / "cli").glob("*.png"))


def test_heatmap_cell_without_a_value_is_grey_not_failed():
    rows, v = [], 0
    for a in (0, 1):
        for b in (0, 1):
            done = None if (a, b) == (1, 1) else 2.5  # a position run that did not succeed
            rows.append(_row(v, "smc", {"z0": a, "q0": b}, time_s=done))
            v += 1
    fig = sweep_figures(rows, {"z0": (0, 1), "q0": (0, 1)}, [])["time_s"]
    (ax,) = [a for a in fig.axes if a.images]
    (box,) = ax.patches
    assert box.get_xy() == (0.5, 0.5) and not box.get_hatch()  # grey, not hatched
    assert "no value" in _texts(fig) and not any("failed" in t for t in _texts(fig))
