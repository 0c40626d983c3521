"""Running a scenario for any controllers: :func:`run_scenario` and each run's METRICS.

One function assembles every run, :func:`run_variants`: B variants of one controller SPEC
(built-in or your own, built with its ``ctrl.*`` keywords), the plant from the scenario's
config and the parameter values, the goal from the scenario, one ``run_batch``, and the
metrics computed by the pure functions of ``twin.scenarios.metrics``; the payload scenario
runs every variant with its nominal twin for the error change.  ``twin run``
(:func:`run_scenario`) is a batch of one through it and a sweep's batch
(``twin.sweeps.run.run_group``) a batch of many, so a run equals its sweep variant.  A run
that fails is returned as a :class:`RunFailure` beside the runs that finished (nothing is
raised).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from twin.plant.arm import Arm, by_kind, paper_arm, two_link
from twin.plant.dynamics import elbow_inertia
from twin.plant.mjcf import arm_params, build_model
from twin.rig.faults import Fault, as_faults, fault_report
from twin.scenarios.arm_metrics import (
    channel,
    hold_errors,
    motion_metrics,
    position_success,
    q_errors,
)
from twin.scenarios.controllers import (
    ControllerSpec,
    check_unique,
    parse_controller,
    signature,
)
from twin.scenarios.metrics import (
    catch_metrics,
    error_change,
    stop_metrics,
    tracking_metrics,
)
from twin.scenarios.parameters import CTRL_PREFIX, RunSetup, is_ctrl, setup, stack
from twin.scenarios.registry import (
    POSITION_Q_TOL,
    POSITION_Z_TOL,
    Scenario,
    get_scenario,
)
from twin.sim.contract import bind
from twin.sim.engine import BatchResult, run_batch, variant_result
from twin.sim.goal import Goal
from twin.sim.log import Failure, PhysicsError, SimResult, joint_log
from twin.sim.simulate import check_duration, check_seed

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


def position_metrics(result: SimResult, targets: np.ndarray) -> dict[str, Any]:
    """Success, final errors and time to finish of a two-link position run (the paper's keys).

    The rule is :func:`twin.scenarios.arm_metrics.position_success`'s, every arm's.
    """
    log, arm = result.log, result.log.layout.arm
    metrics = tracking_metrics(log)
    tols = (POSITION_Q_TOL, POSITION_Z_TOL)
    rule = position_success(log, arm, targets, tols, len(result.stop_hits))
    q, z = arm.names[arm.passive_index[0]], arm.names[arm.motor_index[0]]
    metrics.update(
        {
            "success": rule["success"],
            "final_elbow_error_deg": rule[f"final_{q}_error_deg"],
            "final_shoulder_error_deg": rule[f"final_{z}_error_deg"],
            "time_s": rule["time_s"],
            "brake_events": brake_events(result),
        }
    )
    return metrics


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
    kinetic = config.of("brake_kinetic_ratio") * config.holding_torque()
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
    targets: np.ndarray | None = None,
) -> dict[str, Any]:
    """The METRICS block of one run on a two-link arm (and the payload scenario's twin).

    Errors are against the reference the engine logged (``q_ref``); ``targets`` [rad],
    (n,), are the run's final targets per joint (step, position; default none).
    """
    log = result.log
    targets = np.full(log.layout.arm.n, np.nan) if targets is None else targets
    if scenario.kind == "position":
        metrics = position_metrics(result, targets)
    else:
        metrics = tracking_metrics(log)
    if scenario.kind == "step":
        metrics["hold_error_deg"] = hold_errors(log, log.layout.arm, targets)
    if scenario.kind == "open-loop":  # no reference: how far the coupling swung the elbow
        q = log.q
        metrics["elbow_range_deg"] = [math.degrees(float(q.min())), math.degrees(float(q.max()))]
        metrics["brake_events"] = brake_events(result)
    if scenario.kind == "catch":
        metrics.update(brake_catch_metrics(result))
    common_metrics(metrics, result)
    if nominal is not None:
        err, base = log.q - log.q_ref, nominal.log.q - nominal.log.q_ref
        metrics["error_change_deg"] = math.degrees(error_change(err, base))
        metrics["nominal_rms_error_deg"] = tracking_metrics(nominal.log)["rms_error_deg"]
        metrics["payload_mass_kg"] = result.config.payload_mass
    return metrics


def common_metrics(metrics: dict[str, Any], result: SimResult) -> None:
    """Adds what every run reports: stop hits, the disturbance's cap, faults, overruns."""
    metrics["limit_hits"] = result.limit_hits  # the old name of stop_hits, kept (docs/changes.md)
    metrics.update(stop_metrics(result.stop_hits))
    if result.config is not None and result.config.uncertainty:
        metrics["disturbance_capped_samples"] = result.disturbance_capped
    if result.faults:  # only runs with faults: the paper's runs keep their JSON
        metrics["faults"] = fault_report(result.faults, result.events)
    overruns = result.config is not None and result.config.overrun_probability > 0
    if overruns or any(f.name == "loop_overrun" for f in result.faults):
        metrics["missed_samples"] = result.missed_samples


#: The log channels the metrics read (a sweep keeps only these; a ``twin run`` keeps all).
METRIC_CHANNELS = (
    "q",
    "qd",
    "z",
    "q_ref",
    "u_applied",
    "brake",
    "brake_slip",
    "brake_torque",
    "dac_saturated",
    "tach_saturated",
)


@dataclasses.dataclass
class Outcome:
    """One variant of :func:`run_variants`: its runs, and its metrics or why it failed.

    Attributes:
        result: The run (the payload scenario: with its payload).
        nominal: The payload scenario's nominal twin (same values, payload 0), else None.
        metrics: :func:`scenario_metrics` of the run; empty if it failed.
        failure: Why the run (or its nominal twin, if the run finished) failed, or None.
        failed: The result that failed (its log up to the failure), or None.
    """

    result: SimResult
    nominal: SimResult | None
    metrics: dict[str, Any]
    failure: Failure | None = None
    failed: SimResult | None = None

    @property
    def error(self) -> PhysicsError | None:
        """The failure as a :class:`PhysicsError` keeping the failed run's log, or None."""
        if self.failure is None or self.failed is None:
            return None
        f = self.failure
        return PhysicsError(f.reason, f.t, f.state, self.failed, f.trace)


def run_variants(
    scenario: Scenario,
    spec: ControllerSpec,
    values: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    *,
    duration: float,
    ideal: bool | None = None,
    faults: Sequence[Fault | str] = (),
    targets: np.ndarray | None = None,
    channels: Collection[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
    controller_timeout: float | None = None,
    heartbeat: Callable[[float, float], None] | None = None,
    arm: Arm | None = None,
) -> list[Outcome]:
    """Runs B variants of one controller on a scenario as one batch: the one assembly of a run.

    ``twin run`` (:func:`run_scenario`, B = 1) and a sweep's batch
    (``twin.sweeps.run.run_group``) both run here, so a run and the same sweep variant
    have the same metrics, keys and values.  Each variant's plant, initial state, seed,
    faults and ``ctrl.*`` keywords come from its values (``twin.scenarios.parameters.setup``);
    the payload scenario runs every variant with its nominal twin (the same values with
    payload 0) in the same batch, at any payload, 0 included (the error change is then 0).

    Args:
        scenario: The scenario.
        spec: The controller (built once for the batch, its keywords stacked).
        values: Each variant's parameter values (``values_for`` the controller).
        seeds: Each variant's seed, unless its values have a ``seed``.
        duration: Simulated time [s].
        ideal: Override the scenario's ideal switch.
        faults: Scheduled faults of every variant, ``Fault`` or text (the ``fault``
            parameter adds one).
        targets: Every joint's final target [rad], (n,) base outwards (default: the
            scenario's, ``Scenario.joint_targets``).
        channels: Log channels to keep (None: all; a sweep keeps :data:`METRIC_CHANNELS`).
        progress: ``progress(simulated, total)`` [s], the engine's, once per simulated second.
        controller_timeout: Wall-time limit [s] per controller call (None: none).
        heartbeat: The engine's thread-safe ``heartbeat(simulated, total)``, about once
            per wall-clock second (``twin.sim.heartbeat``).
        arm: The arm (default: the paper's).  On another arm the built-ins are Sec III's
            multi-input laws (``ControllerSpec.for_arm``), the state is :func:`arm_state`,
            a controller taking ``motors`` gets the arm's motor count and one taking
            ``arm`` the description.

    Raises:
        ValueError: Bad duration, seed, parameter values or controller keywords, or a
            scenario the arm cannot run (one line).
        ControllerError: The controller breaks the contract before the first step.
    """
    arm = arm or paper_arm()
    runs = setups(scenario, values, seeds, duration=duration, ideal=ideal, faults=faults, arm=arm)
    first, where = distinct_runs(runs)  # a run given twice is simulated once (same bits)
    a = _assembly(scenario, spec, [runs[i] for i in first], targets, arm)
    batch = run_batch(
        controller=a.controller,
        configs=[r.config for r in a.runs],
        duration=duration,
        initial_states=a.states,
        brake_engaged=np.zeros(len(a.runs), dtype=bool),
        brake_schedule=scenario.brake_schedule,
        seeds=[r.seed for r in a.runs],
        goal=a.goal,
        channels=channels,
        faults=[r.faults for r in a.runs],
        progress=progress,
        controller_timeout=controller_timeout,
        heartbeat=heartbeat,
        arm=a.arm,
    )
    joint_targets = a.goal.joint_targets(a.arm, len(a.runs))
    n = len(first)
    twin_of = n if scenario.payload else None
    done = [_outcome(scenario, batch, j, twin_of, joint_targets[j]) for j in range(n)]
    return done if n == len(runs) else [dataclasses.replace(done[k]) for k in where]


def setups(
    scenario: Scenario,
    values: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    *,
    duration: float,
    ideal: bool | None = None,
    faults: Sequence[Fault | str] = (),
    arm: Arm | None = None,
) -> list[RunSetup]:
    """Checks a batch's scenario, duration and seeds on the arm; each variant's setup.

    Arguments as :func:`run_variants`'.

    Raises:
        ValueError: A scenario the arm cannot run, a bad duration, seed or value (one line).
    """
    arm = arm or paper_arm()
    check_arm(scenario, arm)
    base = scenario.plant_config(ideal=ideal, arm=arm)
    check_duration(duration, base.sample_rate_hz)
    scenario.check_reference(arm, duration)
    for seed in seeds:
        check_seed(seed)
    return [
        setup(base, v, s, faults, scenario.initial_state)
        for v, s in zip(values, seeds, strict=True)
    ]


def distinct_runs(runs: Sequence[RunSetup]) -> tuple[list[int], list[int]]:
    """The first of each distinct run, and for every run the position of its first.

    Two runs are the same when their setups are (plant config, initial state, seed,
    controller keywords, faults; compared by ``repr``, which tells every float's bits apart
    but a NaN's): the engine's variants are independent of each other and of the batch
    they are in, so the same setup gives the same bits.  A scorecard's quick battery has
    ten such repeats in 48 runs (every criterion's nominal level).

    Returns:
        ``(first, where)``: indices into ``runs`` of each distinct run's first, in order;
        for each run, its distinct run's position in ``first``.
    """
    seen: dict[str, int] = {}
    first, where = [], []
    for i, run in enumerate(runs):
        key = repr(run)
        if key not in seen:
            seen[key] = len(first)
            first.append(i)
        where.append(seen[key])
    return first, where


@dataclasses.dataclass(frozen=True)
class Assembly:
    """What a batch of a scenario runs on, before it runs (:func:`assemble`).

    Attributes:
        arm: The arm.
        runs: Each variant's setup (the payload scenario: then each one's nominal twin).
        controller: The controller, built once for the batch.
        states: (B, 2n) initial states (angles, then rates).
        goal: The scenario's goal (references and targets).
    """

    arm: Arm
    runs: list[RunSetup]
    controller: Any
    states: np.ndarray
    goal: Goal


def assemble(
    scenario: Scenario,
    spec: ControllerSpec,
    values: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    *,
    duration: float,
    ideal: bool | None = None,
    faults: Sequence[Fault | str] = (),
    targets: np.ndarray | None = None,
    arm: Arm | None = None,
) -> Assembly:
    """Checks a batch's inputs and builds its plants, states, controller and goal.

    :func:`run_variants` runs the result; the software-in-the-loop server and client
    (``twin.sil``) assemble the same run, each for its side of the wire.  Arguments as
    :func:`run_variants`'.

    Raises:
        ValueError: Bad duration, seed, parameter values or controller keywords, or a
            scenario the arm cannot run (one line).
    """
    arm = arm or paper_arm()
    runs = setups(scenario, values, seeds, duration=duration, ideal=ideal, faults=faults, arm=arm)
    return _assembly(scenario, spec, runs, targets, arm)


def _assembly(
    scenario: Scenario,
    spec: ControllerSpec,
    runs: list[RunSetup],
    targets: np.ndarray | None,
    arm: Arm,
) -> Assembly:
    """The :class:`Assembly` of checked setups (:func:`setups`): twins, controller, goal."""
    spec = spec.for_arm(arm)
    if scenario.payload:  # each variant's nominal twin: its values with payload 0
        runs = [
            *runs,
            *(dataclasses.replace(r, config=r.config.replace(payload_mass=0.0)) for r in runs),
        ]
    keywords = {k: stack([r.ctrl[k] for r in runs]) for k in runs[0].ctrl}
    if arm.r != 1 and spec.accepts(scenario.kind, "motors"):
        keywords["motors"] = arm.r
    controller = spec.build(scenario.kind, keywords)
    states = np.array([arm_state(arm, r.initial_state) for r in runs])
    targets = scenario.joint_targets(arm) if targets is None else targets
    locked = bind(controller).elbow_locked_at_start
    goal = scenario.goal(arm, states[:, : arm.n], targets, locked=locked)
    return Assembly(arm, runs, controller, states, goal)


def check_arm(scenario: Scenario, arm: Arm) -> None:
    """Refuses a scenario the arm cannot run: positioning needs a brake on every passive joint.

    Raises:
        ValueError: ``scenario 'position' locks every passive joint: ...`` (one line).
    """
    free = [arm.names[i] for i in arm.passive_index if i not in arm.brake_index]
    if scenario.kind == "position" and free:
        raise ValueError(
            f"scenario {scenario.name!r} locks every passive joint, and arm {arm.name!r} has "
            f"no brake on {', '.join(free)}"
        )


def arm_state(arm: Arm, state: Sequence[float]) -> np.ndarray:
    """A scenario's (z, q, zd, qd) as the arm's (2n,) state (the paper's arm: itself).

    Every motor joint takes z's angle and rate, every passive joint q's.
    """
    z, q, zd, qd = state
    return np.array([*by_kind(arm, z, q), *by_kind(arm, zd, qd)], dtype=float)


def _outcome(
    scenario: Scenario,
    batch: BatchResult,
    j: int,
    n: int | None,
    targets: np.ndarray,
) -> Outcome:
    """Variant ``j`` of a batch, with its nominal twin at ``j + n`` (None: no twin).

    ``targets``: the variant's final target per joint [rad], (n,).
    """
    result = variant_result(batch, j)
    nominal = None if n is None else variant_result(batch, j + n)
    if batch.failures[j] is not None:
        return Outcome(result, nominal, {}, batch.failures[j], result)
    if nominal is not None and batch.failures[j + n] is not None:
        return Outcome(result, nominal, {}, batch.failures[j + n], nominal)
    arm = result.log.layout.arm
    if not two_link(arm):
        return Outcome(result, nominal, arm_metrics(scenario, result, nominal, targets))
    return Outcome(result, nominal, scenario_metrics(scenario, result, nominal, targets=targets))


def arm_metrics(
    scenario: Scenario,
    result: SimResult,
    nominal: SimResult | None = None,
    targets: np.ndarray | None = None,
) -> dict[str, Any]:
    """The METRICS block of a run on an arm that is not of the paper's two-link kind.

    Closed-loop kinds: per joint of q and overall (``twin.scenarios.arm_metrics``), the
    step's ``hold_error_deg``, the position's success per joint; ``coupling``: each
    passive joint's range [deg] and the brake events; ``brake-catch``:
    :func:`twin.scenarios.metrics.catch_metrics` of each brake (``brakes``: joint ->
    metrics); all: the stop hits of every joint, and the payload's error change.
    """
    log, arm = result.log, result.log.layout.arm
    targets = np.full(arm.n, np.nan) if targets is None else targets
    metrics: dict[str, Any] = {"arm": arm.name}
    if scenario.kind in ("tracking", "step", "position"):
        metrics.update(motion_metrics(log, arm))
    if scenario.kind == "step":
        metrics["hold_error_deg"] = hold_errors(log, arm, targets)
    if scenario.kind == "position":
        tols = (POSITION_Q_TOL, POSITION_Z_TOL)
        metrics.update(position_success(log, arm, targets, tols, len(result.stop_hits)))
        metrics["brake_events"] = brake_events(result)
    if scenario.kind == "open-loop":
        for i in arm.passive_index:
            x = channel(log, arm.symbols[i])
            span = [math.degrees(float(x.min())), math.degrees(float(x.max()))]
            metrics[f"{arm.names[i]}_range_deg"] = span
        metrics["brake_events"] = brake_events(result)
    if scenario.kind == "catch":
        metrics["brakes"] = {
            arm.names[j]: catch_metrics(joint_log(log, j)) for j in arm.brake_index
        }
        metrics["brake_slips"] = len(result.events_of("brake_slip"))
        metrics["brake_holds"] = len(result.events_of("brake_hold"))
    common_metrics(metrics, result)
    if nominal is not None:
        base = arm_metrics(scenario, nominal)
        err = np.array(list(q_errors(log, arm).values()))
        nominal_err = np.array(list(q_errors(nominal.log, arm).values()))
        metrics["error_change_deg"] = math.degrees(error_change(err.ravel(), nominal_err.ravel()))
        metrics["nominal_rms_error_deg"] = base["rms_error_deg"]
        metrics["payload_mass_kg"] = result.config.payload_mass
    return metrics


def simulated_seconds(
    name: str, controllers: Sequence[str] | None = None, *, duration: float | None = None
) -> float:
    """The simulated time [s] :func:`run_scenario` runs: its progress total.

    Each controller's batch lasts the duration (the payload scenario's nominal twin runs in
    the same batch, in lock step).
    """
    scenario = get_scenario(name)
    span = scenario.duration if duration is None else duration
    return span * len(controllers or scenario.controllers)


def run_scenario(
    name: str,
    controllers: Sequence[str | ControllerSpec] | None = None,
    *,
    duration: float | None = None,
    ideal: bool | None = None,
    seed: int = 0,
    values: Mapping[str, Any] | None = None,
    q_target: float | None = None,
    z_target: float | None = None,
    progress: Progress | None = None,
    faults: Sequence[Fault | str] = (),
    controller_timeout: float | None = None,
    heartbeat: bool = False,
    arm: Arm | None = None,
    targets: Mapping[str, float] | None = None,
) -> ScenarioRuns:
    """Runs a scenario for the given controller SPECs (default: its comparison set).

    Each controller's run is a batch of one through :func:`run_variants`, the sweep's
    assembly (the payload scenario: with its nominal twin, at any payload).

    Args:
        name: Scenario name.
        controllers: Controller SPECs (``twin.scenarios.controllers``).
        duration: Simulated time [s] (default: the scenario's).
        ideal: Override the scenario's ideal switch.
        seed: Seed of each run (unless ``values`` has a ``seed``).
        values: Parameter values (``twin.scenarios.parameters``), ``ctrl.*`` included.
        q_target: The paper's elbow target [rad]: ``targets`` of the first passive joint.
        z_target: The paper's shoulder target [rad]: ``targets`` of the first steering joint.
        progress: Called as ``progress(done, total, "NAME: CONTROLLER")`` [s] with the
            simulated time run so far of :func:`simulated_seconds`, once per simulated
            second and at the end of each controller's run.
        faults: Scheduled faults of every run (``twin.rig.faults``: text or ``Fault``).
        controller_timeout: Wall-time limit [s] per controller call (None: none); a call
            past it fails the run as the controller's failure.
        heartbeat: ``progress`` is thread-safe: call it also about once per wall-clock
            second from a watcher thread (a run slowed by its controller shows life).
        arm: The arm (default: the paper's; :func:`run_variants`).
        targets: Final targets [rad] by joint name (step: the joints of q; position: any
            joint), over the scenario's defaults (``Scenario.joint_targets``).

    Raises:
        ValueError: Unknown scenario or controller, bad values, targets or faults (one line).
        ControllerError: A controller breaks the contract before its run starts.
    """
    scenario, arm = get_scenario(name), arm or paper_arm()
    given_specs = controllers or scenario.controllers
    specs = [_spec(c).for_arm(arm) for c in given_specs]
    given = named_targets(arm, targets, q_target, z_target)
    joint_targets = scenario.joint_targets(arm, given)
    values, faults = dict(values or {}), as_faults(faults, arm)
    check_controllers(specs, scenario, values, ideal=ideal, faults=faults)
    span = scenario.duration if duration is None else duration
    total = simulated_seconds(name, controllers, duration=duration)
    out = ScenarioRuns(name, {})
    for i, spec in enumerate(specs):
        note, base = f"{name}: {spec.name}", i * span
        tick = None
        if progress is not None:
            tick = lambda done, _, b=base, n=note: progress(b + done, total, n)  # noqa: E731
        mine = values_for(spec, scenario, values)
        kwargs = dict(ideal=ideal, faults=faults, targets=joint_targets, progress=tick)
        kwargs.update(controller_timeout=controller_timeout, heartbeat=tick if heartbeat else None)
        kwargs.update(arm=arm)
        (run,) = run_variants(scenario, spec, [mine], [seed], duration=span, **kwargs)
        if run.error is not None:
            out.failure = RunFailure(spec.name, run.error)
            return out
        if progress is not None:
            progress(base + span, total, note)
        out.runs[spec.name] = Run(name, spec.name, run.result, run.metrics, run.nominal)
    return out


def _spec(controller: str | ControllerSpec) -> ControllerSpec:
    """A SPEC's :class:`ControllerSpec` (a spec object, e.g. ``twin.sil``'s remote, as given)."""
    return controller if isinstance(controller, ControllerSpec) else parse_controller(controller)


def named_targets(
    arm: Arm,
    targets: Mapping[str, float] | None,
    q_target: float | None = None,
    z_target: float | None = None,
) -> dict[str, float]:
    """The targets by joint name, the paper's shorthand q*, z* folded in.

    Raises:
        ValueError: An unknown joint, or a joint given twice (one line).
    """
    out = dict(targets or {})
    for name in out:
        if name not in arm.names:
            raise ValueError(f"target {name}: unknown joint; arm {arm.name!r} has "
                             f"{', '.join(arm.names)}")  # fmt: skip
    short = ((q_target, arm.passive_index[0]), (z_target, arm.steer_index[0]))
    for value, i in short:
        if value is not None:
            if arm.names[i] in out:
                raise ValueError(f"target {arm.names[i]} is given twice")
            out[arm.names[i]] = value
    return out


def check_controllers(
    specs: Sequence[ControllerSpec],
    scenario: Scenario,
    values: Mapping[str, Any],
    *,
    ideal: bool | None = None,
    faults: Sequence[Fault] = (),
) -> None:
    """Builds every controller once with its values, before any run: errors come first.

    Raises:
        ValueError: A controller given twice, a ``ctrl.*`` keyword no controller takes, bad
            values, or a constructor that refuses its keywords (one line).
    """
    check_unique(specs)
    check_ctrl_keywords(specs, scenario, values)
    for spec in specs:
        mine = values_for(spec, scenario, values)
        base = scenario.plant_config(ideal=ideal, arm=spec.arm)
        run = setup(base, mine, 0, faults, scenario.initial_state)
        spec.build(scenario.kind, run.ctrl)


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
