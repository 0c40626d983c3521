"""Running a scenario: :func:`run_scenario` and the METRICS of each run.

For each controller of a scenario (or the one asked for) the controller is built on the
nominal model, the plant on the scenario's config, and the run's metrics computed by the
pure functions of ``twin.scenarios.metrics``; the payload scenario also runs the nominal arm for
the error change.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from twin.controllers.passive import PHI
from twin.controllers.position import check_passive_target
from twin.plant.mjcf import build_model
from twin.scenarios.metrics import error_change, settle_time, tracking_metrics
from twin.scenarios.registry import (
    LONG_RUN_S,
    POSITION_Q_TARGET,
    POSITION_Q_TOL,
    POSITION_Z_TARGET,
    POSITION_Z_TOL,
    Scenario,
    get_scenario,
    make_controller,
    nominal_params,
    plant_config,
)
from twin.sim.log import PhysicsError, SimResult
from twin.sim.simulate import simulate


@dataclasses.dataclass
class Run:
    """One controller's run of a scenario: the result, its metrics, and the nominal run."""

    scenario: str
    controller: str
    result: SimResult
    metrics: dict[str, Any]
    nominal: SimResult | None = None


def position_metrics(result: SimResult, q_target: float, z_target: float) -> dict[str, Any]:
    """Success, final errors and time to finish of a position run."""
    log = result.log
    eq = log.q - q_target
    ez = log.z - z_target
    # the elbow was locked throughout (pd) when there is no logged reference: it is fixed
    metrics = tracking_metrics(log, q_ref=None if "q_ref" in log.arrays else q_target)
    done = settle_time(log.t, ez, POSITION_Z_TOL) if log.brake[-1] else None
    success = bool(
        log.brake[-1]
        and abs(eq[-1]) <= POSITION_Q_TOL
        and abs(ez[-1]) <= POSITION_Z_TOL
        and result.limit_hits == 0
    )
    metrics.update(
        {
            "success": success,
            "final_passive_error_deg": math.degrees(float(eq[-1])),
            "final_active_error_deg": math.degrees(float(ez[-1])),
            "time_s": done if success else None,
            "brake_events": len(result.events_of("brake_engage"))
            + len(result.events_of("brake_release")),
        }
    )
    return metrics


def scenario_metrics(
    scenario: Scenario,
    controller: str,
    result: SimResult,
    nominal: SimResult | None = None,
    *,
    q_target: float | None = None,
    z_target: float | None = None,
) -> dict[str, Any]:
    """The METRICS block of one run (and, for the payload scenario, its nominal twin)."""
    if scenario.kind == "position":
        qt = POSITION_Q_TARGET if q_target is None else q_target
        zt = POSITION_Z_TARGET if z_target is None else z_target
        metrics = position_metrics(result, 0.0 if controller == "pd" else qt, zt)
    else:
        metrics = tracking_metrics(result.log, PHI if controller == "smc" else None)
    metrics["limit_hits"] = result.limit_hits
    if nominal is not None:
        base = nominal.log.q - nominal.log.q_ref
        err = result.log.q - result.log.q_ref
        metrics["error_change_deg"] = math.degrees(error_change(err, base))
        metrics["nominal_rms_error_deg"] = tracking_metrics(nominal.log)["rms_error_deg"]
        metrics["payload_mass_kg"] = result.config.payload_mass
    return metrics


def run_scenario(
    name: str,
    controller: str | None = None,
    *,
    duration: float | None = None,
    payload_mass: float | None = None,
    ideal: bool | None = None,
    seed: int = 0,
    q_target: float | None = None,
    z_target: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Run]:
    """Runs a scenario for one controller (or its default set) and computes the metrics.

    Raises:
        ValueError: Unknown scenario or controller, bad payload/duration, unreachable target.
        PhysicsError: A run diverged (``err.result`` keeps its log).
    """
    scenario = get_scenario(name)
    names = scenario.controllers if controller is None else (controller,)
    params = nominal_params()
    config = plant_config(scenario, ideal=ideal, payload_mass=payload_mass)
    if scenario.kind == "position":
        check_passive_target(params, POSITION_Q_TARGET if q_target is None else q_target)
    model = build_model(config)
    runs: dict[str, Run] = {}
    for cname in names:
        ctrl = make_controller(scenario, cname, params, q_target=q_target, z_target=z_target)
        if progress:
            progress(f"{name}: {cname}")
        kwargs: dict[str, Any] = dict(
            duration=scenario.duration if duration is None else duration, seed=seed
        )
        if progress and kwargs["duration"] >= LONG_RUN_S:
            kwargs["progress"] = lambda done, total, c=cname: progress(
                f"{name}: {c} {done:.0f} / {total:g} s simulated"
            )
        if scenario.kind == "position" and cname == "pd":
            kwargs["brake_engaged"] = True
        try:
            result = simulate(controller=ctrl, config=config, model=model, **kwargs)
        except PhysicsError as err:
            err.runs, err.controller = runs, cname  # what finished, for the caller to write
            raise
        nominal = None
        if scenario.payload and config.payload_mass > 0:
            if progress:
                progress(f"{name}: {cname} (nominal arm)")
            ctrl = make_controller(scenario, cname, params, q_target=q_target)
            nominal = simulate(controller=ctrl, config=config.replace(payload_mass=0.0), **kwargs)
        metrics = scenario_metrics(
            scenario, cname, result, nominal, q_target=q_target, z_target=z_target
        )
        runs[cname] = Run(name, cname, result, metrics, nominal)
    return runs
