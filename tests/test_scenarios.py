"""Scenario registry, the claims table, and regression values of the twin's figures."""

from __future__ import annotations

import math

import pytest

from twin.scenarios.registry import SCENARIOS, get_scenario
from twin.scenarios.reproduce import PAPER_SCENARIOS
from twin.scenarios.runs import run_scenario


def test_unknown_scenario_lists_known():
    with pytest.raises(ValueError, match="unknown scenario 'stpe'; known: paper-sim, step"):
        get_scenario("stpe")


def test_controller_must_apply():
    with pytest.raises(ValueError, match="controller 'pulse' does not apply to tracking scenarios"):
        run_scenario("tracking", ["pulse"], duration=0.1)


def test_payload_is_108_percent_of_link2():
    cfg = get_scenario("payload").plant_config()
    assert cfg.payload_mass == pytest.approx(1.08 * 0.836)
    assert get_scenario("tracking").plant_config().payload_mass == 0.0


def test_scenario_configs_follow_the_paper():
    assert SCENARIOS["paper-sim"].ideal and SCENARIOS["paper-sim"].uncertainty
    for name in ("step", "tracking", "payload", "position"):
        assert not SCENARIOS[name].ideal and not SCENARIOS[name].uncertainty


def test_position_target_near_singularity_rejected():
    with pytest.raises(ValueError, match="cannot be reached through the coupling"):
        run_scenario("position", q_target=math.radians(115.0))


def test_reproduce_json_contract(reproduced):
    body = reproduced.body
    assert set(body["scenarios"]) == set(PAPER_SCENARIOS)
    keys = {
        "rms_error_deg",
        "max_error_deg",
        "rms_torque_nm",
        "max_torque_nm",
        "final_error_deg",
        "shoulder_range_deg",
        "reach_time_s",
    }
    for name, block in body["scenarios"].items():
        for metrics in block["results"].values():
            assert keys <= set(metrics), name
    pos = body["scenarios"]["position"]["results"]["smc"]
    assert {"success", "final_elbow_error_deg", "final_shoulder_error_deg", "time_s"} <= set(pos)
    assert [c["id"] for c in body["claims"]] == ["a", "b", "c", "d", "e"]
    for c in body["claims"]:
        assert set(c) == {"id", "claim", "paper", "twin", "holds"}


def test_position_two_step_succeeds(reproduced):
    run = reproduced.runs["position"]["smc"]
    m = run.metrics
    assert m["success"]
    assert abs(m["final_elbow_error_deg"]) <= 1.0 and abs(m["final_shoulder_error_deg"]) <= 0.5
    kinds = [e.kind for e in run.result.events]
    assert kinds.count("brake_engage") == 1 and "brake_release" not in kinds
    # the elbow does not move once locked (deviation below one encoder count)
    log = run.result.log
    locked = log.brake
    assert (log.q[locked].max() - log.q[locked].min()) < 2 * math.pi / 1000


# Regression values: the twin's figures as measured on MuJoCo 4.0.1 (see docs/claims.md);
# they hold on 4.1.0, where tests/test_pinned.py pins every bit of these runs.
# They are not the paper's claims; they guard against unintended model changes.  Tolerance
# 5 % relative: the runs are deterministic for one build; 5 % absorbs solver-level changes
# between MuJoCo releases while still catching a changed gain, sensor or parameter.
REGRESSION = {
    ("paper-sim", "smc", "rms_error_deg"): 0.1008,
    ("paper-sim", "ctc", "rms_error_deg"): 0.1583,
    ("paper-sim", "smc", "rms_torque_nm"): 2.0954,
    ("paper-sim", "ctc", "rms_torque_nm"): 2.0497,
    ("step", "smc", "reach_time_s"): 0.1534,
    ("tracking", "smc", "rms_error_deg"): 0.6148,
    ("tracking", "ctc", "rms_error_deg"): 1.1266,
    ("payload", "smc", "error_change_deg"): 0.2825,
    ("payload", "ctc", "error_change_deg"): 0.6877,
}


@pytest.mark.parametrize(("key", "value"), list(REGRESSION.items()))
def test_regression_values(reproduced, key, value):
    scenario, controller, metric = key
    got = reproduced.body["scenarios"][scenario]["results"][controller][metric]
    assert got == pytest.approx(value, rel=0.05)


def test_claim_verdicts_as_measured(reproduced):
    """The verdicts the twin gives today (regression, not a target to tune for)."""
    verdicts = {c["id"]: c["holds"] for c in reproduced.body["claims"]}
    assert verdicts == {"a": True, "b": False, "c": False, "d": True, "e": True}
