"""N rigs on one ``mujoco.batch``: the stepping core of the Gymnasium environments.

A :class:`RigBatch` holds one batch of N simulations and, over it, *cohorts*: the rows that
started their episode at the same reset, wired together by the one rig wiring of the
engine and the dm_control environment (``twin.sim.wiring.wire_rig``: frame, ``RigIO``,
run monitor, the brake's re-step).  A cohort owns its own (B, .) copies of the state
arrays the rig reads and writes; around the one ``Batch.step`` of all live rows the
inputs (``ctrl``, ``qfrc_applied``, ``eq_active``) are scattered into the batch and the
outputs (``qpos``, ``qvel``, ``qfrc_constraint``, warnings) gathered back.  A reset of
some rows wires a new cohort for them; the old cohort keeps its other rows (the reset
ones are detached from it: never scattered, stepped or read again) and is dropped when
it owns none.

One environment step is one 2.9 kHz control period in the order of
``twin.sim.period.Period``, the one the engine and the dm_control environment step:
brake command and due switches, torque through the rig, the physics steps (here: the
cohort's share of one batch step), the brake's torque and rating, the monitor's checks,
then the next sample (faults, sensors, references, due brake switches).  ``mujoco.batch`` is
bit-identical to one ``MjData`` per simulation, and the rig is element-wise over the
batch, so every row is bit-identical to ``twin.simulate`` with the same plant, seed and
torques, whatever N and however its episodes interleave.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twin.plant.arm import Arm
from twin.plant.config import PlantConfig
from twin.plant.mjcf import build_model
from twin.rig.disturbances import MotorResponse, RateNoise, TorquePulses, effect_generators
from twin.rig.faults import Fault
from twin.rig.io import StateViews
from twin.sim.goal import Goal
from twin.sim.monitor import RunMonitor
from twin.sim.period import Period
from twin.sim.restep import BatchRestep
from twin.sim.wiring import VIEW_FIELDS, wire_rig

#: The fields a cohort writes into the batch before each step (the period's inputs).
INPUTS = ("ctrl", "qfrc_applied", "eq_active")
#: The fields it reads back after each step.
OUTPUTS = ("qpos", "qvel", "qfrc_constraint")


@dataclasses.dataclass(frozen=True)
class Episode:
    """What one row's episode runs on.

    Attributes:
        config: The plant config.
        initial_state: (2n,) angles then rates [rad, rad/s].
        seed: The rig's seed (tachometer noise; overruns and effects from it, as in
            ``twin.simulate``).
        faults: Scheduled faults, times from the episode's start.
    """

    config: PlantConfig
    initial_state: np.ndarray
    seed: int
    faults: tuple[Fault, ...] = ()


class Cohort:
    """The rows reset together: one wired rig over them, on the shared batch.

    Args:
        core: The batch they run on.
        rows: (B,) batch rows, in the order of ``episodes``.
        episodes: One :class:`Episode` per row.
    """

    def __init__(self, core: RigBatch, rows: np.ndarray, episodes: Sequence[Episode]) -> None:
        self.core, self.rows = core, rows
        self.local = np.arange(len(rows))  # the rows still owned, as cohort indices
        self.k = 0
        batch = core.batch
        batch.reset(ids=rows, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self.views = StateViews(*(batch.bind(f)[rows].copy() for f in VIEW_FIELDS))
        self.warnings = core.batch.warning[rows].copy()
        configs = [e.config for e in episodes]
        models = [core.models[i] for i in rows]
        seeds = [e.seed for e in episodes]
        effects = any(k.needed(configs) for k in (MotorResponse, RateNoise, TorquePulses))
        overruns = any(c.overrun_probability > 0 for c in configs)
        rig = wire_rig(
            configs,
            models,
            self.views,
            self.warnings,
            lambda monitor: CohortRestep(self, monitor),
            rngs=[np.random.default_rng(s) for s in seeds],
            loop_rngs=[np.random.default_rng([s, 1]) for s in seeds] if overruns else None,
            effect_rngs=[effect_generators(s) for s in seeds] if effects else None,
            faults=[e.faults for e in episodes],
            models_changed=core.models_changed,
            arm=core.arm,
        )
        self.frame, self.rig, self.monitor = rig.frame, rig.io, rig.monitor
        self.rate = configs[0].sample_rate_hz
        self.period = Period(rig, core.references)
        # rows q_d, q_d', q_d'' of each joint of q = [q_act; q_pas] (NaN: it has none)
        self.ref = self.period.ref
        states = np.array([e.initial_state for e in episodes], dtype=float)
        self.rig.reset(states, np.zeros(len(rows), dtype=bool))
        self.push(("qpos", "qvel", *INPUTS))
        self.sample()

    # -- the batch's arrays ---------------------------------------------------------

    def push(self, fields: Sequence[str]) -> None:
        """Writes the owned rows of the cohort's arrays into the batch."""
        rows, local = self.rows[self.local], self.local
        for f in fields:
            self.core.batch.bind(f)[rows] = getattr(self.views, f)[local]

    def pull(self, local: np.ndarray | None = None) -> None:
        """Reads the step's outputs of the owned rows (or of ``local``) from the batch."""
        local = self.local if local is None else local
        rows, batch = self.rows[local], self.core.batch
        for f in OUTPUTS:
            getattr(self.views, f)[local] = batch.bind(f)[rows]
        self.warnings[local] = batch.warning[rows]

    def detach(self, rows: np.ndarray) -> None:
        """Gives up ``rows`` (batch rows): they were reset into another cohort."""
        self.local = self.local[~np.isin(self.rows[self.local], rows)]

    @property
    def time(self) -> float:
        """The current sample's time [s] (from the episode's start)."""
        return self.k / self.rate

    @property
    def live_rows(self) -> np.ndarray:
        """The owned batch rows whose simulation has not failed."""
        local = self.local[self.monitor.alive[self.local]]
        return self.rows[local]

    # -- one control period ----------------------------------------------------------

    def command(self, torques: np.ndarray, brakes: np.ndarray | None) -> None:
        """Brake commands (``brakes`` (nb, B) bool, or None) and torques (r, B) [N m]."""
        t = self.time
        if brakes is not None:
            self.period.brakes(t, brakes[0] if brakes.shape[0] == 1 else brakes)
        self.period.command(self.k, t, torques[0] if torques.shape[0] == 1 else torques)
        self.push(INPUTS)

    def after_step(self) -> None:
        """The period's end: outputs read, brake torque and rating, checks, next sample."""
        self.pull()
        self.period.finish(self.k)
        self.k += 1
        self.sample()

    def sample(self) -> None:
        """Sample k (``twin.sim.period.Period.sample``)."""
        self.period.sample(self.k)


class CohortRestep:
    """The brake's ``Stepper`` for a cohort: a breakaway period stepped again.

    ``save`` copies the owned rows' state (after writing the cohort's angles and rates);
    ``redo`` restores what a step advances for the given rows, writes the period's
    inputs (the brake's switch to slipping among them) and steps them again, as
    ``twin.sim.restep.BatchRestep`` does for the engine.
    """

    def __init__(self, cohort: Cohort, monitor: RunMonitor) -> None:
        self.cohort, self.monitor = cohort, monitor
        self.cols = cohort.core.state_cols
        self.saved = np.zeros((len(cohort.rows), cohort.core.batch.state.shape[1]))

    def save(self) -> None:
        """Copies the owned rows' state (the state the next period starts from)."""
        c = self.cohort
        c.push(("qpos", "qvel"))
        self.saved[c.local] = c.core.batch.state[c.rows[c.local]]

    def redo(self, ids: np.ndarray, t: float) -> None:
        """Restores cohort rows ``ids`` to the saved state and steps period ``t`` [s] again."""
        c = self.cohort
        ids = ids[self.monitor.alive[ids] & np.isin(ids, c.local)]
        if not ids.size:
            return
        rows, batch = c.rows[ids], c.core.batch
        for f in INPUTS:
            batch.bind(f)[rows] = getattr(c.views, f)[ids]
        batch.state[np.ix_(rows, self.cols)] = self.saved[np.ix_(ids, self.cols)]
        try:
            batch.step(ids=rows, nstep=c.core.substeps)
        except mjbatch.SimulationError as err:
            bad = np.isin(c.rows, err.ids)
            k = round(t * c.rate) + 1
            self.monitor.fail(bad, k / c.rate, f"MuJoCo error: {batch.error(int(err.ids[0]))}", k)
        c.pull(ids)


class RigBatch:
    """N simulations of one arm and task on one ``mujoco.batch``, in cohorts.

    Args:
        arm: The arm.
        goal: The task's goal (reference and targets), one for every row.
        size: N, the number of simulations.
        config: A config of the sample rate and substeps every episode uses (the first
            model's layout is the batch's).
        nthread: Threads of the batch (default: 1 for N = 1, else 2).
    """

    def __init__(
        self, arm: Arm, goal: Goal, size: int, config: PlantConfig, nthread: int | None = None
    ) -> None:
        self.arm, self.goal, self.size = arm, goal, size
        self.references = goal.references(arm)  # one per joint of q (None: none)
        self.substeps, self.rate = config.substeps, config.sample_rate_hz
        model = build_model(config, arm=arm)
        self._built: dict[PlantConfig, mujoco.MjModel] = {config: model}
        self.models = [copy.copy(model) for _ in range(size)]
        self.batch = mjbatch.Batch(model, nsim=size, nthread=nthread or (1 if size == 1 else 2))
        self.batch.set_models(self.models)
        self.state_cols = BatchRestep(self.batch, self.substeps, None, self.rate).cols  # type: ignore[arg-type]
        self.cohorts: list[Cohort] = []
        self.owner = np.full(size, -1)  # the cohort of each row (index into cohorts)

    def models_changed(self) -> None:
        """A brake wrote lock angles or friction into models: the batch reads them again."""
        self.batch.set_models(self.models)

    def model_for(self, config: PlantConfig) -> mujoco.MjModel:
        """A fresh copy of the model of ``config`` (built once per distinct config)."""
        if config not in self._built:
            if len(self._built) > 4 * self.size + 8:  # randomised plants: keep the cache small
                self._built.clear()
            self._built[config] = build_model(config, arm=self.arm)
        return copy.copy(self._built[config])

    def reset(self, rows: np.ndarray, episodes: Sequence[Episode]) -> Cohort:
        """Starts new episodes on batch ``rows``: their models, a new cohort, sample 0."""
        rows = np.asarray(rows, dtype=np.intp)
        for i, e in zip(rows, episodes, strict=True):
            self.models[i] = self.model_for(e.config)
        self.batch.set_models(self.models)
        for c in self.cohorts:
            c.detach(rows)
        self.cohorts = [c for c in self.cohorts if c.local.size]
        cohort = Cohort(self, rows, episodes)
        self.cohorts.append(cohort)
        for j, c in enumerate(self.cohorts):
            self.owner[c.rows[c.local]] = j
        return cohort

    def step(
        self, torques: np.ndarray, brakes: np.ndarray | None, skip: Cohort | None = None
    ) -> list[Cohort]:
        """One control period of every owned row, in one batch step of the live ones.

        Args:
            torques: (r, N) torque commands [N m].
            brakes: (nb, N) bool brake commands, or None (the brakes are not commanded).
            skip: A cohort that does not step (one just reset by a next-step autoreset).

        Returns:
            The cohorts that stepped.
        """
        moving = [c for c in self.cohorts if c is not skip]
        for c in moving:
            owned = c.rows[c.local]
            u = np.zeros((torques.shape[0], len(c.rows)))
            u[:, c.local] = torques[:, owned]
            b = None
            if brakes is not None:
                b = np.zeros((brakes.shape[0], len(c.rows)), dtype=bool)
                b[:, c.local] = brakes[:, owned]
            c.command(u, b)
        live = [c.live_rows for c in moving]
        try:
            ids = np.sort(
                np.concatenate(live or [np.zeros(0, np.intp)])
            )  # the batch wants them sorted
            self.batch.step(ids=ids, nstep=self.substeps)
        except mjbatch.SimulationError as err:
            for c in moving:
                bad = np.isin(c.rows, err.ids)
                if bad.any():
                    k = c.k + 1
                    why = f"MuJoCo error: {self.batch.error(int(err.ids[0]))}"
                    c.monitor.fail(bad, k / c.rate, why, k)
        for c in moving:
            c.after_step()
        return moving
