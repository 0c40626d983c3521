"""``twin score``: the battery, the Wilson interval, the scorecard files and their contract.

One quick scorecard (the zero-torque controller, SMC and the documented user controller) is
computed once for the module: ~1 min of simulation on the CI machine.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from twin.scenarios.runs import run_scenario
from twin.score.battery import CRITERIA, success_rule, wilson
from twin.score.card import draw, log_ticks
from twin.score.run import jobs

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_contract import doc_example  # noqa: E402


def test_wilson_interval_matches_the_formula_at_known_points():
    # Wilson (1927) 95 % intervals: 0/10 -> [0, 0.2775], 10/10 -> [0.7225, 1], 5/10 ->
    # [0.2366, 0.7634] (tables quote 4 decimals, hence the tolerance)
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-5)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=5e-5)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=5e-5)
    assert wilson(0, 0) == (0.0, 1.0)


def test_battery_levels_include_the_rig_and_the_issue_ranges():
    by = {c.name: c for c in CRITERIA}
    assert by["model"].levels[0] == 0.75 and by["model"].levels[-1] == 1.25
    assert len(by["model"].levels) == 21 and 1.0 in by["model"].levels
    assert by["torque_response"].levels[0] == 0.1 and by["torque_response"].levels[-1] == 2.0
    assert 1.0 in by["torque_response"].levels
    assert by["delay"].levels[-1] == 40.0
    assert by["payload"].levels[-1] == 2.08
    assert 12 in by["converter_bits"].levels and 1000 in by["encoder_counts"].levels
    assert len(jobs("tracking", quick=False, seed=0)) == 347
    assert len(jobs("tracking", quick=True, seed=0)) == 48
    assert {j.criterion for j in jobs("position", quick=True, seed=0)} >= {"brake_latency"}
    assert "brake_latency" not in {j.criterion for j in jobs("tracking", quick=True, seed=0)}
    parts = {j.part for j in jobs("tracking", quick=True, seed=0) if j.criterion == "model"}
    assert parts == {"m1", "m2", "I1", "I2", "lc1", "lc2", "friction_viscous",
                     "friction_coulomb"}  # fmt: skip


def test_the_docs_level_table_is_the_battery():
    """docs/score.md's full and ``--quick`` levels and seeds are CRITERIA's, to the number."""
    text = (ROOT / "docs" / "score.md").read_text()
    table = text[text.index("| criterion | varied |") :].split("\n\n")[0].splitlines()[2:]
    rows = {r.split("|")[1].strip(" `"): [c.strip() for c in r.split("|")[3:6]] for r in table}
    assert set(rows) == {c.name for c in CRITERIA}
    for c in CRITERIA:
        full, quick, seeds = rows[c.name]
        ends, count = full.split(",")[0], int(full.rsplit(",", 1)[1].split()[0])
        low, high = (float(x.split()[0]) for x in ends.split(" ... "))
        assert (low, high, count) == (c.levels[0], c.levels[-1], len(c.levels)), c.name
        assert tuple(float(x) for x in quick.split(", ")) == c.quick, c.name
        assert int(seeds) == c.repeats, c.name


def test_success_rules_are_declared_per_scenario():
    assert "RMS elbow error <= 1 deg" in success_rule("tracking").text
    assert "from 1.5 s on" in success_rule("step").text
    assert "two-step" in success_rule("position").text
    with pytest.raises(ValueError, match="judges tracking, step and position"):
        success_rule("catch")


@pytest.fixture(scope="module")
def card(tmp_path_factory):
    out = tmp_path_factory.mktemp("score")
    law = out / "coupled_pd.py"
    law.write_text(doc_example())
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "score", "--quick", "--controller", "none",
         "--controller", "smc", "--controller", f"{law}:CoupledPD", "--out", str(out / "card")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out / "card", proc


def test_zero_torque_scores_zero_and_smc_above(card):
    out, proc = card
    body = json.loads((out / "scorecard.json").read_text())
    assert body["scenario"] == "tracking" and body["success"] == success_rule("tracking").text
    none, smc = body["controllers"]["none"], body["controllers"]["smc"]
    assert none["overall"] == 0.0
    assert smc["overall"] > 0.5
    assert "CoupledPD" in body["controllers"]  # a user controller, by its class name
    for name, block in body["controllers"].items():
        assert math.isclose(
            block["overall"], sum(c["score"] for c in block["criteria"].values()) / 9
        ), name
        for crit, c in block["criteria"].items():
            assert set(c) >= {"score", "ci", "runs", "levels", "metric"}, crit
            assert c["ci"][0] <= c["score"] <= c["ci"][1]
            assert len(c["levels"]) == len(c["metric"]) == 3
            assert c["score"] == c["successes"] / c["runs"]
    assert "| criterion | none | smc | CoupledPD |" in (out / "scorecard.md").read_text()
    assert (out / "scorecard.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert proc.stderr == ""  # no progress text when stderr is not a terminal


def test_a_scorecard_run_equals_twin_run_with_its_values(card):
    out, _ = card
    rows = [json.loads(line) for line in (out / "variants.jsonl").read_text().splitlines()]
    assert len(rows) == 3 * 48
    row = next(r for r in rows if r["controller"] == "smc" and r["criterion"] == "delay"
               and r["level"] == 20.0)  # fmt: skip
    values = {"compute_delay": row["compute_delay"], "seed": row["seed"]}
    alone = run_scenario("tracking", ["smc"], values=values).runs["smc"].metrics
    assert alone["rms_error_deg"] == row["rms_error_deg"]  # bit for bit: same engine, B = 1
    assert row["success"] == (alone["rms_error_deg"] <= 1.0 and alone["stop_hits"] == 0)


def test_log_ticks_label_every_range():
    """No panel's metric axis shows a lone tick: at least 4 labels inside its limits."""
    for values in ([0.61, 2.95], [0.6, 1100.0], [0.55, 25.0], [0.53, 5.02], [2e-4, 3e-3]):
        ticks, (lo, hi) = log_ticks(values, 1.0)
        assert len(ticks) >= 4 and lo < min(values) and hi > max(values), (values, ticks)
        assert all(lo <= t <= hi for t in ticks)
    assert log_ticks([0.61, 2.95], 1.0)[0] == [0.6, 0.8, 1.0, 1.5, 2.0, 3.0]
    assert log_ticks([0.6, 1100.0], 1.0)[0] == [1.0, 10.0, 100.0, 1000.0]  # the sparsest set
    assert len(log_ticks([math.nan, math.nan], 1.0)[0]) >= 4  # every run failed: the threshold


def test_every_scorecard_panel_is_readable(card):
    """Ticks and labels on every axis of both figures, and one shared legend (issue 23)."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    body = json.loads((card[0] / "scorecard.json").read_text())
    for model in (False, True):
        fig = draw(body, model=model)
        fig.canvas.draw()
        panels = [ax for ax in fig.axes if ax.get_visible()]
        assert len(panels) == (8 if model else 9)
        for ax in panels:
            low, high = ax.get_ylim()
            ys = [t for t in ax.get_yticks() if low <= t <= high]
            labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
            assert len(ys) >= 4 and len(labels) >= 4, (ax.get_title(), ys)
            assert len([t for t in ax.get_xticklabels() if t.get_text()]) >= 3, ax.get_title()
            assert ax.get_xlabel() and ax.get_ylabel() == "rms_error [deg]"
            assert ax.get_legend() is None  # one legend for all panels
        (legend,) = fig.legends
        names = [t.get_text() for t in legend.get_texts()]
        assert names == ["none", "smc", "CoupledPD", "success threshold 1 deg",
                         "a failed run (no metric)"]  # fmt: skip
        plt.close(fig)


@pytest.mark.parametrize(
    ("argv", "words"),
    [(["--tolerance", "0"], "--tolerance"), (["--controller", "nosuch"], "nosuch"),
     (["--scenario", "paper-sim"], "--scenario"),
     (["--controller", "smc", "--controller", "smc"], "given twice"),
     (["--controller", "pulse"], "does not apply")],
)  # fmt: skip
def test_bad_usage_is_one_line_exit_2(tmp_path, argv, words):
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "score", "--quick", *argv, "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
