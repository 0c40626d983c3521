"""Cross-check: the hand-written numpy RK4 peer and the twin integrate the same trajectory."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import twin
from tests.repo_files import ROOT, load_module
from twin.controllers.passive import SlidingMode
from twin.controllers.references import CosineTracking
from twin.plant.nominal import nominal_params
from twin.sim.goal import Goal

SCRIPTS = ROOT / "scripts"


def load(name):
    return load_module(f"scripts/{name}.py")


def test_numpy_rk4_peer_matches_the_twin():
    peer = load("numpy_rk4")
    p = nominal_params()
    ref = peer.simulate_rk4(SlidingMode(p), p, reference=CosineTracking(), duration=1.0)
    run = twin.simulate(
        controller=SlidingMode(p),
        duration=1.0,
        config=twin.ideal_config(uncertainty=True),
        goal=Goal(CosineTracking()),
    )
    # Same ODE (eq. 37 + the held Sec IV torque), same RK4 step, same controller: only the
    # order of floating-point operations differs.  Seen: 3e-16 rad; bound 1e-9 rad leaves
    # room for a closed loop amplifying round-off over 2900 samples.
    for key in ("z", "q", "zd", "qd"):
        np.testing.assert_allclose(ref[key], getattr(run.log, key), rtol=0, atol=1e-9)


def test_bench_quick_mode_reports_every_ratio(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / "bench.py"), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    import json

    result = json.loads(out.read_text())
    assert set(result["ratios"]) >= {
        "single_vs_raw",
        "sweep_vs_rollout",
        "vs_numpy_rk4",
        "logging_fraction",
        "vec_speedup",
        "vec_vs_rollout",
    }
    assert all(v > 0 for v in result["ratios"].values())
    # No speed is asserted (timed tests are noise here); the ratios must be the ones the
    # printed seconds give, so the table cannot drift from what was measured.
    sec, ratios = result["seconds"], result["ratios"]
    assert ratios["single_vs_raw"] == pytest.approx(sec["single"] / sec["raw_replay"])
    assert ratios["sweep_vs_rollout"] == pytest.approx(sec["rollout"] / sec["sweep"])
    assert ratios["vs_numpy_rk4"] == pytest.approx(sec["numpy_rk4"] / sec["twin_ideal"])
    assert ratios["logging_fraction"] == pytest.approx(sec["tracking_rrd"] / sec["tracking_run"])
    # --quick steps 8 sub-environments: aggregate steps/s = 8 x the single's time / the vector's
    assert ratios["vec_speedup"] == pytest.approx(8 * sec["gym_single"] / sec["gym_vector"])
    # the SIL runs (0.2 s of tracking each with --quick), or why the C client's were skipped
    sil = result["sil"]
    assert set(sil) == {"sil_lockstep_py", "sil_lockstep_c", "sil_realtime_c"}
    for name, figures in sil.items():
        assert "skipped" in figures or figures["samples"] == 580, (name, figures)
    assert "sil_lockstep_py real time factor" in proc.stdout


def test_bench_marks_the_goals_it_missed():
    """A figure past its goal reads **MISSED** beside the goal; a met one and one without do not."""
    bench = load("bench")
    spread = {"min": 1.0, "median": 1.0, "max": 1.0}
    ratios = {"single_vs_raw": 3.1, "vec_speedup": 45.0, "vs_numpy_rk4": 4.0, "vec_vs_rollout": 0.5}
    sil = {"sil_realtime_c": {"misses_pct": 0.5, "pacing_p99_us": 20.0}}
    result = {"machine": "m", "settings": {"repeats": 1}, "goals": bench.GOALS, "absolute": {},
              "ratios": ratios, "spread": dict.fromkeys(ratios, spread), "sil": {}}  # fmt: skip
    missed = bench.missed_goals(bench.measured(ratios, sil), bench.GOALS)
    assert missed == ["single_vs_raw", "vs_numpy_rk4", "sil_realtime_c.misses_pct"]
    rows = {r.split("|")[1].strip(): (r.split("|")[2].strip(), r.split("|")[6].strip())
            for r in bench.format_table(result).splitlines()[3:]}  # fmt: skip
    assert rows == {
        "single_vs_raw": ("3.10", "<= 2.5 **MISSED**"),
        "vec_speedup": ("45.00", ">= 40"),
        "vs_numpy_rk4": ("4.00", ">= 5 **MISSED**"),
        "vec_vs_rollout": ("0.50", "-"),
    }
    assert bench.goal_cell("sil_realtime_c.misses_pct", 0.5) == "<= 0.1 **MISSED**"
