"""The 2.9 kHz sample-and-hold loop around MuJoCo: :func:`simulate`.

Per control sample k (t_k = k / 2900 s, counted in integers so there is no drift):

1. read the true state, log it, sample the sensors (encoders, tachometer, velocity filter);
2. the controller maps the observation to a torque command; the D/A quantizes/saturates it;
3. brake commands (schedule or controller) are applied when their latency has elapsed;
4. MuJoCo advances ``substeps`` RK4 steps with the torque held (zero-order hold); with
   the Sec IV uncertainty on, its torque is refreshed at every substep;
5. brake torque, limit hits and divergence are checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from controllers.base import Controller, Observation
from twin.actuator import CommandPath
from twin.brake import Brake
from twin.config import PlantConfig
from twin.log import Event, Log, PhysicsError, SimResult
from twin.model import arm_params, build_model, resolve
from twin.sensors import Sensors
from twin.uncertainty import uncertainty_torque

MAX_RATE = 1.0e3  # rad/s; a joint faster than this is taken as diverged
MAX_SAMPLES = 100_000_000
EPISODE_GAP = 29  # samples (10 ms) without saturation that end a saturation episode


def _samples(duration: float, rate: float) -> int:
    if isinstance(duration, bool) or not isinstance(duration, int | float):
        raise ValueError(f"duration must be a number of seconds, got {duration!r}")
    if not math.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be finite and > 0 s, got {duration!r}")
    n = round(duration * rate)
    if n < 1 or n > MAX_SAMPLES:
        raise ValueError(f"duration gives {n} samples; allowed 1 to {MAX_SAMPLES}")
    return n


def simulate(
    *,
    controller: Controller,
    duration: float,
    config: PlantConfig | None = None,
    initial_state: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    brake_engaged: bool = False,
    brake_schedule: Sequence[tuple[float, bool]] = (),
    seed: int = 0,
    model: mujoco.MjModel | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimResult:
    """Runs the closed loop for ``duration`` seconds and returns the log.

    Args:
        controller: Torque law called at every sample (see ``controllers.base``).
        duration: Simulated time [s]; round(duration * rate) samples are taken.
        config: Plant options (default: realistic ``PlantConfig()``).
        initial_state: (z, q, zd, qd) at t = 0 [rad, rad, rad/s, rad/s].
        brake_engaged: Brake state at t = 0 (applied without latency).
        brake_schedule: (time [s], engage) commands, subject to latency.
        seed: Seed of the run's single ``numpy.random.Generator``.
        model: A model compiled for ``config`` (default: built from the MJCF).
        progress: Called as ``progress(simulated, total)`` [s] once per simulated second.

    Returns:
        The :class:`SimResult`.

    Raises:
        ValueError: Invalid arguments (each names the parameter and its value).
        PhysicsError: The simulation diverged; ``err.result`` keeps the log so far.
    """
    config = config or PlantConfig()
    n = _samples(duration, config.sample_rate_hz)
    state = np.asarray(initial_state, dtype=float)
    if state.shape != (4,) or not np.all(np.isfinite(state)):
        raise ValueError(
            f"initial_state must be 4 finite numbers (z, q, zd, qd), got {initial_state!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    schedule = sorted((float(t), bool(e)) for t, e in brake_schedule)
    model = model if model is not None else build_model(config)
    if not math.isclose(model.opt.timestep * config.substeps, config.period, rel_tol=1e-12):
        raise ValueError(
            f"model timestep {model.opt.timestep!r} s is not period / substeps = "
            f"{config.period / config.substeps!r} s"
        )
    h = resolve(model)
    plant = arm_params(model)
    data = mujoco.MjData(model)
    data.qpos[h.z_qpos], data.qpos[h.q_qpos] = state[0], state[1]
    data.qvel[h.z_dof], data.qvel[h.q_dof] = state[2], state[3]
    mujoco.mj_forward(model, data)

    rng = np.random.default_rng(seed)
    noise = (
        rng.standard_normal((n, 1)) if config.use_sensors and config.tach_noise_std > 0 else None
    )
    sensors = Sensors(config, 1, noise)
    sensors.reset(state[1:2], state[3:4])
    dac = CommandPath(config, h.torque_max, 1)
    brake = Brake(model, data, h, config.engage_latency, config.release_latency)
    brake.set(brake_engaged)
    controller.reset()
    brake_policy = getattr(controller, "brake_command", None)

    log = Log(n)
    a = log.arrays
    obs = Observation.zeros(1)
    true = np.zeros((4, 1))
    meas = np.zeros((4, 1))
    applied = np.zeros(1)
    events: list[Event] = []
    result = SimResult(log=log, events=events, config=config)
    lo, hi = h.z_range
    at_limit = False
    last_dac_sat = last_tach_sat = -EPISODE_GAP - 1
    next_cmd = 0
    substeps, dt, gear = config.substeps, model.opt.timestep, h.gear
    qpos, qvel, ctrl, qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
    zi, qi, zv, qv, zdof = h.z_qpos, h.q_qpos, h.z_dof, h.q_dof, h.z_dof
    uncertain = config.uncertainty
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    warn0 = int(data.warning[bad_qacc].number)
    per_second = max(1, round(config.sample_rate_hz))

    for k in range(n):
        t = k / config.sample_rate_hz
        true[0, 0], true[1, 0], true[2, 0], true[3, 0] = qpos[zi], qpos[qi], qvel[zv], qvel[qv]
        tach_sat = sensors.read(
            k, true[0], true[1], true[2], true[3], meas[0], meas[1], meas[2], meas[3]
        )
        # brake: scheduled commands, then the controller's own request, then due switches
        while next_cmd < len(schedule) and schedule[next_cmd][0] <= t + 1e-12:
            brake.command(t, schedule[next_cmd][1])
            next_cmd += 1
        obs.t[0] = t
        obs.z[:], obs.q[:], obs.zd[:], obs.qd[:] = meas
        obs.brake[0] = brake.engaged
        if brake_policy is not None:
            brake.command(t, bool(brake_policy(obs)[0]))
        switched = brake.update(t)
        if switched is not None:
            obs.brake[0] = switched
            events.append(
                Event(
                    t,
                    "brake_engage" if switched else "brake_release",
                    f"passive at {qpos[qi]:.6f} rad",
                )
            )
        u = controller(obs)
        if k == 0:
            telemetry = _telemetry_channels(controller, log)
        for src, dst in telemetry:
            dst[k] = src[0]
        if not np.isfinite(u[0]):
            log.length = k
            raise PhysicsError(
                "controller returned a non-finite torque",
                t,
                tuple(true[:, 0]),
                _finish(result, sensors, dac, data, h),
            )
        dac_sat = dac.apply(u, applied)
        ctrl[h.motor] = applied[0] / gear
        a["t"][k] = t
        a["z"][k], a["q"][k], a["zd"][k], a["qd"][k] = true[:, 0]
        a["z_meas"][k], a["q_meas"][k], a["zd_meas"][k], a["qd_meas"][k] = meas[:, 0]
        a["u_cmd"][k], a["u_applied"][k] = u[0], applied[0]
        a["brake"][k] = brake.engaged
        a["dac_saturated"][k], a["tach_saturated"][k] = dac_sat[0], tach_sat[0]
        # saturation episodes: one event each; an episode ends after EPISODE_GAP clean samples
        if dac_sat[0]:
            if k - last_dac_sat > EPISODE_GAP:
                events.append(Event(t, "dac_saturation", f"command {u[0]:.3f} N m"))
            last_dac_sat = k
        if tach_sat[0]:
            if k - last_tach_sat > EPISODE_GAP:
                events.append(Event(t, "tach_saturation", f"active rate {true[2, 0]:.3f} rad/s"))
            last_tach_sat = k

        if uncertain and not brake.engaged:
            for j in range(substeps):
                tj = (k * substeps + j) * dt
                qfrc[zdof] = uncertainty_torque(
                    plant,
                    tj,
                    qpos[qi],
                    qvel[zv],
                    qvel[qv],
                    applied[0],
                    config.uncertainty_f,
                    config.uncertainty_b,
                    config.uncertainty_hz,
                )
                if j == 0:
                    a["tau_dist"][k] = qfrc[zdof]
                mujoco.mj_step(model, data)
            qfrc[zdof] = 0.0
        else:
            mujoco.mj_step(model, data, substeps)
        a["brake_torque"][k] = brake.torque()
        log.length = k + 1

        z_now, zd_now, qd_now = qpos[zi], qvel[zv], qvel[qv]
        if (
            not (abs(zd_now) < MAX_RATE and abs(qd_now) < MAX_RATE)
            or not math.isfinite(qpos[qi])
            or data.warning[bad_qacc].number != warn0
        ):
            raise PhysicsError(
                "simulation diverged",
                t + config.period,
                (z_now, qpos[qi], zd_now, qd_now),
                _finish(result, sensors, dac, data, h),
            )
        hit = z_now < lo or z_now > hi
        if hit and not at_limit:
            result.limit_hits += 1
            events.append(
                Event(t + config.period, "limit_hit", f"active at {math.degrees(z_now):.2f} deg")
            )
        at_limit = hit
        if progress is not None and (k + 1) % per_second == 0:
            progress((k + 1) / config.sample_rate_hz, n / config.sample_rate_hz)
    return _finish(result, sensors, dac, data, h)


def _telemetry_channels(controller: Controller, log: Log) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs (controller array, log array) for each entry of ``controller.telemetry``.

    A controller may expose ``telemetry: dict[str, (B,) array]`` (reference, sliding
    variable, gain, phase ...); the loop copies element 0 of each into the log every
    sample.  Names that clash with the plant's channels get a ``ctrl_`` prefix.
    """
    pairs = []
    for name, src in getattr(controller, "telemetry", {}).items():
        key = name if name not in log.arrays else f"ctrl_{name}"
        pairs.append((src, log.add_channel(key)))
    return pairs


def _finish(
    result: SimResult, sensors: Sensors, dac: CommandPath, data: mujoco.MjData, h
) -> SimResult:
    result.dac_saturated = int(dac.saturated[0])
    result.tach_saturated = int(sensors.tach_saturated[0])
    result.mujoco_warnings = {
        mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number
    }
    result.final_state = (
        float(data.qpos[h.z_qpos]),
        float(data.qpos[h.q_qpos]),
        float(data.qvel[h.z_dof]),
        float(data.qvel[h.q_dof]),
    )
    return result
