"""The batched 2.9 kHz sample-and-hold loop: B variants in lock step on ``mujoco.batch``.

One control sample k (t_k = k / rate, counted in integers, no drift), for all variants at
once (numpy over the batch axis; no Python loop over variants inside a period):

1. ``rig.sample``: faults due at k start or end (their events go to the monitor), the
   true state into the frame, the sensors read it; the goal's reference at t_k into the
   frame (it is part of the observation and of the log);
2. brake commands (schedule or controller) start their latency; due switches apply;
3. the controller maps the observation to torques; ``rig.command`` sends them (delayed,
   or held on a missed sample, when the loop timing says so) through the D/A and computes
   the Sec IV disturbance torque (if on), both held over the period;
4. ``Batch.step`` advances every live variant ``substeps`` RK4 steps on both cores;
5. ``rig.after_step`` reads the brake torque and checks the brake's rating (a variant
   whose lock broke away steps the period again, slipping: ``twin.sim.restep``); the log
   records the frame, the monitor checks divergence and stop hits; a failed variant is
   frozen with its reason.

``mujoco.batch`` is bit-identical to a loop over one MjData per simulation at any thread
count, and everything else is element-wise, so a variant gives the same log in a batch as
alone (``twin.sim.simulate.simulate`` is this loop with B = 1).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Collection, Sequence
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twin.controllers.base import Observation
from twin.plant.arm import Arm, paper_arm, two_link
from twin.plant.config import PlantConfig
from twin.plant.mjcf import build_model
from twin.rig.disturbances import MotorResponse, RateNoise, TorquePulses, effect_generators
from twin.rig.faults import Fault
from twin.rig.frame import Event, Frame
from twin.rig.io import RigIO, StateViews
from twin.rig.layout import layout_of
from twin.rig.timing import TIME_EPS
from twin.sim.contract import (
    Bound,
    ControllerError,
    bind,
    read_only,
)
from twin.sim.control import ControllerFailed, ControlStep, raised
from twin.sim.goal import Goal
from twin.sim.heartbeat import watch
from twin.sim.log import Failure, Log, SimResult, StopHit
from twin.sim.monitor import RunMonitor
from twin.sim.period import Period
from twin.sim.restep import BatchRestep
from twin.sim.trace import capture, with_trace
from twin.sim.wiring import VIEW_FIELDS, wire_rig


@dataclasses.dataclass
class BatchResult:
    """Everything :func:`run_batch` computed, per variant.

    Attributes:
        log: (N, B) channels; ``log.lengths[i]`` samples are valid for variant i.
        events: Events per variant.
        dac_saturated, tach_saturated, limit_hits: Counts per variant, shape (B,).
        stop_hits: The shoulder's stop hits per variant.
        disturbance_capped: Samples with the Sec IV disturbance at its cap, shape (B,).
        final_state: (B, 2n) states (angles, rates; the paper's z, q, zd, qd) after the
            last step each variant took.
        failures: None or a :class:`Failure` per variant.
        mujoco_warnings: MuJoCo warning counts per variant (name -> count).
        configs: The plant configs.
        faults: The scheduled faults per variant.
        missed_samples: Samples whose D/A update was missed (overruns), shape (B,).
    """

    log: Log
    events: list[list[Event]]
    dac_saturated: np.ndarray
    tach_saturated: np.ndarray
    limit_hits: np.ndarray
    stop_hits: list[list[StopHit]]
    disturbance_capped: np.ndarray
    final_state: np.ndarray
    failures: list[Failure | None]
    mujoco_warnings: list[dict[str, int]]
    configs: list[PlantConfig]
    faults: list[tuple[Fault, ...]]
    missed_samples: np.ndarray


def models_for(configs: Sequence[PlantConfig], arm: Arm | None = None) -> list[mujoco.MjModel]:
    """One model of ``arm`` per variant (copies: each keeps its own brake lock angles)."""
    built: dict[PlantConfig, mujoco.MjModel] = {}
    out = []
    for c in configs:
        if c not in built:
            built[c] = build_model(c, arm=arm)
        out.append(copy.copy(built[c]))
    return out


@dataclasses.dataclass
class _Parts:
    """The wired components of one batched run."""

    batch: Any
    rig: RigIO
    monitor: RunMonitor
    frame: Frame
    log: Log
    obs: Observation
    view: Observation
    ctrl: Bound
    goal: Goal
    telemetry: list[tuple[np.ndarray, str]]
    shape: tuple[int, ...]
    period: Period
    control: ControlStep


def _wire(
    controller: Any,
    configs: Sequence[PlantConfig],
    models: list[mujoco.MjModel],
    n: int,
    seeds: Sequence[int],
    goal: Goal,
    channels: Collection[str] | None,
    nthread: int | None,
    faults: Sequence[Sequence[Fault]],
    timeout: float | None = None,
    arm: Arm | None = None,
) -> _Parts:
    """Builds the batch, the rig, the monitor, the frame, the log and the observation.

    The loop writes ``obs``; the controller is handed ``view``, the same memory through
    non-writeable views made here once (no per-sample cost).
    """
    size, arm = len(configs), arm or paper_arm()
    layout = layout_of(arm)
    ctrl = bind(controller, reserved={*layout.channels, *layout.flags}, timeout=timeout)
    batch = mjbatch.Batch(models[0], nsim=size, nthread=nthread or (1 if size == 1 else 2))
    batch.set_models(models)
    views = StateViews(*(batch.bind(k) for k in VIEW_FIELDS))
    effects = any(k.needed(configs) for k in (MotorResponse, RateNoise, TorquePulses))
    overruns = any(c.overrun_probability > 0 for c in configs)
    c0 = configs[0]
    rig = wire_rig(
        configs,
        models,
        views,
        batch.warning,
        lambda monitor: BatchRestep(batch, c0.substeps, monitor, c0.sample_rate_hz),
        rngs=[np.random.default_rng(s) for s in seeds],
        # a second stream per variant: the tachometer noise stays the same
        loop_rngs=[np.random.default_rng([s, 1]) for s in seeds] if overruns else None,
        effect_rngs=[effect_generators(s) for s in seeds] if effects else None,
        faults=faults,
        models_changed=lambda: batch.set_models(models),
        arm=arm,
    )
    frame = rig.frame
    log = Log(n, size, channels, layout)
    telemetry = [(log.add_channel(name), name) for name in ctrl.telemetry_names]
    period = Period(rig, goal.references(arm))
    obs = observation(arm, frame, goal, period.t)
    view = read_only(obs)
    control = ControlStep(ctrl, obs, view, frame, goal.two_step, telemetry, period.brakes)
    parts = (batch, rig.io, rig.monitor, frame, log, obs, view, ctrl, goal, telemetry)
    return _Parts(*parts, control.shape, period, control)


def observation(arm: Arm, frame: Frame, goal: Goal, t: np.ndarray) -> Observation:
    """The observation: (B, k) views of the frame's rows; the paper's fields on two-link arms.

    ``t`` is the period's (B,) time array (the observation's ``t``, written each sample).
    """
    m, n, r, ref, size = frame.meas, arm.n, arm.r, frame.ref, len(t)
    targets = goal.joint_targets(arm, size)
    general = {"theta": m[:n].T, "thetad": m[n:].T, "brakes": frame.brake.T}  # no copies
    general |= {"ref": ref[:r].T, "ref_rate": ref[r : 2 * r].T, "ref_acc": ref[2 * r :].T}
    general |= {"targets": targets}
    if not two_link(arm):
        paper = dict.fromkeys(("z", "q", "zd", "qd", "brake", "q_ref", "qd_ref", "qdd_ref"))
        paper |= {"q_target": None, "z_target": None}
        return Observation(t, **paper, phase=np.zeros(size), **general)
    z_target, q_target = targets[:, arm.motor_index[0]], targets[:, arm.passive_index[0]]
    return Observation(
        t, m[0], m[1], m[2], m[3], frame.brake[0], *ref, q_target, z_target,
        np.zeros(size), **general,
    )  # fmt: skip


def run_batch(
    *,
    controller: Any,
    configs: Sequence[PlantConfig],
    duration: float,
    initial_states: np.ndarray,
    brake_engaged: np.ndarray,
    brake_schedule: Sequence[tuple[float, bool]] = (),
    seeds: Sequence[int],
    arm: Arm | None = None,
    goal: Goal | None = None,
    models: Sequence[mujoco.MjModel] | None = None,
    nthread: int | None = None,
    channels: Collection[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
    faults: Sequence[Sequence[Fault]] | None = None,
    controller_timeout: float | None = None,
    heartbeat: Callable[[float, float], None] | None = None,
) -> BatchResult:
    """Runs B variants of the closed loop in lock step (arguments validated by the caller).

    Args:
        controller: A controller following ``twin.controllers.base`` (batched over B).
        configs: B plant configs with one sample rate and substep count.
        duration: Simulated time [s].
        initial_states: (B, 2n) initial angles then rates (the paper's: z, q, zd, qd).
        brake_engaged: (B,) or (nb, B) brake states at t = 0 (or'ed with the controller's
            ``elbow_locked_at_start``).
        brake_schedule: (time, engage) commands shared by all variants (every brake).
        seeds: B seeds, one ``numpy.random.Generator`` per variant.
        arm: The arm, one for the batch (default: the paper's, ``models/paper.toml``).
        goal: The scenario's reference and targets (default: none).
        models: B models compiled for the configs (default: built from the MJCF).
        nthread: Threads of the batch (default: 1 for one variant, else 2).
        channels: Log channels to keep (None: all).
        progress: Called as ``progress(simulated, total)`` once per simulated second.
        faults: B sequences of scheduled faults (``twin.rig.faults``; default none),
            validated by the caller (``twin.rig.faults.as_faults``).
        controller_timeout: Wall-time limit [s] per controller call (None: none); a call
            past it fails the run as the controller's failure.
        heartbeat: Called as ``heartbeat(simulated, total)`` about once per wall-clock
            second from a watcher thread (a run slowed by its controller shows life); it
            must be thread-safe.

    Raises:
        ControllerError: The controller breaks the contract, or raises, before the first
            physics step (its ``trace``: where, ``twin.sim.trace``).
    """
    rate = configs[0].sample_rate_hz
    n = round(duration * rate)
    models = [copy.copy(m) for m in models] if models is not None else models_for(configs, arm)
    faults = [tuple(f) for f in faults] if faults is not None else [()] * len(configs)
    if len(faults) != len(configs):
        raise ValueError(f"faults: one sequence per variant ({len(configs)}), got {len(faults)}")
    p = _wire(
        controller, configs, models, n, seeds, goal or Goal(), channels, nthread, faults,
        controller_timeout, arm,
    )  # fmt: skip
    p.rig.reset(initial_states, np.asarray(brake_engaged, bool) | p.ctrl.elbow_locked_at_start)
    try:
        controller.reset()
    except Exception as err:  # a user's reset may raise anything: its one line and frames
        line = f"controller {p.ctrl.name}: {raised(err, 'reset raised')}"
        raise with_trace(ControllerError(line), capture(err, controller)) from None
    schedule = sorted((float(t), bool(e)) for t, e in brake_schedule)
    try:
        with watch(p.view.t, n / rate, heartbeat):
            _loop(p, n, configs[0].substeps, schedule, progress)
    finally:  # the brake's hooks close a reference cycle around the batch: open it
        p.rig.brake.stepper = p.rig.brake.on_event = None
    return _result(p, n, configs, faults)


def _loop(
    p: _Parts,
    n: int,
    substeps: int,
    schedule: list[tuple[float, bool]],
    progress: Callable[[float, float], None] | None,
) -> None:
    """The samples: the rig's period (``twin.sim.period``) around the controller and the log."""
    rig, mon, batch, period = p.rig, p.monitor, p.batch, p.period
    rate, next_cmd, per_second, record = rig.rate, 0, round(rig.rate), p.log.record
    isfinite, finite = np.isfinite, np.zeros(p.shape, dtype=bool)
    all_finite = np.ones(p.shape, dtype=bool).tobytes()
    u_of = (lambda u: u) if len(p.shape) == 1 else (lambda u: u.T)  # (B, r) -> (r, B)
    for k in range(n):
        t = k / rate
        period.sample(k)
        while next_cmd < len(schedule) and schedule[next_cmd][0] <= t + TIME_EPS:
            rig.brake.command(t, schedule[next_cmd][1])
            next_cmd += 1
        try:
            u = p.control(k, t)
        except ControllerFailed as err:
            if k == 0:
                first = ControllerError(f"{err} (at the first sample)")
                raise with_trace(first, err.trace) from None
            mon.fail(mon.alive, t, f"{err} (sample {k})", k, err.trace)
            break
        # a bool buffer tested by its bytes: cheaper than any ufunc reduction or count
        if isfinite(u, out=finite).tobytes() != all_finite:  # a NaN or inf anywhere
            bad = ~finite if finite.ndim == 1 else ~finite.all(axis=1)
            mon.fail(bad, t, f"controller {p.ctrl.name} returned a non-finite torque", k)
        period.command(k, t, u_of(u))
        try:
            batch.step(ids=mon.ids, nstep=substeps)
        except mjbatch.SimulationError as err:
            bad = np.zeros(len(mon.alive), dtype=bool)
            bad[err.ids] = True
            mon.fail(bad, (k + 1) / rate, f"MuJoCo error: {batch.error(int(err.ids[0]))}", k + 1)
        period.finish(k)
        record(k, p.frame)
        if not mon.any_alive:
            break
        if progress is not None and (k + 1) % per_second == 0:
            progress((k + 1) / rate, n / rate)


def _result(
    p: _Parts, n: int, configs: Sequence[PlantConfig], faults: list[tuple[Fault, ...]]
) -> BatchResult:
    log, mon, rig = p.log, p.monitor, p.rig
    log.lengths[:] = np.where(mon.alive, n, mon.done)
    log.arrays["t"][:] = np.arange(n) / rig.rate
    log.length = int(log.lengths.max(initial=0))
    warnings = p.batch.warning[:, :, 1] - mon.warn_start
    return BatchResult(
        log=log,
        events=mon.events,
        dac_saturated=rig.dac.saturated.copy(),
        tach_saturated=rig.sensors.tach_saturated.copy(),
        limit_hits=mon.limit_hits,
        stop_hits=mon.finish(),
        disturbance_capped=rig.disturbance_capped.copy(),
        final_state=rig.state(),
        failures=mon.failures,
        mujoco_warnings=[
            {mujoco.mjtWarning(j).name: int(c) for j, c in enumerate(w) if c} for w in warnings
        ],
        configs=list(configs),
        faults=faults,
        missed_samples=rig.missed_samples.copy(),
    )


def variant_result(result: BatchResult, i: int) -> SimResult:
    """The :class:`twin.sim.log.SimResult` of variant ``i`` (its log as (N,) views)."""
    return SimResult(
        log=result.log.variant(i),
        events=result.events[i],
        dac_saturated=int(result.dac_saturated[i]),
        tach_saturated=int(result.tach_saturated[i]),
        limit_hits=int(result.limit_hits[i]),
        stop_hits=list(result.stop_hits[i]),
        disturbance_capped=int(result.disturbance_capped[i]),
        final_state=tuple(float(x) for x in result.final_state[i]),
        config=result.configs[i],
        mujoco_warnings=result.mujoco_warnings[i],
        faults=result.faults[i],
        missed_samples=int(result.missed_samples[i]),
    )
