"""dm_control environments of the twin, in the suite's conventions: ``load(task)``.

* One environment step is one 2.9 kHz control period (``n_sub_steps`` physics steps).
* Observations are what the rig's computer sees, sampled after the step: encoder angles
  (2,), tachometer (1,), filtered passive rate (1,), brake state (1,), time (1,), plus the
  task's reference: ``reference`` = (q_d, q_d', q_d'') for ``tracking``, ``targets`` =
  (q*, z*) for ``position``.
* The action is the shoulder torque command [N m] (spec: the motor's rated range at the
  joint, +-229.585 N m); it goes through the 12-bit D/A as in :func:`twin.simulate`.
  In ``position`` the action has a second entry, the brake command in [0, 1] (>= 0.5
  engages, after the brake's latency): locking is the agent's decision, so it belongs in
  the action.  In ``tracking`` the brake stays released.
* Rewards are in [0, 1] (``dm_control.utils.rewards.tolerance``): 1 while the elbow is
  within 0.5 deg of the reference (tracking), or both joints within 0.5 deg of their
  targets (position), with a Gaussian fall-off over 5 deg.
* The Sec IV uncertainty is not applied (it is a simulation device of the paper); the
  plant is the realistic ``PlantConfig()`` unless a config is given.
"""

from __future__ import annotations

import collections
import math
import os

# Headless by default: without a display and without an explicit MUJOCO_GL, dm_control would
# probe GLFW and warn.  Rendering (physics.render) then needs MUJOCO_GL=egl set by the user.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "disable"

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from twin.controllers.references import CosineTracking
from twin.plant.config import PlantConfig
from twin.plant.mjcf import build_model, resolve
from twin.rig.actuator import CommandPath
from twin.rig.brake import Brake
from twin.rig.sensors import Sensors
from twin.scenarios.registry import POSITION_Q_TARGET, POSITION_Z_TARGET, SCENARIOS

TASKS = ("tracking", "position")
_TOL = math.radians(0.5)
_MARGIN = math.radians(5.0)


class Physics(dm_mujoco.Physics):
    """The arm's physics; named access works: ``physics.named.data.qpos['passive']``."""


class ArmTask(base.Task):
    """Shared sensor/actuator plumbing of the arm's tasks.

    Args:
        config: Plant options.
        time_limit: Episode length [s].
        seed: Seed of the task's ``numpy.random.Generator``.
    """

    def __init__(self, config: PlantConfig, time_limit: float, seed: int | None) -> None:
        super().__init__(random=None)
        self.config = config
        self.rng = np.random.default_rng(seed)
        self._buf = np.zeros((4, 1))
        self._true = np.zeros((4, 1))
        self._applied = np.zeros(1)
        self._k = 0

    def _handles(self, physics: Physics) -> None:
        self.h = resolve(physics.model.ptr)
        data = physics.data.ptr
        self.dac = CommandPath([self.config], self.h.torque_max)
        self.brake = Brake(
            [physics.model.ptr],
            data.qpos[None, :],
            data.eq_active[None, :],
            self.h,
            self.config.engage_latency,
            self.config.release_latency,
        )

    def initialize_episode(self, physics: Physics) -> None:
        """Arm at rest at zero, brake released, sensors reset, new noise drawn."""
        self._handles(physics)
        with physics.reset_context():
            physics.named.data.qpos["active"] = 0.0
            physics.named.data.qpos["passive"] = 0.0
            physics.named.data.qvel[:] = 0.0
        self.sensors = Sensors([self.config], [self.rng])
        self.sensors.reset(np.zeros(1), np.zeros(1))
        self.brake.set([False])
        self._k = 0

    extra_observation: tuple[str, int] = ("reference", 3)

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        """Shapes of the observations (float64 arrays)."""
        shapes = [
            ("encoders", 2),
            ("tachometer", 1),
            ("passive_rate", 1),
            ("brake", 1),
            ("time", 1),
            self.extra_observation,
        ]
        return collections.OrderedDict(
            (name, specs.Array((size,), np.float64, name=name)) for name, size in shapes
        )

    def _torque(self, action: np.ndarray, physics: Physics) -> None:
        self.dac.apply(np.asarray(action[:1], dtype=float), self._applied)
        physics.data.ctrl[self.h.motor] = self._applied[0] / self.h.gear

    def after_step(self, physics: Physics) -> None:
        """Advances the sample counter and applies a due brake switch."""
        self._k += 1
        self.brake.update(self._k / self.config.sample_rate_hz)

    def _sample(self, physics: Physics) -> collections.OrderedDict:
        d, h, b, tr = physics.data, self.h, self._buf, self._true
        tr[:, 0] = d.qpos[h.z_qpos], d.qpos[h.q_qpos], d.qvel[h.z_dof], d.qvel[h.q_dof]
        self.sensors.read(self._k, tr, b)
        obs = collections.OrderedDict()
        obs["encoders"] = np.array([b[0, 0], b[1, 0]])
        obs["tachometer"] = b[2].copy()
        obs["passive_rate"] = b[3].copy()
        obs["brake"] = self.brake.engaged.astype(float)
        obs["time"] = np.array([self._k / self.config.sample_rate_hz])
        return obs


class Tracking(ArmTask):
    """Track eq. (45) with the free elbow; action = shoulder torque."""

    def __init__(self, config: PlantConfig, time_limit: float, seed: int | None) -> None:
        super().__init__(config, time_limit, seed)
        self.reference = CosineTracking()
        self._ref = np.zeros((3, 1))

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """Shoulder torque [N m] within the motor's rating at the joint."""
        tmax = resolve(physics.model.ptr).torque_max
        return specs.BoundedArray((1,), float, -tmax, tmax, name="shoulder_torque")

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        """D/A the torque; the brake stays released."""
        self._torque(action, physics)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """Sensor readings and the reference at this sample."""
        obs = self._sample(physics)
        r = self._ref
        self.reference(obs["time"], r[0], r[1], r[2])
        obs["reference"] = r[:, 0].copy()
        return obs

    def get_reward(self, physics: Physics) -> float:
        """1 within 0.5 deg of the reference, Gaussian fall-off over 5 deg."""
        r = self._ref
        self.reference(np.array([self._k / self.config.sample_rate_hz]), r[0], r[1], r[2])
        err = physics.named.data.qpos["passive"][0] - r[0, 0]
        return float(rewards.tolerance(err, bounds=(-_TOL, _TOL), margin=_MARGIN))


class Position(ArmTask):
    """Sec II positioning: reach (q*, z*) using torque and the brake; action = (torque, brake)."""

    extra_observation = ("targets", 2)

    def __init__(
        self,
        config: PlantConfig,
        time_limit: float,
        seed: int | None,
        q_target: float = POSITION_Q_TARGET,
        z_target: float = POSITION_Z_TARGET,
    ):
        super().__init__(config, time_limit, seed)
        self.targets = np.array([q_target, z_target])

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """(shoulder torque [N m], brake command in [0, 1])."""
        tmax = resolve(physics.model.ptr).torque_max
        return specs.BoundedArray((2,), float, [-tmax, 0.0], [tmax, 1.0], name="torque_and_brake")

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        """D/A the torque; a brake command >= 0.5 engages (after latency)."""
        self._torque(action, physics)
        self.brake.command(self._k / self.config.sample_rate_hz, [bool(action[1] >= 0.5)])
        self.brake.update(self._k / self.config.sample_rate_hz)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """Sensor readings and the targets (q*, z*)."""
        obs = self._sample(physics)
        obs["targets"] = self.targets.copy()
        return obs

    def get_reward(self, physics: Physics) -> float:
        """Product of the two joints' tolerances (1 within 0.5 deg of both targets)."""
        eq = physics.named.data.qpos["passive"][0] - self.targets[0]
        ez = physics.named.data.qpos["active"][0] - self.targets[1]
        return float(
            rewards.tolerance(eq, bounds=(-_TOL, _TOL), margin=_MARGIN)
            * rewards.tolerance(ez, bounds=(-_TOL, _TOL), margin=_MARGIN)
        )


def load(
    task: str,
    *,
    config: PlantConfig | None = None,
    time_limit: float | None = None,
    seed: int | None = 0,
) -> control.Environment:
    """A ``control.Environment`` for ``task`` in ``("tracking", "position")``.

    Args:
        task: Task name.
        config: Plant options (default realistic).
        time_limit: Episode length [s] (default: the scenario's duration, 4 s / 6 s).
        seed: Seed of the task's generator (tachometer noise).

    Raises:
        ValueError: Unknown task (lists the known ones) or a bad time limit.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    config = config or PlantConfig()
    limit = time_limit if time_limit is not None else SCENARIOS[task].duration
    if not (isinstance(limit, int | float) and math.isfinite(limit) and limit > 0):
        raise ValueError(f"time_limit must be a finite number of seconds > 0, got {limit!r}")
    physics = Physics.from_model(dm_mujoco.wrapper.MjModel(build_model(config)))
    cls = Tracking if task == "tracking" else Position
    # dm_control ends an episode after time_limit / control_timestep steps (rounded up);
    # half a period below the limit makes that exactly round(limit * rate) steps.
    steps = max(1, round(limit * config.sample_rate_hz))
    return control.Environment(
        physics,
        cls(config, limit, seed),
        time_limit=(steps - 0.5) / config.sample_rate_hz,
        n_sub_steps=config.substeps,
    )
