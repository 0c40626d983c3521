"""Running a scenario for any controllers: :func:`run_scenario` and each run's METRICS.

Each controller SPEC (built-in or your own) is built with its ``ctrl.*`` keywords, the
plant from the scenario's config and the parameter values, the goal from the scenario,
and the run's metrics computed by the pure functions of ``twin.scenarios.metrics``; the
payload scenario also runs the nominal arm for the error change.  A run that fails is
returned as a :class:`RunFailure` beside the runs that finished (nothing is raised).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from twin.plant.dynamics import elbow_inertia
from twin.plant.mjcf import arm_params, build_model
from twin.rig.faults import Fault, as_faults, fault_report
from twin.scenarios.controllers import ControllerSpec, parse_controller, signature
from twin.scenarios.metrics import (
    catch_metrics,
    error_change,
    max_abs,
    settle_time,
    stop_metrics,
    tracking_metrics,
)
from twin.scenarios.parameters import CTRL_PREFIX, is_ctrl, setup
from twin.scenarios.registry import (
    POSITION_Q_TOL,
    POSITION_Z_TOL,
    STEP_HOLD_FROM,
    Scenario,
    get_scenario,
)
from twin.sim.contract import bind
from twin.sim.log import PhysicsError, SimResult
from twin.sim.simulate import simulate

#: A progress callback of the library: ``progress(done, total, note)`` with the work done so
#: far and the whole job's work (the caller's units: simulated seconds, variants) and what is
#: running (e.g. ``"tracking: smc"``).  It only observes: results do not depend on it.  The
#: command line turns it into a progress bar (``twin.cli.progress.ProgressBar``).
Progress = Callable[[float, float, str], None]


@dataclasses.dataclass
class Run:
    """One controller's run of a scenario: the result, its metrics, and the nominal run."""

    scenario: str
    controller: str
    result: SimResult
    metrics: dict[str, Any]
    nominal: SimResult | None = None


@dataclasses.dataclass
class RunFailure:
    """A run that failed: which controller, and the error with the log it kept."""

    controller: str
    error: PhysicsError


@dataclasses.dataclass
class ScenarioRuns:
    """The runs of one scenario, keyed by controller, and the failure that stopped it."""

    scenario: str
    runs: dict[str, Run]
    failure: RunFailure | None = None


def brake_events(result: SimResult) -> int:
    """How many times the brake was engaged or released in a run."""
    return len(result.events_of("brake_engage")) + len(result.events_of("brake_release"))


def position_metrics(result: SimResult, q_target: float, z_target: float) -> dict[str, Any]:
    """Success, final errors and time to finish of a position run."""
    log = result.log
    eq, ez = log.q - q_target, log.z - z_target
    metrics = tracking_metrics(log)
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
            "final_elbow_error_deg": math.degrees(float(eq[-1])),
            "final_shoulder_error_deg": math.degrees(float(ez[-1])),
            "time_s": done if success else None,
            "brake_events": brake_events(result),
        }
    )
    return metrics


def hold_error(log: Any, q_target: float) -> float | None:
    """Largest abs elbow error [deg] from ``STEP_HOLD_FROM`` on (None: shorter run or NaN)."""
    late = log.t >= STEP_HOLD_FROM - 1e-12
    if not late.any() or not math.isfinite(q_target):
        return None
    value = math.degrees(max_abs(log.q[late] - q_target))
    return value if math.isfinite(value) else None


def brake_catch_metrics(result: SimResult) -> dict[str, Any]:
    """:func:`catch_metrics`, the slip and re-lock counts, and the stopping-time estimate.

    ``stop_time_estimate_s`` = I_eff(q_e) |q'_e| / T_k: the elbow's momentum at engagement
    over the kinetic torque, with I_eff = H22 - H21^2 / H11 (the shoulder is free,
    ``twin.plant.dynamics.elbow_inertia``) of the run's own arm; None if the brake never
    engaged or cannot slip (ideal).
    """
    metrics = catch_metrics(result.log)
    metrics["brake_slips"] = len(result.events_of("brake_slip"))
    metrics["brake_holds"] = len(result.events_of("brake_hold"))
    config, rate = result.config, metrics["engage_rate_rad_s"]
    kinetic = config.brake_kinetic_ratio * config.holding_torque
    estimate = None
    if rate is not None and math.isfinite(kinetic):
        log = result.log
        q_e = float(log.q[int(np.argmax(log.brake))])
        inertia = float(elbow_inertia(arm_params(build_model(config)), q_e))
        estimate = inertia * abs(rate) / kinetic
    metrics["stop_time_estimate_s"] = estimate
    return metrics


def scenario_metrics(
    scenario: Scenario,
    result: SimResult,
    nominal: SimResult | None = None,
    *,
    targets: tuple[float, float] = (math.nan, math.nan),
) -> dict[str, Any]:
    """The METRICS block of one run (and, for the payload scenario, its nominal twin).

    Errors are against the reference the engine logged (``q_ref``); ``targets`` (q*, z*)
    [rad] are the run's final targets (position).
    """
    log = result.log
    if scenario.kind == "position":
        metrics = position_metrics(result, *targets)
    else:
        metrics = tracking_metrics(log)
    if scenario.kind == "step":
        metrics["hold_error_deg"] = hold_error(log, targets[0])
    if scenario.kind == "open-loop":  # no reference: how far the coupling swung the elbow
        q = log.q
        metrics["elbow_range_deg"] = [math.degrees(float(q.min())), math.degrees(float(q.max()))]
        metrics["brake_events"] = brake_events(result)
    if scenario.kind == "catch":
        metrics.update(brake_catch_metrics(result))
    metrics["limit_hits"] = result.limit_hits  # the old name of stop_hits, kept (docs/changes.md)
    metrics.update(stop_metrics(result.stop_hits))
    if result.config is not None and result.config.uncertainty:
        metrics["disturbance_capped_samples"] = result.disturbance_capped
    if result.faults:  # only runs with faults: the paper's runs keep their JSON
        metrics["faults"] = fault_report(result.faults, result.events)
    overruns = result.config is not None and result.config.overrun_probability > 0
    if overruns or any(f.name == "loop_overrun" for f in result.faults):
        metrics["missed_samples"] = result.missed_samples
    if nominal is not None:
        err, base = log.q - log.q_ref, nominal.log.q - nominal.log.q_ref
        metrics["error_change_deg"] = math.degrees(error_change(err, base))
        metrics["nominal_rms_error_deg"] = tracking_metrics(nominal.log)["rms_error_deg"]
        metrics["payload_mass_kg"] = result.config.payload_mass
    return metrics


def run_one(
    scenario: Scenario,
    spec: ControllerSpec,
    *,
    values: Mapping[str, Any],
    duration: float,
    ideal: bool | None = None,
    seed: int = 0,
    targets: tuple[float, float] = (math.nan, math.nan),
    progress: Callable[[float, float], None] | None = None,
    faults: Sequence[Fault | str] = (),
) -> tuple[SimResult, SimResult | None, tuple[float, float]]:
    """One controller on one scenario (a payload scenario's nominal run has the same faults).

    ``progress(done, total)`` [s] is called with the simulated time of this call's runs
    (the nominal run's included, see :func:`simulated_seconds`) once per simulated second.

    Returns:
        The result, the nominal run (payload scenario, else None) and the run's resolved
        targets (q*, z*) [rad]: with the elbow locked from the start, q* is its lock angle.

    Raises:
        ValueError: Bad parameter values or controller keywords (one line).
        ControllerError: The controller breaks the contract before the run.
        PhysicsError: The run failed (``err.result`` keeps its log).
    """
    base = scenario.plant_config(ideal=ideal)
    run = setup(base, values, seed, faults, scenario.initial_state)
    controller = spec.build(scenario.kind, run.ctrl)
    locked = bind(controller).elbow_locked_at_start
    q0 = np.array([run.initial_state[1]])
    goal = scenario.goal(q0, *targets, elbow_locked=locked)
    resolved = (float(np.asarray(goal.q_target).ravel()[0]), targets[1])
    paired = _paired(scenario, run.config.payload_mass)
    whole = duration * (2 if paired else 1)
    kwargs: dict[str, Any] = dict(
        controller=controller,
        duration=duration,
        initial_state=run.initial_state,
        brake_schedule=scenario.brake_schedule,
        seed=run.seed,
        goal=goal,
        faults=run.faults,
    )
    tick = None if progress is None else lambda done, _: progress(done, whole)
    result = simulate(config=run.config, progress=tick, **kwargs)
    nominal = None
    if paired:
        controller = spec.build(scenario.kind, run.ctrl)
        tick = None if progress is None else lambda done, _: progress(duration + done, whole)
        nominal = simulate(
            config=run.config.replace(payload_mass=0.0),
            progress=tick,
            **kwargs | {"controller": controller},
        )
    return result, nominal, resolved


def _paired(scenario: Scenario, payload_mass: float) -> bool:
    """Whether a run also runs its nominal twin (payload scenario with a payload [kg])."""
    return scenario.payload and payload_mass > 0


def simulated_seconds(
    name: str,
    controllers: Sequence[str] | None = None,
    *,
    duration: float | None = None,
    ideal: bool | None = None,
    values: Mapping[str, Any] | None = None,
) -> float:
    """The simulated time [s] :func:`run_scenario` runs: its progress total.

    Each controller's run lasts the duration; a payload run with a payload adds its
    nominal twin.
    """
    scenario = get_scenario(name)
    span = scenario.duration if duration is None else duration
    mass = (values or {}).get("payload_mass", scenario.plant_config(ideal=ideal).payload_mass)
    runs = len(controllers or scenario.controllers)
    return span * runs * (2 if _paired(scenario, mass) else 1)


def run_scenario(
    name: str,
    controllers: Sequence[str] | None = None,
    *,
    duration: float | None = None,
    ideal: bool | None = None,
    seed: int = 0,
    values: Mapping[str, Any] | None = None,
    q_target: float | None = None,
    z_target: float | None = None,
    progress: Progress | None = None,
    faults: Sequence[Fault | str] = (),
) -> ScenarioRuns:
    """Runs a scenario for the given controller SPECs (default: its comparison set).

    Args:
        name: Scenario name.
        controllers: Controller SPECs (``twin.scenarios.controllers``).
        duration: Simulated time [s] (default: the scenario's).
        ideal: Override the scenario's ideal switch.
        seed: Seed of each run (unless ``values`` has a ``seed``).
        values: Parameter values (``twin.scenarios.parameters``), ``ctrl.*`` included.
        q_target: Elbow target override [rad] (step and position).
        z_target: Shoulder target override [rad] (position).
        progress: Called as ``progress(done, total, "NAME: CONTROLLER")`` [s] with the
            simulated time run so far of :func:`simulated_seconds`, once per simulated
            second and at the end of each controller's run.
        faults: Scheduled faults of every run (``twin.rig.faults``: text or ``Fault``).

    Raises:
        ValueError: Unknown scenario or controller, bad values, targets or faults (one line).
        ControllerError: A controller breaks the contract before its run starts.
    """
    scenario = get_scenario(name)
    specs = [parse_controller(c) for c in (controllers or scenario.controllers)]
    keys = [s.name for s in specs]
    for key in keys:
        if keys.count(key) > 1:
            raise ValueError(f"controller {key!r} is given twice (results are keyed by name)")
    targets = scenario.targets(q_target, z_target)
    values = dict(values or {})
    faults = as_faults(faults)
    check_ctrl_keywords(specs, scenario, values)
    for spec in specs:  # every controller is built once before any run: errors come first
        mine = values_for(spec, scenario, values)
        run = setup(scenario.plant_config(ideal=ideal), mine, seed, faults)
        spec.build(scenario.kind, run.ctrl)
    span = scenario.duration if duration is None else duration
    total = simulated_seconds(name, controllers, duration=duration, ideal=ideal, values=values)
    out, base = ScenarioRuns(name, {}), 0.0
    for spec in specs:
        note = f"{name}: {spec.name}"
        tick = None
        if progress is not None:
            tick = lambda done, _, b=base, n=note: progress(b + done, total, n)  # noqa: E731
        mine = values_for(spec, scenario, values)
        try:
            result, nominal, resolved = run_one(
                scenario,
                spec,
                values=mine,
                duration=span,
                ideal=ideal,
                seed=seed,
                targets=targets,
                progress=tick,
                faults=faults,
            )
        except PhysicsError as err:
            out.failure = RunFailure(spec.name, err)
            return out
        base += span * (2 if nominal is not None else 1)
        if progress is not None:
            progress(base, total, note)
        metrics = scenario_metrics(scenario, result, nominal, targets=resolved)
        out.runs[spec.name] = Run(name, spec.name, result, metrics, nominal)
    return out


def values_for(spec: ControllerSpec, scenario: Scenario, values: Mapping[str, Any]) -> dict:
    """The values for one controller: ``ctrl.*`` only where its constructor takes them."""
    return {
        k: v
        for k, v in values.items()
        if not is_ctrl(k) or spec.accepts(scenario.kind, k[len(CTRL_PREFIX) :])
    }


def check_ctrl_keywords(
    specs: Sequence[ControllerSpec], scenario: Scenario, names: Iterable[str]
) -> None:
    """Every ``ctrl.NAME`` must be a constructor keyword of at least one controller.

    Raises:
        ValueError: One that no controller takes, with their signatures.
    """
    for name in names:
        if is_ctrl(name) and not any(
            s.accepts(scenario.kind, name[len(CTRL_PREFIX) :]) for s in specs
        ):
            sigs = "; ".join(signature(s.factory(scenario.kind)) for s in specs)
            raise ValueError(
                f"parameter {name}: no controller of the run takes keyword "
                f"{name[len(CTRL_PREFIX) :]!r}; signatures: {sigs}"
            )
