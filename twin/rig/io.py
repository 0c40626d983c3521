"""The rig's I/O as one component: sensors, D/A, brake and disturbance torque of B arms.

Per control sample k the loop calls, in this order:

1. :meth:`RigIO.sample` - the true state into the frame, the sensors read it;
2. :meth:`RigIO.command` - the torque command through the D/A into ``ctrl``, and the Sec IV
   disturbance torque (when on) into ``qfrc_applied``, both held over the period;
3. (the physics steps)
4. :meth:`RigIO.after_step` - the brake's torque into the frame; the brake checks its
   rating (a breakaway repeats the period slipping, through the owner's
   ``twin.rig.brake.Stepper``) and re-locks a slip that stopped.

The brake is ``RigIO.brake`` (commands, latency, lock, slip and re-lock).  The component works on
(B, n) views of the simulation state, so the batched engine (``mujoco.batch``) and the
dm_control environment (one ``MjData``) share it, and give bit-identical results.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from twin.plant.config import PlantConfig
from twin.plant.mjcf import Handles, arm_params, resolve
from twin.plant.params import stack_params
from twin.rig.actuator import CommandPath
from twin.rig.brake import Brake
from twin.rig.sensors import Sensors
from twin.rig.uncertainty import uncertainty_torque
from twin.sim.log import Frame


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
    """Sensors, D/A, brake and Sec IV disturbance of a batch of B arms.

    Args:
        configs: B plant configs (one sample rate).
        models: B models (their ``eq_data`` receive the brake's lock angles).
        views: The simulation's live arrays.
        rngs: B generators, one per variant (tachometer noise).
        frame: The frame the rig writes each sample into.
        models_changed: Called after lock angles were written (a batch re-reads models).
    """

    def __init__(
        self,
        configs: Sequence[PlantConfig],
        models: Sequence[mujoco.MjModel],
        views: StateViews,
        rngs: Sequence[np.random.Generator],
        frame: Frame,
        models_changed: Callable[[], None] = lambda: None,
    ) -> None:
        self.h: Handles = resolve(models[0])
        self.v, self.frame = views, frame
        self.rate = configs[0].sample_rate_hz
        self.sensors = Sensors(configs, rngs, saturated=frame.tach_saturated)
        self.gear = np.array([resolve(m).gear for m in models])
        torque_max = np.array([resolve(m).torque_max for m in models])
        self.dac = CommandPath(configs, torque_max, saturated=frame.dac_saturated)
        self.brake = Brake(
            configs,
            models,
            views.qpos,
            views.qvel,
            views.eq_active,
            views.qfrc_constraint,
            self.h,
            models_changed,
            engaged=frame.brake,
            slipped=frame.brake_slip,
        )
        self._uncertainty(configs, models)
        h = self.h
        self._z, self._q = views.qpos[:, h.z_qpos], views.qpos[:, h.q_qpos]
        self._zd, self._qd = views.qvel[:, h.z_dof], views.qvel[:, h.q_dof]
        self._ctrl, self._qfrc = views.ctrl[:, h.motor], views.qfrc_applied[:, h.z_dof]
        self._ordered = (h.z_qpos, h.q_qpos, h.z_dof, h.q_dof) == (0, 1, 0, 1)

    def _uncertainty(
        self, configs: Sequence[PlantConfig], models: Sequence[mujoco.MjModel]
    ) -> None:
        on = np.array([c.uncertainty for c in configs])
        self.any_uncertain = bool(on.any())
        if self.any_uncertain:
            self.plant = stack_params([arm_params(m) for m in models])
            self.amp_f = np.array([c.uncertainty_f for c in configs]) * on
            self.amp_b = np.array([c.uncertainty_b for c in configs]) * on
            self.freq = np.array([c.uncertainty_hz for c in configs])

    def reset(self, initial_states: np.ndarray, brake_engaged: np.ndarray) -> None:
        """Puts (B, 4) states (z, q, zd, qd) into the simulation; sets the brakes, no latency."""
        self._z[:], self._q[:] = initial_states[:, 0], initial_states[:, 1]
        self._zd[:], self._qd[:] = initial_states[:, 2], initial_states[:, 3]
        self.sensors.reset(initial_states[:, 1], initial_states[:, 3])
        self.brake.set(brake_engaged)

    def state(self) -> np.ndarray:
        """The current (B, 4) states (z, q, zd, qd), a copy."""
        return np.column_stack([self._z, self._q, self._zd, self._qd])

    def sample(self, k: int) -> None:
        """Sample k: the true state into ``frame.true``, the sensor readings into ``frame.meas``."""
        true = self.frame.true
        if self._ordered:  # z, q and zd, qd are adjacent: (B, 2) at once
            np.copyto(true[0:2], self.v.qpos.T)
            np.copyto(true[2:4], self.v.qvel.T)
        else:
            true[0], true[1], true[2], true[3] = self._z, self._q, self._zd, self._qd
        self.sensors.read(k, true, self.frame.meas)

    def command(self, t: float, u: np.ndarray, stopped: np.ndarray | None = None) -> None:
        """Torque command u [N m], (B,), through the D/A; the disturbance torque at time t.

        ``stopped`` (B,) bool marks variants that failed: their command is 0.
        """
        fr = self.frame
        np.copyto(fr.u_cmd, u)
        if stopped is not None:
            fr.u_cmd[stopped] = 0.0
        self.dac.apply(fr.u_cmd, fr.u_applied)
        np.divide(fr.u_applied, self.gear, out=self._ctrl)
        if self.any_uncertain:
            fr.tau_dist[:] = uncertainty_torque(
                self.plant,
                t,
                self._q,
                self._zd,
                self._qd,
                fr.u_applied,
                self.amp_f,
                self.amp_b,
                self.freq,
            )
            fr.tau_dist[self.brake.engaged] = 0.0
            self._qfrc[:] = fr.tau_dist

    def after_step(self, t: float) -> None:
        """After the period that started at ``t`` [s]: the brake's torque into the frame.

        The brake checks its rating and its slip (``twin.rig.brake.Brake.after_period``).
        """
        self.brake.after_period(t, self.frame.brake_torque)
