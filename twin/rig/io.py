"""The rig's I/O as one component: sensors, D/A, brake and disturbance torque of B arms.

Per control sample k the loop calls, in this order:

1. :meth:`RigIO.sample` - faults due at k start or end, the true state into the frame,
   the sensors read it (sensor faults act on the readings), the sensor delays;
2. :meth:`RigIO.command` - the torque command, after the computation delay and with the
   previous command held on a missed (overrun) sample, through the D/A (and the actuator
   faults) into ``ctrl``, and the Sec IV disturbance torque (when on) into
   ``qfrc_applied``, both held over the period;
3. (the physics steps)
4. :meth:`RigIO.after_step` - the brake's torque into the frame; the brake checks its
   rating (a breakaway repeats the period slipping, through the owner's
   ``twin.rig.brake.Stepper``) and re-locks a slip that stopped.

The brake is ``RigIO.brake`` (commands, latency, lock, slip and re-lock).  Faults
(``twin.rig.faults``) and loop timing (``twin.rig.timing``) exist only when a run has them:
otherwise each costs one check per sample.  The component works on
(B, n) views of the simulation state, so the batched engine (``mujoco.batch``) and the
dm_control environment (one ``MjData``) share it, and give bit-identical results.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from twin.plant.arm import Arm, paper_arm, two_link
from twin.plant.config import PlantConfig
from twin.plant.dynamics import arm_rows
from twin.plant.mjcf import Handles, arm_params, resolve
from twin.plant.params import stack_params
from twin.rig.actuator import CommandPath, dac_bits
from twin.rig.brake import Brakes
from twin.rig.disturbances import Generators, MotorResponse, RateNoise, TorquePulses
from twin.rig.faults import Fault, FaultSchedule
from twin.rig.frame import Event, Frame
from twin.rig.sensors import Sensors
from twin.rig.timing import DelayLine, Overruns
from twin.rig.uncertainty import ChainDisturbance, cap_torque, uncertainty_into


@dataclasses.dataclass(frozen=True)
class StateViews:
    """Live (B, n) views of the simulation arrays the rig reads and writes."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc_applied: np.ndarray
    eq_active: np.ndarray
    qfrc_constraint: np.ndarray


class RigIO:
    """Sensors, D/A, brakes, Sec IV disturbance, faults and loop timing of a batch of B arms.

    Args:
        configs: B plant configs (one sample rate).
        models: B models (their ``eq_data`` receive the brakes' lock angles).
        views: The simulation's live arrays.
        rngs: B generators, one per variant (tachometer noise).
        frame: The frame the rig writes each sample into (its layout is the arm's).
        models_changed: Called after lock angles were written (a batch re-reads models).
        faults: The scheduled faults of each variant (None: none).
        loop_rngs: B generators for the overruns (needed when a config has
            ``overrun_probability > 0``; not the tachometer-noise generators).
        effect_rngs: B variants' generators of the robustness effects
            (``twin.rig.disturbances.effect_generators``; needed when a config has one on).
        arm: The arm (default: the paper's).

    Attributes:
        events: (variant, event) of faults started or ended at the last sample; the loop
            hands them to its monitor and clears the list.
        missed_samples: (B,) samples whose D/A update was missed (overruns).
        dac_in: The (r, B) commands the D/A converted at the last sample.
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        models: Sequence[mujoco.MjModel],
        views: StateViews,
        rngs: Sequence[np.random.Generator],
        frame: Frame,
        models_changed: Callable[[], None] = lambda: None,
        *,
        faults: Sequence[Sequence[Fault]] | None = None,
        loop_rngs: Sequence[np.random.Generator] | None = None,
        effect_rngs: Sequence[Generators] | None = None,
        arm: Arm | None = None,
    ) -> None:
        self.arm = arm = arm or paper_arm()
        self.h: Handles = resolve(models[0], arm)
        self.v, self.frame = views, frame
        self.rate = configs[0].sample_rate_hz
        self.sensors = Sensors(configs, rngs, saturated=frame.tach_saturated, arm=arm)
        handles = [resolve(m, arm) for m in models]
        self.gear = np.array([hm.gears for hm in handles]).T.copy()  # (r, B)
        torque_max = np.array([hm.torque_maxes for hm in handles]).T.copy()
        bits = dac_bits(configs, arm)
        self.dac = CommandPath(configs, torque_max, saturated=frame.dac_saturated, bits=bits)
        self.brake = Brakes(
            configs,
            models,
            views.qpos,
            views.qvel,
            views.eq_active,
            views.qfrc_constraint,
            self.h,
            arm,
            models_changed,
            engaged=frame.brake,
            slipped=frame.brake_slip,
            torque=frame.brake_torque,
        )
        self._uncertainty(configs, models)
        self._state_views(views, frame)
        self._faults(faults)
        self._timing(configs, loop_rngs)
        self._effects(configs, torque_max, effect_rngs)

    def _state_views(self, views: StateViews, frame: Frame) -> None:
        """The live views the rig reads and writes, made once."""
        h, n = self.h, self.arm.n
        self._pos_idx, self._vel_idx = np.array(h.qpos), np.array(h.dof)
        self._ordered = h.qpos == h.dof == tuple(range(n))
        self._true_pos, self._true_vel = frame.true[:n], frame.true[n:]
        self._qpos_t, self._qvel_t = views.qpos.T, views.qvel.T
        self._z, self._q = views.qpos[:, h.z_qpos], views.qpos[:, h.q_qpos]
        self._zd, self._qd = views.qvel[:, h.z_dof], views.qvel[:, h.q_dof]
        motors = h.motors == tuple(range(len(h.motors)))
        self._ctrl = views.ctrl.T[: len(h.motors)] if motors else None  # (r, B) view
        self._motors = np.array(h.motors)
        self._qfrc = views.qfrc_applied[:, h.z_dof]
        # what the Sec IV torque reads each sample: live views, gathered once
        self._dist_state = (self._q, self._zd, self._qd, frame.u_applied[0])

    def _effects(
        self,
        configs: Sequence[PlantConfig],
        torque_max: np.ndarray,
        rngs: Sequence[Generators] | None,
    ) -> None:
        """The robustness effects some variant has on (each None when none has it)."""
        kinds = (MotorResponse, RateNoise, TorquePulses)
        if rngs is None and any(kind.needed(configs) for kind in kinds):
            raise ValueError("RigIO: a response, noise or pulse option needs effect_rngs")
        self.motor = (
            MotorResponse(configs, torque_max, rngs) if MotorResponse.needed(configs) else None
        )
        rows = [self.arm.n + i for i in self.arm.passive_index]
        self.rate_noise = RateNoise(configs, rngs, rows) if RateNoise.needed(configs) else None
        pulses = TorquePulses.needed(configs)
        self.pulses = TorquePulses(configs, rngs, self.arm.n) if pulses else None
        self._qfrc_t = self.v.qfrc_applied.T  # (nv, B)

    def _faults(self, faults: Sequence[Sequence[Fault]] | None) -> None:
        self.k = 0
        self.faults: FaultSchedule | None = None
        self.events: list[tuple[int, Event]] = []
        self._next_fault: float = math.inf
        self._output_faults = False
        self._rated_holding = self.brake.holding.copy()  # brake_slip scales it in its window
        if faults is not None and any(faults):
            units = {"counts": self.sensors.encoder_res}
            self.faults = schedule = FaultSchedule(faults, self.rate, units, self.arm)
            self.events = schedule.events
            self._next_fault = schedule.next_k
            self._output_faults = schedule.has("output")
            if schedule.has("encoder", "tach"):
                self.sensors.faults = schedule

    def _timing(
        self, configs: Sequence[PlantConfig], loop_rngs: Sequence[np.random.Generator] | None
    ) -> None:
        size, r = len(configs), self.arm.r
        sensor = sensor_delays(configs, self.arm, self.sensors.tach_rows)
        self.sensor_delay = DelayLine(sensor, prefill=True) if sensor.any() else None
        compute = np.array([[c.compute_delay for c in configs]] * r).reshape(r, size)
        self.command_delay = DelayLine(compute, prefill=False) if compute.any() else None
        p = np.array([c.overrun_probability for c in configs])
        self.overruns = None
        if p.any():
            if loop_rngs is None:
                raise ValueError("RigIO: overrun_probability > 0 needs loop_rngs")
            self.overruns = Overruns(p, loop_rngs, self.rate)
        loops = self.faults is not None and self.faults.has("loop")
        self._plain = self.command_delay is None and self.overruns is None and not loops
        self.missed_samples = np.zeros(size, dtype=np.int64)
        self._delayed, self._missed = np.zeros((r, size)), np.zeros(size, dtype=bool)
        self.dac_in = self.frame.u_cmd if self._plain else np.zeros((r, size))

    def _uncertainty(
        self, configs: Sequence[PlantConfig], models: Sequence[mujoco.MjModel]
    ) -> None:
        on = np.array([c.uncertainty for c in configs])
        self.any_uncertain = bool(on.any())
        self.disturbance_capped = np.zeros(len(configs), dtype=np.int64)
        self._chain: ChainDisturbance | None = None
        if self.any_uncertain and not two_link(self.arm):  # eq. (10)'s f and b, any arm
            tops = np.array([resolve(m, self.arm).torque_maxes for m in models]).T
            caps = [c.uncertainty_cap for c in configs]
            cap = np.where(np.array([x is None for x in caps]), tops,
                           np.array([0.0 if x is None else x for x in caps]))  # fmt: skip
            self._chain = ChainDisturbance(configs, self.arm, cap)
            self._motor_dofs = np.array([self.h.dof[i] for i in self.arm.motor_index])
        elif self.any_uncertain:
            self.plant = stack_params([arm_params(m) for m in models])
            self._arm = arm_rows(self.plant, len(configs))
            self._t = np.zeros(len(configs))
            self.amp_f = np.array([c.uncertainty_f for c in configs]) * on
            self.amp_b = np.array([c.uncertainty_b for c in configs]) * on
            self._amp = np.array([self.amp_f, self.amp_b])
            self.freq = np.array([c.uncertainty_hz for c in configs])
            self.omega = (2.0 * np.pi) * self.freq  # once, not per sample
            self.cap = np.array(
                [
                    resolve(m, self.arm).torque_max
                    if c.uncertainty_cap is None
                    else c.uncertainty_cap
                    for c, m in zip(configs, models, strict=True)
                ]
            )

    def reset(self, initial_states: np.ndarray, brake_engaged: np.ndarray) -> None:
        """Puts (B, 2n) states into the simulation; sets the brakes, no latency.

        Args:
            initial_states: (B, 2n) angles, then rates (the paper's: z, q, zd, qd).
            brake_engaged: (nb, B), or (B,) for every brake.
        """
        n = self.arm.n
        self.v.qpos[:, self._pos_idx] = initial_states[:, :n]
        self.v.qvel[:, self._vel_idx] = initial_states[:, n:]
        self.sensors.reset(initial_states[:, :n].T, initial_states[:, n:].T)
        self.brake.set(brake_engaged)

    def state(self) -> np.ndarray:
        """The current (B, 2n) states (angles, then rates), a copy."""
        return np.concatenate([self.v.qpos[:, self._pos_idx], self.v.qvel[:, self._vel_idx]], 1)

    def sample(self, k: int) -> None:
        """Sample k: the true state into ``frame.true``, the sensor readings into ``frame.meas``.

        Faults due at k start or end first; the sensor faults act on the readings, then the
        sensor delays.
        """
        self.k = k
        if k >= self._next_fault:
            self._next_fault = self.faults.advance(k)  # type: ignore[union-attr]
            self.brake.blocked = self.faults.brake_blocked  # type: ignore[union-attr]
            if self.faults.has("holding"):  # type: ignore[union-attr]
                held = self._rated_holding.copy()  # a brake_slip window starts or ends
                self.faults.apply("holding", held, k)  # type: ignore[union-attr]
                self.brake.set_holding(held)
        true = self.frame.true
        if self._ordered:  # the joints' qpos and qvel are adjacent: (B, n) at once
            self._true_pos[...] = self._qpos_t  # slice copies: cheaper than np.copyto
            self._true_vel[...] = self._qvel_t
        else:
            true[: self.arm.n] = self.v.qpos[:, self._pos_idx].T
            true[self.arm.n :] = self.v.qvel[:, self._vel_idx].T
        self.sensors.read(k, true, self.frame.meas)
        if self.rate_noise is not None:  # every passive joint's rate estimate
            self.rate_noise.apply(k, self.frame.meas)
        if self.sensor_delay is not None:
            self.sensor_delay(k, self.frame.meas, self.frame.meas)

    def command(self, t: float, u: np.ndarray, stopped: np.ndarray | None = None) -> None:
        """Torque commands u [N m] through the D/A; the disturbance torque at time t.

        ``u`` is (r, B), or (B,) with one motor; ``stopped`` (B,) bool marks variants that
        failed: their command is 0.
        """
        fr = self.frame
        fr.u_cmd[...] = u
        if stopped is not None:
            fr.u_cmd[:, stopped] = 0.0
        if not self._plain:
            self._loop_timing(fr.u_cmd)
        self.dac.apply(self.dac_in, fr.u_applied)
        if self.motor is not None:
            self.motor.apply(self.k, fr.u_applied)
        if self._output_faults:
            self.faults.apply("output", fr.u_applied, self.k)  # type: ignore[union-attr]
        if self._ctrl is not None:
            np.divide(fr.u_applied, self.gear, out=self._ctrl)
        else:
            self.v.ctrl[:, self._motors] = (fr.u_applied / self.gear).T
        if self.any_uncertain:
            self._disturbance(t)
        if self.pulses is not None:
            pulse = self.pulses.torques(self.k)
            self._qfrc_t[self._vel_idx] = pulse
            if self._chain is not None:
                self._qfrc_t[self._motor_dofs] += fr.tau_dist
            elif self.any_uncertain:
                np.add(fr.tau_dist[0], pulse[0], out=self._qfrc)

    def _disturbance(self, t: float) -> None:
        """The Sec IV torque at time ``t`` [s] into the frame and ``qfrc_applied``."""
        fr = self.frame
        if self._chain is not None:
            bad = self._chain.torque(t, fr.true, fr.u_applied, self.brake.engaged, fr.tau_dist)
            if bad.any():  # singular b, or beyond a motor's cap: clipped and counted
                fr.tau_dist[~np.isfinite(fr.tau_dist)] = 0.0
                over = np.abs(fr.tau_dist) > self._chain.cap
                self.disturbance_capped += over.any(axis=0)
                np.clip(fr.tau_dist, -self._chain.cap, self._chain.cap, out=fr.tau_dist)
            self._qfrc_t[self._motor_dofs] = fr.tau_dist
            return
        self._t.fill(t)
        tau = fr.tau_dist[0]
        if not uncertainty_into(self._arm, self._t, self.omega, self._amp, self._dist_state,
                                self.brake.engaged[0], self.cap, tau):  # fmt: skip
            tau[~np.isfinite(tau)] = 0.0  # only at H21 = 0 exactly
            cap_torque(tau, self.cap, self.disturbance_capped)
        self._qfrc[:] = tau

    def _loop_timing(self, u_cmd: np.ndarray) -> None:
        """The D/A's (r, B) input: the command of sample k - d, the previous one where missed."""
        src = u_cmd
        if self.command_delay is not None:
            self.command_delay(self.k, u_cmd, self._delayed)
            src = self._delayed
        missed = self._missed
        if self.overruns is not None:
            np.copyto(missed, self.overruns.missed(self.k))
        else:
            missed[:] = False
        if self.faults is not None:
            self.faults.apply("loop", missed, self.k)
        if missed.any():
            np.copyto(self.dac_in, src, where=~missed)
            self.missed_samples += missed
        else:
            np.copyto(self.dac_in, src)

    def after_step(self, t: float) -> None:
        """After the period that started at ``t`` [s]: the brakes' torques into the frame.

        Each brake checks its rating and its slip (``twin.rig.brake.Brake.after_period``).
        """
        self.brake.after_period(t)


def sensor_delays(configs: Sequence[PlantConfig], arm: Arm, tach_rows: np.ndarray) -> np.ndarray:
    """(2n, B) delays [samples] of the measurement rows.

    Encoders: a motor joint's the ``shoulder_encoder_delay``, a passive joint's the
    ``elbow_encoder_delay``; rates: a tachometer's the ``tach_delay``, a rate computed
    from an encoder its encoder's (the paper's arm: z, q, zd, qd).
    """
    rows = []
    for j in arm.joints:
        key = "shoulder_encoder_delay" if j.is_motor else "elbow_encoder_delay"
        rows.append([getattr(c, key) for c in configs])
    for i in range(arm.n):
        rows.append([c.tach_delay for c in configs] if i in tach_rows else rows[i])
    return np.array(rows, dtype=np.int64).reshape(2 * arm.n, len(configs))
