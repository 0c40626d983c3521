"""dm_control environments of the twin, in the suite's conventions: ``load(task)``.

* One environment step is one 2.9 kHz control period (``n_sub_steps`` physics steps).
* The rig around the arm is the simulation's own component (``twin.rig.io.RigIO``):
  same sensors, D/A, brake and Sec IV disturbance (when the config turns it on), so for
  the same torques an episode is bit-identical to :func:`twin.simulate` with the same seed.
  The run monitor watches it too: a diverged episode ends with discount 0, and the
  events (brake, stop hits, saturation, faults) are in ``env.task.events``.  Scheduled
  faults (``load(..., faults=[...])``, ``twin.rig.faults``) and the loop timing of the
  config (delays, overruns) act as in the simulation: they live in the rig component.
* Observations are what the rig's computer sees, sampled after the step: encoder angles
  (2,) (z, q), tachometer (1,), filtered elbow rate (1,), brake state (1,), time (1,),
  plus the task's goal: ``reference`` = (q_d, q_d', q_d'') for ``tracking`` and ``step``
  (the step's reference: q_d = q*, rates 0), ``targets`` = (q*, z*) for ``position``.
* The action is the shoulder torque command [N m] (spec: the motor's rated range at the
  joint, +-229.585 N m); it goes through the 12-bit D/A.  In ``position`` the action has a
  second entry, the brake command in [0, 1] (>= 0.5 engages, after the brake's latency):
  locking is the agent's decision, so it belongs in the action.
* Rewards are in [0, 1] (``dm_control.utils.rewards.tolerance``): 1 while the elbow is
  within 0.5 deg of the reference (tracking; step: of the 60 deg target), or both joints
  within 0.5 deg of their targets (position), with a Gaussian fall-off over 5 deg
  (``rewards.tolerance``'s default: 0.1 at 5 deg beyond the band); a product over the
  joints on other arms.  docs/learning.md "The dm_control environment" has the table.
"""

from __future__ import annotations

import collections
import math
import os
from collections.abc import Sequence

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

from twin.plant.arm import Arm, load_arm, paper_arm, two_link
from twin.plant.config import PlantConfig
from twin.plant.mjcf import build_model, resolve
from twin.rig.disturbances import effect_generators
from twin.rig.faults import Fault, as_faults
from twin.rig.io import StateViews
from twin.scenarios.registry import SCENARIOS
from twin.sim.goal import Goal
from twin.sim.monitor import BAD_QACC
from twin.sim.period import Period
from twin.sim.restep import DataRestep
from twin.sim.wiring import VIEW_FIELDS, wire_rig

TASKS = ("tracking", "step", "position")
_TOL = math.radians(0.5)
_MARGIN = math.radians(5.0)


class Physics(dm_mujoco.Physics):
    """The arm's physics; named access works: ``physics.named.data.qpos['elbow']``."""


class ArmTask(base.Task):
    """The rig, the monitor and the goal of one arm; tasks add action, reward, goal.

    Args:
        config: Plant options.
        goal: The scenario's goal (reference and targets).
        seed: Seed of the task's ``numpy.random.Generator`` (tachometer noise); overruns
            draw from ``numpy.random.default_rng([seed, 1])`` and the robustness effects from
            ``twin.rig.disturbances.effect_generators(seed)``, as in the simulation.
        faults: Scheduled faults of every episode (times from the episode's start).
    """

    extra_observation: tuple[str, int] = ("reference", 3)

    def __init__(
        self,
        config: PlantConfig,
        goal: Goal,
        seed: int | None,
        faults: tuple[Fault, ...] = (),
        arm: Arm | None = None,
    ) -> None:
        super().__init__(random=None)
        self.config, self.goal, self.faults = config, goal, faults
        self.arm = arm or paper_arm()
        self.paper = two_link(self.arm)  # the paper's observation names
        self.rng = np.random.default_rng(seed)
        self.loop_rng = np.random.default_rng(None if seed is None else [seed, 1])
        self.effect_rngs = effect_generators(seed)
        self._k = 0

    def initialize_episode(self, physics: Physics) -> None:
        """Arm at rest at zero, brakes released, sensors reset, new noise drawn."""
        data, model = physics.data.ptr, physics.model.ptr
        views = StateViews(*(getattr(data, k)[None, :] for k in VIEW_FIELDS))
        with physics.reset_context():
            for name in self.arm.names:
                physics.named.data.qpos[name] = 0.0
            physics.named.data.qvel[:] = 0.0
        self._warnings = np.zeros((1, len(data.warning), 2))
        rig = wire_rig(
            [self.config],
            [model],
            views,
            self._warnings,
            lambda _: DataRestep(physics, self.config.substeps),
            rngs=[self.rng],
            loop_rngs=[self.loop_rng],
            effect_rngs=[self.effect_rngs],
            faults=[self.faults],
            arm=self.arm,
        )
        self.frame, self.rig, self.monitor = rig.frame, rig.io, rig.monitor
        self.rig.reset(np.zeros((1, 2 * self.arm.n)), np.zeros(1, dtype=bool))
        refs = self.goal.references(self.arm)  # one per joint of q

        def refresh() -> None:  # the warning the monitor checks, after a re-step too
            self._warnings[0, BAD_QACC, 1] = data.warning[BAD_QACC].number

        self.period = Period(rig, refs, refresh)
        self._ref = self.period.ref[:, :, 0]  # rows q_d, q_d', q_d''; a column each
        self._t = self.period.t
        self._k = 0

    @property
    def events(self) -> list:
        """Events of the current episode (``twin.sim.log.Event``)."""
        return self.monitor.events[0]

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        """Shapes of the observations (float64 arrays)."""
        n, nb = self.arm.n, len(self.arm.brake_index)
        shapes = (
            [("encoders", 2), ("tachometer", 1), ("elbow_rate", 1), ("brake", 1)]
            if self.paper
            else [("encoders", n), ("rates", n), ("brakes", nb)]
        )
        shapes += [("time", 1), self._extra()]
        return collections.OrderedDict(
            (name, specs.Array((size,), np.float64, name=name)) for name, size in shapes
        )

    def _time(self) -> float:
        return self._k / self.config.sample_rate_hz

    def _extra(self) -> tuple[str, int]:
        """The task's goal observation (name, size)."""
        return self.extra_observation

    def _command(self, action: np.ndarray) -> None:
        """Torques (the action's first r entries) through the D/A for this period."""
        r = self.arm.r
        torque = np.asarray(action[:r], dtype=float)
        self.period.command(self._k, self._time(), torque if r == 1 else torque[:, None])

    def after_step(self, physics: Physics) -> None:
        """The period's end (``twin.sim.period.Period.finish``), then the next sample.

        ``physics`` is the one the episode was initialised with (its warnings are read).
        """
        self.period.finish(self._k)
        self._k += 1
        self._sample()

    def _sample(self) -> None:
        self.period.sample(self._k)

    def _observation(self) -> collections.OrderedDict:
        m, n = self.frame.meas, self.arm.n
        obs = collections.OrderedDict()
        obs["encoders"] = m[:n, 0].copy()
        if self.paper:
            obs["tachometer"] = m[2].copy()
            obs["elbow_rate"] = m[3].copy()
            obs["brake"] = self.rig.brake.engaged[0].astype(float)
        else:
            obs["rates"] = m[n:, 0].copy()
            obs["brakes"] = self.rig.brake.engaged[:, 0].astype(float)
        obs["time"] = self._t.copy()
        return obs

    def _torque_spec(self, physics: Physics) -> tuple[list[float], list[float]]:
        """The motors' rated ranges at the joints [N m], (low, high) lists of r."""
        top = list(resolve(physics.model.ptr, self.arm).torque_maxes)
        return [-x for x in top], top

    def get_termination(self, physics: Physics) -> float | None:
        """0.0 (terminal, discount 0) once the run monitor saw the simulation fail."""
        return 0.0 if self.monitor.failures[0] is not None else None


class Tracking(ArmTask):
    """Track eq. (45) with the free elbow; action = the motors' torques.

    On any arm the tracked joints are q = [q_act; q_pas] (``Arm.q_index``; the paper's
    elbow), each with its reference; the observation's ``reference`` is (q_d, q_d', q_d'')
    of each, rows after rows ((3r,); the paper's arm: (3,)).
    """

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """The motors' torques [N m] within their ratings at the joints, (r,)."""
        low, high = self._torque_spec(physics)
        name = "shoulder_torque" if self.paper else "motor_torques"
        return specs.BoundedArray((self.arm.r,), float, low, high, name=name)

    def _extra(self) -> tuple[str, int]:
        return ("reference", 3 * self.arm.r)

    def initialize_episode(self, physics: Physics) -> None:
        """As :class:`ArmTask`, then the first sample."""
        super().initialize_episode(physics)
        self._sample()

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        """D/A the torque; the brake stays released."""
        self._command(action)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """Sensor readings and the reference at this sample."""
        obs = self._observation()
        obs["reference"] = self._ref.flatten()  # a copy: rows q_d, q_d', q_d'' of each joint
        return obs

    def get_reward(self, physics: Physics) -> float:
        """1 within 0.5 deg of the references, Gaussian fall-off over 5 deg (a product)."""
        reward = 1.0
        for j, i in enumerate(self.arm.q_index):
            err = physics.named.data.qpos[self.arm.names[i]][0] - self._ref[0, j]
            reward *= rewards.tolerance(err, bounds=(-_TOL, _TOL), margin=_MARGIN)
        return float(reward)


class Step(Tracking):
    """The 60 deg elbow step with the free elbow (the ``step`` scenario); action = torques.

    As :class:`Tracking`, on the step scenario's goal: the reference of each joint of q is
    its step target from t = 0 (q_d = q*, q_d' = q_d'' = 0; the paper's arm: the elbow to
    60 deg, steered by the shoulder's torque), so ``reference`` and the reward are the tracking
    task's with that reference (1 within 0.5 deg of the target).
    """


class Position(ArmTask):
    """Sec II positioning: reach the targets using torques and brakes.

    The action is the r motor torques, then one brake command per brake (the paper's arm:
    (torque, brake)); the targets are (q*, z*) on the paper's arm, else one per joint
    (every passive joint q*, every motor joint z*, the scenario's mapping by kind).
    """

    extra_observation = ("targets", 2)

    def _extra(self) -> tuple[str, int]:
        return ("targets", 2 if self.paper else self.arm.n)

    def _targets(self) -> np.ndarray:
        """Each joint's target [rad], base outwards."""
        return self.goal.joint_targets(self.arm, 1)[0]

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """(motor torques [N m], brake commands in [0, 1]), (r + nb,)."""
        low, high = self._torque_spec(physics)
        nb = len(self.arm.brake_index)
        name = "torque_and_brake" if self.paper else "torques_and_brakes"
        shape = (self.arm.r + nb,)
        return specs.BoundedArray(shape, float, low + [0.0] * nb, high + [1.0] * nb, name=name)

    def initialize_episode(self, physics: Physics) -> None:
        """As :class:`ArmTask`, then the first sample."""
        super().initialize_episode(physics)
        self._sample()

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        """A brake command >= 0.5 engages (after latency); D/A the torques."""
        t = self._time()
        engage = np.asarray(action[self.arm.r :]) >= 0.5
        self.period.brakes(t, engage[:1] if self.paper else engage[:, None])
        self._command(action)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """Sensor readings and the targets ((q*, z*), or one per joint)."""
        obs = self._observation()
        targets = self._targets()
        obs["targets"] = targets[::-1].copy() if self.paper else targets  # paper: (q*, z*)
        return obs

    def get_reward(self, physics: Physics) -> float:
        """Product of the joints' tolerances (1 within 0.5 deg of every target)."""
        reward = 1.0
        for name, target in zip(self.arm.names, self._targets(), strict=True):
            err = physics.named.data.qpos[name][0] - target
            reward *= rewards.tolerance(err, bounds=(-_TOL, _TOL), margin=_MARGIN)
        return float(reward)


def load(
    task: str,
    *,
    config: PlantConfig | None = None,
    time_limit: float | None = None,
    seed: int | None = 0,
    faults: Sequence[Fault | str] = (),
    arm: Arm | str | None = None,
) -> control.Environment:
    """A ``control.Environment`` for ``task`` in ``("tracking", "step", "position")``.

    Args:
        task: Task name; its goal is the scenario's of the same name.
        config: Plant options (default realistic; ``PlantConfig(ideal=True,
            uncertainty=True)`` is the paper's Sec IV simulation).
        time_limit: Episode length [s] (default: the scenario's duration, 4 s / 3 s / 6 s).
        seed: Seed of the task's generator (tachometer noise).
        faults: Scheduled faults of every episode, as ``twin.rig.faults.Fault`` or text
            (``"motor_loss@2.0"``, ``"tach_dropout@1.0+0.5"``; see ``twin list``).
        arm: The arm: an :class:`twin.plant.arm.Arm`, a shipped arm's name or a description
            file (default: the paper's).  Another arm's observation is ``encoders`` (n,),
            ``rates`` (n,), ``brakes`` (nb,), ``time`` and the goal; its action the r
            motor torques (``position``: then one brake command per brake).

    Raises:
        ValueError: Unknown task (lists the known ones), a bad time limit or a bad fault.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    config = config or PlantConfig()
    arm = load_arm(arm) if isinstance(arm, str) else (arm or paper_arm())
    scheduled = as_faults(faults, arm)
    scenario = SCENARIOS[task]
    limit = time_limit if time_limit is not None else scenario.duration
    if not (isinstance(limit, int | float) and math.isfinite(limit) and limit > 0):
        raise ValueError(f"time_limit must be a finite number of seconds > 0, got {limit!r}")
    physics = Physics.from_model(dm_mujoco.wrapper.MjModel(build_model(config, arm=arm)))
    goal = scenario.goal(arm, np.zeros((1, arm.n)), scenario.joint_targets(arm))
    cls = {"tracking": Tracking, "step": Step, "position": Position}[task]
    # dm_control ends an episode after time_limit / control_timestep steps (rounded up);
    # half a period below the limit makes that exactly round(limit * rate) steps.
    steps = max(1, round(limit * config.sample_rate_hz))
    return control.Environment(
        physics,
        cls(config, goal, seed, scheduled, arm),
        time_limit=(steps - 0.5) / config.sample_rate_hz,
        n_sub_steps=config.substeps,
    )
