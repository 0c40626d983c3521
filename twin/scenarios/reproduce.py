"""``twin reproduce``: every paper scenario, then the claims table.

Each claim carries the paper's words and figure, the twin's figure, and a verdict by a rule
fixed before the twin was run (docs/claims.md):

* "X % smaller": holds if the twin's reduction is at least X / 2 % (same direction, at
  least half the size);
* "less torque": holds if SMC's RMS torque is below CTC's;
* "reaches the layer in 0.42 s, then slides to (pi/3, 0)": holds if the reach time is
  within 0.1 s of 0.42 s, s stays in the layer afterwards, and the final error is below
  1 deg with the final rate below 0.05 rad/s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from twin.plant.arm import arm_record, paper_arm
from twin.scenarios.metrics import reduction
from twin.scenarios.registry import SCENARIOS
from twin.scenarios.runs import (
    Progress,
    Run,
    RunFailure,
    ScenarioRuns,
    run_scenario,
    simulated_seconds,
)

REACH_TOL_S = 0.1  # reading a reach time off Fig. 10 is good to about a tenth of a second
FINAL_ERROR_DEG = 1.0
FINAL_RATE = 0.05  # rad/s
#: The scenarios ``twin reproduce`` runs: the paper's five (not the coupling demonstration).
PAPER_SCENARIOS = ("paper-sim", "step", "tracking", "payload", "position")


def _claim(cid: str, claim: str, paper: str, twin: str, holds: bool) -> dict[str, Any]:
    return {"id": cid, "claim": claim, "paper": paper, "twin": twin, "holds": bool(holds)}


def _smaller(
    cid: str, claim: str, metrics: dict[str, dict[str, Any]], metric: str, claimed: float, what: str
) -> dict[str, Any]:
    """An "SMC's <metric> is <claimed> % smaller than CTC's" claim, by the X/2 rule."""
    smc, ctc = metrics["smc"][metric], metrics["ctc"][metric]
    red = reduction(smc, ctc)
    return _claim(
        cid,
        claim,
        f"{claimed:g} % smaller",
        f"{red:.0f} % smaller ({what} {smc:.3f} vs {ctc:.3f} deg)",
        red >= claimed / 2.0,
    )


def claims(runs: dict[str, dict[str, Run]]) -> list[dict[str, Any]]:
    """The five claims of the paper judged on the twin's runs."""
    out = []
    sim = {c: r.metrics for c, r in runs["paper-sim"].items()}
    out.append(
        _smaller(
            "a",
            "Sec IV, Fig. 4: 'the tracking error is much smaller (50% less) under sliding "
            "control than under computed torque control'",
            sim,
            "rms_error_deg",
            50.0,
            "RMS",
        )
    )
    ts, tc = sim["smc"]["rms_torque_nm"], sim["ctc"]["rms_torque_nm"]
    out.append(
        _claim(
            "b",
            "Sec IV, Fig. 5: 'The sliding control also requires a smaller control torque'",
            "SMC torque < CTC torque",
            f"RMS {ts:.3f} vs {tc:.3f} N m ({100 * (ts / tc - 1):+.1f} %); max "
            f"{sim['smc']['max_torque_nm']:.2f} vs {sim['ctc']['max_torque_nm']:.2f} N m",
            ts < tc,
        )
    )
    step_run = runs["step"]["smc"]
    st = step_run.metrics
    q_end = step_run.result.log.q[-1]
    qd_end = step_run.result.log.qd[-1]
    reach = st["reach_time_s"]
    ok = (
        reach is not None
        and abs(reach - 0.42) <= REACH_TOL_S
        and st["stays_in_layer"]
        and abs(st["final_error_deg"]) < FINAL_ERROR_DEG
        and abs(qd_end) < FINAL_RATE
    )
    reach_text = "never" if reach is None else f"{reach:.3f} s"
    out.append(
        _claim(
            "c",
            "Sec V.B, Fig. 10: 'the trajectory is attracted to the boundary layer in 0.42 s "
            "and then slides toward the desired states [pi/3 0]'",
            "0.42 s, then (pi/3, 0)",
            f"reaches at {reach_text}, {'stays' if st['stays_in_layer'] else 'leaves'} in the "
            f"layer; ends at ({math.degrees(q_end):.2f} deg, {qd_end:.3f} rad/s)",
            ok,
        )
    )
    tr = {c: r.metrics for c, r in runs["tracking"].items()}
    out.append(
        _smaller(
            "d",
            "Sec V.C, Fig. 13: 'the robot under sliding mode control exhibits a smaller "
            "tracking error (50% less)'",
            tr,
            "rms_error_deg",
            50.0,
            "RMS",
        )
    )
    pl = {c: r.metrics for c, r in runs["payload"].items()}
    out.append(
        _smaller(
            "e",
            "Sec V.D, Fig. 16: with the payload +108 %, 'The sliding mode control performance "
            "shows smaller error change (20% less)'",
            pl,
            "error_change_deg",
            20.0,
            "RMS change",
        )
    )
    return out


@dataclasses.dataclass
class Reproduction:
    """Every scenario's runs, the JSON body (output contract) and the failure, if any.

    Attributes:
        scenarios: Scenario name -> its :class:`ScenarioRuns`.
        body: ``{"scenarios": {NAME: {"results": {CTRL: METRICS}, "plant": {FIELD: VALUE}}},
            "claims": [...]}`` (empty when a run failed); ``plant`` holds every plant-config
            field the scenario's runs used.
        failure: The first failed run (the scenarios before it are kept).
    """

    scenarios: dict[str, ScenarioRuns]
    body: dict[str, Any]
    failure: RunFailure | None = None

    @property
    def runs(self) -> dict[str, dict[str, Run]]:
        """Scenario -> controller -> :class:`Run`."""
        return {n: d.runs for n, d in self.scenarios.items()}


def reproduce(*, seed: int = 0, progress: Progress | None = None) -> Reproduction:
    """Runs every paper scenario with its default controllers, then judges the claims.

    Args:
        seed: Seed of every run.
        progress: Called as ``progress(done, total, "NAME: CONTROLLER")`` [s]: simulated
            time of all the scenarios' runs (``twin.scenarios.runs.Progress``).
    """
    done: dict[str, ScenarioRuns] = {}
    names = [n for n in SCENARIOS if n in PAPER_SCENARIOS]
    spans = [simulated_seconds(n) for n in names]
    total, base = sum(spans), 0.0
    for name, span in zip(names, spans, strict=True):
        tick = None
        if progress is not None:
            tick = lambda d, _, note, b=base: progress(b + d, total, note)  # noqa: E731
        done[name] = run_scenario(name, seed=seed, progress=tick)
        if done[name].failure is not None:
            return Reproduction(done, {}, done[name].failure)
        base += span
    runs = {n: d.runs for n, d in done.items()}
    body = {
        "scenarios": {
            n: {
                "results": {c: r.metrics for c, r in rs.items()},
                "plant": dataclasses.asdict(next(iter(rs.values())).result.config),
            }
            for n, rs in runs.items()
        },
        "claims": claims(runs),
        "arm": arm_record(paper_arm()),  # the paper's claims are the paper's arm's
    }
    return Reproduction(done, body)


def format_claims(table: list[dict[str, Any]]) -> str:
    """The claims as a Markdown table (what ``twin reproduce`` prints)."""
    lines = ["| id | claim | paper | twin | holds |", "| --- | --- | --- | --- | --- |"]
    for c in table:
        verdict = "yes" if c["holds"] else "**no**"
        lines.append(f"| {c['id']} | {c['claim']} | {c['paper']} | {c['twin']} | {verdict} |")
    return "\n".join(lines)
