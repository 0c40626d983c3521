"""N environments of one task on one batch: options, episodes, observations, rewards.

:class:`Twins` is what the single environment (``twin.gym.env``, N = 1) and the vector
environment (``twin.gym.vector``) both are: the same code for every N, on
``twin.gym.core.RigBatch``.  Per row it draws each episode (the plant from the
``randomize`` ranges, the rig's seed) from the row's own generator, assembles the
observation, the reward, termination (the run monitor saw the simulation fail) and
truncation (the episode length), and judges the episode with the scorecard's success rule
(``twin.score.battery.success_rule``) on the samples a ``twin run`` of the same length
logs (0 to N - 1).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from twin.gym.core import Cohort, Episode, RigBatch
from twin.plant.arm import Arm, load_arm, paper_arm, two_link
from twin.plant.config import PlantConfig
from twin.plant.mjcf import resolve
from twin.rig.actuator import CommandPath, dac_bits
from twin.rig.faults import Fault, as_faults
from twin.rig.timing import TIME_EPS
from twin.scenarios.parameters import INTEGER, SEED_MAX, TEXT, check, setup
from twin.scenarios.registry import (
    POSITION_Q_TOL,
    POSITION_Z_TOL,
    STEP_HOLD_FROM,
    get_scenario,
)
from twin.score.battery import success_rule
from twin.sim.simulate import check_duration

#: Gymnasium task name -> the scenario it runs.
TASKS = {"tracking": "tracking", "step": "step", "position": "position", "paper-sim": "paper-sim"}
#: Default reward weights: per (deg)^2 of error, per (torque / rating)^2, per stop hit.
REWARD_WEIGHTS = (0.01, 0.001, 10.0)
#: An action's motor entries: ``torque`` [N m] at the joint, ``normalized`` in [-1, 1] x
#: the motor's rating, ``dac`` the D/A code the rig's computer writes (rounded to the
#: nearest whole code; the D/A clips it to its range, as on the rig).
ACTIONS = ("torque", "normalized", "dac")

Range = tuple[float, float] | Sequence[Any]


@dataclasses.dataclass(frozen=True)
class Options:
    """The validated options of an environment (see :func:`options`).

    Attributes:
        task: ``tracking``, ``step``, ``position`` or ``paper-sim``.
        kind: The scenario's kind (``tracking``, ``step``, ``position``).
        arm: The arm.
        config: The base plant config.
        values: Fixed parameter values (``--set`` names), over ``config``.
        randomize: Parameter name -> (low, high) or a list of values, drawn per episode.
        faults: Scheduled faults of every episode.
        steps: Episode length in control periods.
        initial_state: (2n,) initial angles then rates, where no value overrides them.
        observe_goal: Whether the observation ends with the goal.
        action: What an action's motor entries are (:data:`ACTIONS`).
        reward_weights: (error per deg^2, torque per (u / rating)^2, per stop hit).
    """

    task: str
    kind: str
    arm: Arm
    config: PlantConfig
    values: dict[str, Any]
    randomize: dict[str, Range]
    faults: tuple[Fault, ...]
    steps: int
    initial_state: tuple[float, ...]
    observe_goal: bool = True
    action: str = "torque"
    reward_weights: tuple[float, float, float] = REWARD_WEIGHTS


def options(
    task: str,
    *,
    arm: Arm | str | None = None,
    config: PlantConfig | None = None,
    values: Mapping[str, Any] | None = None,
    randomize: Mapping[str, Range] | None = None,
    faults: Sequence[Fault | str] = (),
    duration: float | None = None,
    observe_goal: bool = True,
    action: str = "torque",
    reward_weights: Sequence[float] = REWARD_WEIGHTS,
) -> Options:
    """Validates an environment's options (every error one line, naming the option).

    Raises:
        ValueError: An unknown task, arm, parameter or fault, a value or range outside
            its parameter's domain, or a bad duration.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    scenario = get_scenario(TASKS[task])
    arm = load_arm(arm) if isinstance(arm, str) else (arm or paper_arm())
    base = config or scenario.plant_config(arm=arm)
    values = dict(values or {})
    for name, value in values.items():
        check(name, value)
    draws = {name: _check_range(name, r) for name, r in (randomize or {}).items()}
    length = scenario.duration if duration is None else duration
    steps = check_duration(length, base.sample_rate_hz)
    weights = tuple(float(w) for w in reward_weights)
    if len(weights) != 3 or not all(math.isfinite(w) and w >= 0 for w in weights):
        raise ValueError(f"reward_weights must be 3 finite numbers >= 0, got {reward_weights!r}")
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
    if action == "dac" and "converter_bits" in draws:
        raise ValueError("action 'dac': the D/A's codes are fixed, randomize no converter_bits")
    state = scenario.initial_state if two_link(arm) else (0.0,) * (2 * arm.n)
    return Options(
        task, scenario.kind, arm, base, values, draws, as_faults(faults, arm), steps,
        tuple(state), bool(observe_goal), action, weights,  # type: ignore[arg-type]
    )  # fmt: skip


def _check_range(name: str, spec: Any) -> Range:
    """A ``randomize`` entry: (low, high) of a number parameter, or a list of values."""
    if name in TEXT or name == "seed":
        if name == "seed" or isinstance(spec, tuple):
            raise ValueError(f"randomize {name}: give a list of values to choose from")
    if isinstance(spec, tuple):
        if len(spec) != 2 or not spec[0] <= spec[1]:
            raise ValueError(f"randomize {name}: expected (low, high) with low <= high, got {spec}")
        for value in spec:
            check(name, value)
        return (spec[0], spec[1])
    if isinstance(spec, list) and spec:
        for value in spec:
            check(name, value)
        return list(spec)
    raise ValueError(f"randomize {name}: expected (low, high) or a non-empty list, got {spec!r}")


def draw(ranges: Mapping[str, Range], rng: np.random.Generator) -> dict[str, Any]:
    """One value per parameter, drawn in name order.

    Uniform in (low, high), whole numbers for integer parameters, or a choice from a list.
    """
    out: dict[str, Any] = {}
    for name in sorted(ranges):
        spec = ranges[name]
        if isinstance(spec, list):
            out[name] = spec[int(rng.integers(len(spec)))]
        elif name in INTEGER:
            out[name] = int(rng.integers(int(spec[0]), int(spec[1]) + 1))
        else:
            out[name] = float(rng.uniform(spec[0], spec[1]))
    return out


class Twins:
    """N environments of one task: episodes, observations, rewards, on one batch.

    Args:
        opts: The validated options.
        size: N.
        nthread: Threads of the batch (default: 1 for N = 1, else 2).
    """

    def __init__(self, opts: Options, size: int, nthread: int | None = None) -> None:
        self.opts, self.size = opts, size
        arm, scenario = opts.arm, get_scenario(TASKS[opts.task])
        self.goal = scenario.goal(arm, np.zeros((1, arm.n)), scenario.joint_targets(arm))
        self.core = RigBatch(arm, self.goal, size, opts.config, nthread)
        h = resolve(self.core.models[0], arm)
        self.torque_max = np.array(h.torque_maxes, dtype=float)  # (r,) [N m]
        # the D/A every episode has: the base config under the fixed values (``values``;
        # ``options`` refuses a drawn converter_bits with D/A-code actions)
        fixed = setup(opts.config, opts.values, 0).config
        dac = CommandPath([fixed], self.torque_max[:, None], bits=dac_bits([fixed], arm))
        self.dac_codes = (dac.code_lo[:, 0], dac.code_hi[:, 0])  # (r,) each, the D/A's range
        self.torque_per_code = dac.torque_per_code[:, 0]  # (r,) [N m]
        #: (r,) an action's unit in N m: 1, the rating, or the torque per D/A code
        self.action_unit = {"torque": np.ones(arm.r), "normalized": self.torque_max,
                            "dac": self.torque_per_code}[opts.action]  # fmt: skip
        self.brakes = len(arm.brake_index) if opts.kind == "position" else 0
        self.action_size = arm.r + self.brakes
        self.p0 = arm.passive_index[0]  # the paper's elbow
        self.q = list(arm.q_index)  # the joints with references, q = [q_act; q_pas]
        self.targets = self.goal.joint_targets(arm, 1)[0]  # (n,) [rad] (NaN: none)
        goal = (
            0 if not opts.observe_goal else (3 * arm.r if opts.kind != "position" else self._nt())
        )
        self.obs_size = 2 * arm.n + len(arm.brake_index) + goal
        self.obs = np.zeros((size, self.obs_size))
        self.steps = np.zeros(size, dtype=np.int64)
        self._hits = np.zeros(size, dtype=np.int64)
        self._sumsq = np.zeros(size)
        self._hold = np.full(size, np.nan)  # NaN until a sample from STEP_HOLD_FROM on
        self._last = np.zeros((size, 3))  # elbow error, shoulder error [rad], brake at k
        self.seeds = np.zeros(size, dtype=np.int64)

    def _nt(self) -> int:
        """The number of position targets in the observation."""
        return 2 if two_link(self.opts.arm) else self.opts.arm.n

    # -- episodes --------------------------------------------------------------------

    def episode(self, rng: np.random.Generator, seed: int | None) -> tuple[Episode, dict]:
        """A row's next episode: the rig's seed (``seed``, else drawn), then the plant.

        Returns:
            The episode and its record (``seed``, ``values``: the drawn ones).
        """
        rig_seed = int(rng.integers(SEED_MAX)) if seed is None else int(seed)
        drawn = draw(self.opts.randomize, rng)
        o = self.opts
        four = o.initial_state if two_link(o.arm) else (0.0, 0.0, 0.0, 0.0)
        run = setup(o.config, o.values | drawn, rig_seed, o.faults, four)
        state = np.array(run.initial_state if two_link(o.arm) else o.initial_state, dtype=float)
        episode = Episode(run.config, state, run.seed, run.faults)
        return episode, {"seed": run.seed, "values": drawn}

    def reset(self, rows: np.ndarray, episodes: Sequence[Episode]) -> None:
        """Starts ``episodes`` on ``rows``: sample 0 into their observations."""
        rows = np.asarray(rows, dtype=np.intp)
        cohort = self.core.reset(rows, episodes)
        self.steps[rows] = 0
        self._hits[rows] = 0
        self._sumsq[rows] = 0.0
        self._hold[rows] = np.nan
        self.seeds[rows] = [e.seed for e in episodes]
        self._observe(cohort)
        self._accumulate(cohort)

    # -- one step --------------------------------------------------------------------

    def step(
        self, actions: np.ndarray, skip: Cohort | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One control period of every row; returns (rewards, terminated, truncated), (N,).

        Args:
            actions: (N, r + nb) torques in the options' ``action`` unit (N m, [-1, 1] x
                the rating, or D/A codes, rounded to whole codes), then the brake commands
                in [0, 1] (>= 0.5 engages) of ``position``.
            skip: A cohort that does not step (``twin.gym.core.RigBatch.step``); its
                rows' entries are 0 and False.

        Raises:
            ValueError: An action of the wrong shape or not finite.
        """
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.size, self.action_size) or not np.isfinite(a).all():
            raise ValueError(
                f"action: expected finite numbers of shape {(self.size, self.action_size)}, "
                f"got shape {a.shape}" + ("" if np.isfinite(a).all() else " with NaN or inf")
            )
        r = self.opts.arm.r
        u = a[:, :r].T
        if self.opts.action == "dac":  # a whole code times the torque per code
            u = np.rint(u)
        torques = u * self.action_unit[:, None]
        brakes = (a[:, r:] >= 0.5).T if self.brakes else None
        moving = self.core.step(torques, brakes, skip)
        rewards = np.zeros(self.size)
        terminated = np.zeros(self.size, dtype=bool)
        for c in moving:
            rows = c.rows[c.local]
            self.steps[rows] += 1
            self._observe(c)
            rewards[rows] = self._reward(c)
            terminated[rows] = ~c.monitor.alive[c.local]
            self._accumulate(c)
        truncated = (self.steps >= self.opts.steps) & ~terminated
        if skip is not None:
            truncated[skip.rows[skip.local]] = False
        return rewards, terminated, truncated

    def _observe(self, c: Cohort) -> None:
        """The owned rows' observations: sensors, brakes, goal."""
        n, fr, local = self.opts.arm.n, c.frame, c.local
        out = self.obs[c.rows[local]]
        out[:, : 2 * n] = fr.meas[:, local].T
        nb = fr.brake.shape[0]
        out[:, 2 * n : 2 * n + nb] = fr.brake[:, local].T
        if self.opts.observe_goal:
            if self.opts.kind == "position":  # the paper's arm: (q*, z*)
                two = two_link(self.opts.arm)
                out[:, 2 * n + nb :] = self.targets[::-1] if two else self.targets
            else:  # (q_d, q_d', q_d'') of each joint of q in turn
                out[:, 2 * n + nb :] = c.ref[:, :, local].transpose(2, 1, 0).reshape(len(local), -1)
        self.obs[c.rows[local]] = out

    def _errors(self, c: Cohort) -> tuple[np.ndarray, np.ndarray]:
        """The owned rows' true errors: to the references and to the targets.

        Returns:
            The mean square error over the joints of q [rad^2], (B,); the errors to the
            targets [rad], (B, n).
        """
        true, local = c.frame.true, c.local
        e_ref = true[self.q][:, local] - c.ref[0][:, local]  # (r, B)
        e_target = true[: self.opts.arm.n, local].T - self.targets
        return np.mean(e_ref * e_ref, axis=0), e_target

    def _reward(self, c: Cohort) -> np.ndarray:
        """-(w_e e_deg^2 + w_u (u / rating)^2) - w_stop x new stop hits, per owned row."""
        we, wu, ws = self.opts.reward_weights
        e_ref, e_target = self._errors(c)
        if self.opts.kind == "position":
            e2 = (np.degrees(e_target) ** 2).sum(axis=1)
        else:
            e2 = np.degrees(np.degrees(e_ref))  # e_ref is a square [rad^2]: twice to deg^2
        u = c.frame.u_applied[:, c.local] / self.torque_max[:, None]
        hits = c.monitor.limit_hits[c.local]
        rows = c.rows[c.local]
        new = hits - self._hits[rows]
        self._hits[rows] = hits
        return -(we * e2 + wu * (u * u).sum(axis=0)) - ws * new

    def _accumulate(self, c: Cohort) -> None:
        """The success rule's sums over the samples 0 to N - 1 (as ``twin run`` logs them)."""
        rows = c.rows[c.local]
        keep = self.steps[rows] < self.opts.steps
        e_ref, e_target = self._errors(c)
        rows, e_ref, e_target = rows[keep], e_ref[keep], e_target[keep]
        self._sumsq[rows] += e_ref
        late = self.steps[rows] / self.core.rate >= STEP_HOLD_FROM - TIME_EPS
        worst = np.abs(e_target[:, self.q]).max(axis=1)  # the joints of q (step: their targets)
        held = np.fmax(self._hold[rows], worst)  # fmax: NaN is none
        self._hold[rows] = np.where(late, held, self._hold[rows])
        brake = c.frame.brake[0, c.local][keep] if c.frame.brake.shape[0] else np.zeros(rows.size)
        z = self.opts.arm.steer_index[0]
        self._last[rows] = np.column_stack([e_target[:, self.p0], e_target[:, z], brake])

    def outcome(self, row: int) -> dict[str, Any]:
        """The episode's result row for the success rule (``info['result']``)."""
        cohort = self.core.cohorts[self.core.owner[row]]
        i = int(np.flatnonzero(cohort.rows == row)[0])
        failure = cohort.monitor.failures[i]
        n = max(int(min(self.steps[row], self.opts.steps)), 1)
        hold = float(self._hold[row])
        out: dict[str, Any] = {
            "failed": failure is not None,
            "reason": None if failure is None else failure.reason,
            "stop_hits": int(cohort.monitor.limit_hits[i]),
            "rms_error_deg": math.degrees(math.sqrt(self._sumsq[row] / n)),
            "hold_error_deg": None if math.isnan(hold) else math.degrees(hold),
            "steps": int(self.steps[row]),
            "seed": int(self.seeds[row]),
        }
        eq, ez, brake = self._last[row]
        # the position rule's own part (runs.position_metrics); the rule adds stops, failure
        out["success"] = bool(brake) and abs(eq) <= POSITION_Q_TOL and abs(ez) <= POSITION_Z_TOL
        out["success"] = success_rule(self.opts.kind, arm=self.opts.arm).judge(out)
        return out
