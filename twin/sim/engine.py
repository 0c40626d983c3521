"""The batched 2.9 kHz sample-and-hold loop: B variants in lock step on ``mujoco.batch``.

Every control sample k (t_k = k / rate, counted in integers, no drift), for all variants
at once (numpy over the batch axis; no Python loop over variants inside a period):

1. read the true states, sample the sensors (encoders, tachometer, velocity filter);
2. brake commands (schedule or controller) start their latency; due switches apply;
3. the controller maps the observations to torques; the D/A quantizes/saturates them;
4. the Sec IV uncertainty torque (if on) is computed from the state at t_k and held;
5. ``Batch.step`` advances every live variant ``substeps`` RK4 steps on both cores;
6. brake torques, limit hits and divergence are checked; a failed variant is frozen and
   recorded with its reason, the others go on.

``mujoco.batch`` is bit-identical to a loop over one MjData per simulation at any thread
count, and everything else is element-wise, so a variant gives the same log in a batch as
alone (``twin.simulate`` is this loop with B = 1).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Collection, Sequence
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twin.controllers.base import Controller, Observation
from twin.plant.config import PlantConfig
from twin.plant.mjcf import arm_params, build_model, resolve
from twin.plant.params import stack_params
from twin.rig.actuator import CommandPath
from twin.rig.brake import Brake
from twin.rig.sensors import Sensors
from twin.rig.uncertainty import uncertainty_torque
from twin.sim.log import CHANNELS, Event, Log

MAX_RATE = 1.0e3  # rad/s; a joint faster than this is taken as diverged
EPISODE_GAP = 29  # samples (10 ms) without saturation that end a saturation episode
BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


@dataclasses.dataclass
class Failure:
    """Why and when a variant stopped: sample time [s], reason, state (z, q, zd, qd)."""

    t: float
    reason: str
    state: tuple[float, float, float, float]


@dataclasses.dataclass
class BatchResult:
    """Everything :func:`run_batch` computed, per variant.

    Attributes:
        log: (N, B) channels; ``log.lengths[i]`` samples are valid for variant i.
        events: Events per variant.
        dac_saturated, tach_saturated, limit_hits: Counts per variant, shape (B,).
        final_state: (B, 4) states (z, q, zd, qd) after the last step each variant took.
        failures: None or a :class:`Failure` per variant.
        mujoco_warnings: MuJoCo warning counts per variant (name -> count).
        configs: The plant configs.
    """

    log: Log
    events: list[list[Event]]
    dac_saturated: np.ndarray
    tach_saturated: np.ndarray
    limit_hits: np.ndarray
    final_state: np.ndarray
    failures: list[Failure | None]
    mujoco_warnings: list[dict[str, int]]
    configs: list[PlantConfig]


def models_for(configs: Sequence[PlantConfig]) -> list[mujoco.MjModel]:
    """One model per variant (copies: each keeps its own brake lock angle)."""
    built: dict[PlantConfig, mujoco.MjModel] = {}
    out = []
    for c in configs:
        if c not in built:
            built[c] = build_model(c)
        out.append(copy.copy(built[c]))
    return out


def run_batch(
    *,
    controller: Controller,
    configs: Sequence[PlantConfig],
    duration: float,
    initial_states: np.ndarray,
    brake_engaged: np.ndarray,
    brake_schedule: Sequence[tuple[float, bool]] = (),
    seeds: Sequence[int],
    models: Sequence[mujoco.MjModel] | None = None,
    nthread: int | None = None,
    channels: Collection[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> BatchResult:
    """Runs B variants of the closed loop in lock step (arguments validated by the caller).

    Args:
        controller: Batched torque law (``twin.controllers.base``), optionally ``brake_command``.
        configs: B plant configs with one sample rate and substep count.
        duration: Simulated time [s].
        initial_states: (B, 4) initial (z, q, zd, qd).
        brake_engaged: (B,) brake state at t = 0.
        brake_schedule: (time, engage) commands shared by all variants.
        seeds: B seeds, one ``numpy.random.Generator`` per variant.
        models: B models compiled for the configs (default: built from the MJCF).
        nthread: Threads of the batch (default: 1 for one variant, else 2).
        channels: Log channels to keep (None: all).
        progress: Called as ``progress(simulated, total)`` once per simulated second.
    """
    cfg0 = configs[0]
    size, rate, substeps = len(configs), cfg0.sample_rate_hz, cfg0.substeps
    n = round(duration * rate)
    models = [copy.copy(m) for m in models] if models is not None else models_for(configs)
    h = resolve(models[0])
    batch = mjbatch.Batch(models[0], nsim=size, nthread=nthread or (1 if size == 1 else 2))
    batch.set_models(models)
    qpos, qvel, ctrl = batch.bind("qpos"), batch.bind("qvel"), batch.bind("ctrl")
    qfrc, eq_active = batch.bind("qfrc_applied"), batch.bind("eq_active")
    qfrc_con = batch.bind("qfrc_constraint")
    qpos[:, h.z_qpos], qpos[:, h.q_qpos] = initial_states[:, 0], initial_states[:, 1]
    qvel[:, h.z_dof], qvel[:, h.q_dof] = initial_states[:, 2], initial_states[:, 3]

    # brake state and saturation flags live in one (3, B) frame: logged with one copy
    flag_frame = np.zeros((3, size), dtype=bool)
    sensors = Sensors(configs, [np.random.default_rng(s) for s in seeds], saturated=flag_frame[2])
    sensors.reset(initial_states[:, 1], initial_states[:, 3])
    gear = np.array([resolve(m).gear for m in models])
    dac = CommandPath(
        configs, np.array([resolve(m).torque_max for m in models]), saturated=flag_frame[1]
    )
    brake = Brake(
        models,
        qpos,
        eq_active,
        h,
        [c.engage_latency for c in configs],
        [c.release_latency for c in configs],
        lambda: batch.set_models(models),
        engaged=flag_frame[0],
    )
    brake.set(brake_engaged)
    controller.reset()
    brake_policy = getattr(controller, "brake_command", None)
    uncertain = np.array([c.uncertainty for c in configs])
    any_uncertain = bool(uncertain.any())
    if any_uncertain:
        plant = stack_params([arm_params(m) for m in models])
        amp_f = np.array([c.uncertainty_f for c in configs]) * uncertain
        amp_b = np.array([c.uncertainty_b for c in configs]) * uncertain
        freq = np.array([c.uncertainty_hz for c in configs])

    log = Log(n, size, channels)
    a = log.arrays
    # One frame per sample: every float channel, written in place by its producer (sensors,
    # D/A, uncertainty, brake) and copied into the log with one call.
    frame = np.zeros((len(CHANNELS) - 1, size))
    row_of = {name: j for j, name in enumerate(k for k in CHANNELS if k != "t")}
    meas = frame[row_of["z_meas"] : row_of["qd_meas"] + 1]
    true = frame[row_of["z"] : row_of["qd"] + 1]
    u_cmd, applied = frame[row_of["u_cmd"]], frame[row_of["u_applied"]]
    tau, hold = frame[row_of["tau_dist"]], frame[row_of["brake_torque"]]
    keep_rows = np.array([row_of[k] for k in log.floats], dtype=np.intp)
    all_rows = len(keep_rows) == len(frame)
    # the controller reads the sensor buffers and the brake state in place (no copies)
    obs = Observation(np.zeros(size), meas[0], meas[1], meas[2], meas[3], brake.engaged)
    zcol, qcol = qpos[:, h.z_qpos], qpos[:, h.q_qpos]
    zdcol, qdcol = qvel[:, h.z_dof], qvel[:, h.q_dof]
    ctrl_col, qfrc_col, hold_col = ctrl[:, h.motor], qfrc[:, h.z_dof], qfrc_con[:, h.q_dof]
    ordered = (h.z_qpos, h.q_qpos, h.z_dof, h.q_dof) == (0, 1, 0, 1)  # copy (B, 2) at once
    finite, okbuf, hit = (np.zeros(size, dtype=bool) for _ in range(3))
    vbuf, lbuf = np.zeros_like(qvel), np.zeros(size)
    okv = np.zeros(qvel.shape, dtype=bool)
    events: list[list[Event]] = [[] for _ in range(size)]
    failures: list[Failure | None] = [None] * size
    alive = np.ones(size, dtype=bool)
    ids: np.ndarray | None = None  # None: step all
    mid, half = 0.5 * (h.z_range[0] + h.z_range[1]), 0.5 * (h.z_range[1] - h.z_range[0])
    at_limit = np.zeros(size, dtype=bool)
    limit_hits = np.zeros(size, dtype=np.int64)
    last_dac = np.full(size, -EPISODE_GAP - 1)
    last_tach = np.full(size, -EPISODE_GAP - 1)
    warn_view = batch.warning[:, BAD_QACC, 1]
    warn0 = warn_view.copy()
    warn_sum = warn0.sum()
    warn_start = batch.warning[:, :, 1].copy()
    any_at_limit = False
    schedule = sorted((float(t), bool(e)) for t, e in brake_schedule)
    next_cmd, telemetry = 0, []
    dac_sat, tach_sat = flag_frame[1], flag_frame[2]
    flag_rows = np.array(
        [("brake", "dac_saturated", "tach_saturated").index(k) for k in log.flags], dtype=np.intp
    )
    per_second = round(rate)

    def fail(mask: np.ndarray, t: float, reason: str, done: int) -> None:
        nonlocal ids
        for i in np.flatnonzero(mask & alive):
            failures[i] = Failure(
                t, reason, (float(zcol[i]), float(qcol[i]), float(zdcol[i]), float(qdcol[i]))
            )
            log.lengths[i] = done
        alive[mask] = False
        ids = np.flatnonzero(alive)

    for k in range(n):
        t = k / rate
        if ordered:
            np.copyto(true[0:2], qpos.T)
            np.copyto(true[2:4], qvel.T)
        else:
            true[0], true[1], true[2], true[3] = zcol, qcol, zdcol, qdcol
        sensors.read(k, true, meas)
        while next_cmd < len(schedule) and schedule[next_cmd][0] <= t + 1e-12:
            brake.command(t, schedule[next_cmd][1])
            next_cmd += 1
        obs.t[:] = t
        if brake_policy is not None:
            brake.command(t, brake_policy(obs))
        switched = brake.update(t)
        if switched is not None:
            for i in np.flatnonzero(switched & alive):
                kind = "brake_engage" if brake.engaged[i] else "brake_release"
                events[i].append(Event(t, kind, f"passive at {qcol[i]:.6f} rad"))
        u = controller(obs)
        if k == 0:
            tele = getattr(controller, "telemetry", {})
            telemetry = [
                (log.add_channel(name if name not in a else f"ctrl_{name}"), name) for name in tele
            ]
        if not math.isfinite(u.sum()):  # a NaN or inf anywhere makes the sum non-finite
            np.isfinite(u, out=finite)
            fail(~finite, t, "controller returned a non-finite torque", k)
        np.copyto(u_cmd, u)
        if ids is not None:
            u_cmd[~alive] = 0.0
        dac.apply(u_cmd, applied)
        np.divide(applied, gear, out=ctrl_col)
        if any_uncertain:
            tau[:] = uncertainty_torque(plant, t, qcol, zdcol, qdcol, applied, amp_f, amp_b, freq)
            tau[brake.engaged] = 0.0
            qfrc_col[:] = tau
        if telemetry:  # looked up every sample: a controller may rebind its arrays
            tele = controller.telemetry
            for row, name in telemetry:
                row[k] = tele[name]
        if dac_sat.any():
            for i in np.flatnonzero(dac_sat & (k - last_dac > EPISODE_GAP) & alive):
                events[i].append(Event(t, "dac_saturation", f"command {u_cmd[i]:.3f}"))
            last_dac[dac_sat] = k
        if tach_sat.any():
            for i in np.flatnonzero(tach_sat & (k - last_tach > EPISODE_GAP) & alive):
                events[i].append(Event(t, "tach_saturation", f"active rate {zdcol[i]:.3f}"))
            last_tach[tach_sat] = k
        try:
            batch.step(ids=ids, nstep=substeps)
        except mjbatch.SimulationError as err:
            bad = np.zeros(size, dtype=bool)
            bad[err.ids] = True
            fail(bad, t + 1 / rate, f"MuJoCo error: {batch.error(int(err.ids[0]))}", k + 1)
        np.multiply(hold_col, brake.engaged, out=hold)
        if all_rows:
            log.block[k] = frame
        else:
            np.take(frame, keep_rows, axis=0, out=log.block[k])
        np.take(flag_frame, flag_rows, axis=0, out=log.flag_block[k])
        # divergence: a rate beyond MAX_RATE or NaN (the max is then NaN), or a bad qacc
        fastest = np.abs(qvel, out=vbuf).max()
        if not fastest < MAX_RATE or warn_view.sum() != warn_sum:
            np.less(vbuf, MAX_RATE, out=okv)
            np.logical_and.reduce(okv, axis=1, out=okbuf)
            okbuf &= warn_view == warn0
            if not okbuf[alive].all():
                fail(~okbuf, t + 1 / rate, "simulation diverged", k + 1)
            warn0[:] = warn_view
            warn_sum = warn_view.sum()
        if np.abs(np.subtract(zcol, mid, out=lbuf), out=lbuf).max() > half or any_at_limit:
            np.greater(lbuf, half, out=hit)
            new = hit & ~at_limit & alive
            limit_hits += new
            for i in np.flatnonzero(new):
                events[i].append(
                    Event(t + 1 / rate, "limit_hit", f"active at {math.degrees(zcol[i]):.2f} deg")
                )
            at_limit[:] = hit
            any_at_limit = bool(hit.any())
        if progress is not None and (k + 1) % per_second == 0:
            progress((k + 1) / rate, n / rate)

    log.lengths[alive] = n
    a["t"][:] = np.arange(n) / rate
    log.length = int(log.lengths.max(initial=0))
    warnings = batch.warning[:, :, 1] - warn_start
    return BatchResult(
        log=log,
        events=events,
        dac_saturated=dac.saturated.copy(),
        tach_saturated=sensors.tach_saturated.copy(),
        limit_hits=limit_hits,
        final_state=np.column_stack([zcol, qcol, zdcol, qdcol]),
        failures=failures,
        mujoco_warnings=[
            {mujoco.mjtWarning(j).name: int(c) for j, c in enumerate(w) if c} for w in warnings
        ],
        configs=list(configs),
    )


def variant_result(result: BatchResult, i: int) -> Any:
    """The :class:`twin.sim.log.SimResult` of variant ``i`` (its log as (N,) views)."""
    from twin.sim.log import SimResult

    return SimResult(
        log=result.log.variant(i),
        events=result.events[i],
        dac_saturated=int(result.dac_saturated[i]),
        tach_saturated=int(result.tach_saturated[i]),
        limit_hits=int(result.limit_hits[i]),
        final_state=tuple(float(x) for x in result.final_state[i]),
        config=result.configs[i],
        mujoco_warnings=result.mujoco_warnings[i],
    )
