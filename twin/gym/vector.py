"""The vector environment: N twins stepped in one ``mujoco.batch`` call per step.

``gymnasium.make_vec("twin/Tracking-v0", num_envs=N, vectorization_mode="vector_entry_point")``
gives a :class:`TwinVectorEnv`: :class:`twin.gym.twins.Twins` over N rows, the code the
single environment runs with N = 1, so sub-environment i equals the single environment
with the same plant and seed bit for bit (tested for N = 1, 7, 64).

* ``reset(seed=s)`` seeds sub-environment i with s + i (a list: one seed each; None:
  fresh entropy where a sub-environment has no generator yet, else its next draws), as
  Gymnasium's ``SyncVectorEnv``; each sub-environment's generator then draws its later
  episodes' rig seeds and its ``randomize`` values (its own stream).
* ``autoreset_mode``: ``next_step`` (default; a sub-environment whose episode ended is
  reset by the next ``step``, which ignores its action and returns its first observation
  with reward 0), ``same_step`` (reset at once: ``info["final_obs"]`` and
  ``info["final_info"]`` hold the ended episode's) or ``disabled`` (reset with
  ``reset(options={"reset_mask": mask})``, a (N,) bool array; the other sub-environments
  continue untouched).
* ``info`` holds each sub-environment's entries with Gymnasium's ``_name`` masks: ``seed``
  and ``values`` at its resets, ``result`` and ``success`` at its episode's end.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from twin.gym.env import check_render_mode, spaces_of
from twin.gym.twins import Twins, options


class TwinVectorEnv(VectorEnv):
    """N twins of a task on one batch (arguments as :class:`twin.gym.env.TwinEnv`).

    Args:
        num_envs: N.
        task: The task.
        autoreset_mode: ``next_step``, ``same_step`` or ``disabled`` (or the enum).
        nthread: Threads of the batch (default 2, 1 for N = 1).
        render_mode: None (the environments do not render).
        **opts: The single environment's options, :func:`twin.gym.twins.options`'s
            keywords (``arm``, ``config``, ``values``, ``randomize``, ``faults``,
            ``duration``, ``observe_goal``, ``action``, ``reward_weights``).

    Raises:
        ValueError: A bad option (one line naming it).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012 (Gymnasium's)

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "tracking",
        *,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        nthread: int | None = None,
        render_mode: str | None = None,
        **opts: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.autoreset_mode = _mode(autoreset_mode)
        check_render_mode(render_mode)
        opts = options(task, **opts)
        self.num_envs = num_envs
        self.twins = Twins(opts, num_envs, nthread)
        self.single_observation_space, self.single_action_space = spaces_of(self.twins)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.rngs: list[np.random.Generator | None] = [None] * num_envs
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episodes of every sub-environment, or of ``options["reset_mask"]``'s."""
        n = self.num_envs
        seeds = self._seeds(seed)
        mask = np.ones(n, dtype=bool)
        if options and "reset_mask" in options:
            mask = _mask(options["reset_mask"], n)
        elif options:
            raise ValueError(f"reset options: only reset_mask, got {sorted(options)}")
        if not self._started and not mask.all():
            raise ValueError("reset_mask: the first reset resets every sub-environment")
        self._started = True
        rows = np.flatnonzero(mask)
        infos = self._start(rows, [seeds[i] for i in rows])
        self._autoreset[rows] = False
        return self.twins.obs.copy(), infos

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        """One seed (or None) per sub-environment, as ``SyncVectorEnv`` spreads them."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed: one per sub-environment ({n}), got {len(seeds)}")
        return seeds

    def _start(self, rows: np.ndarray, seeds: Sequence[int | None]) -> dict[str, Any]:
        """Episodes of ``rows`` drawn from their generators, started in one new cohort."""
        episodes, infos = [], {}
        for i, s in zip(rows, seeds, strict=True):
            if s is not None or self.rngs[i] is None:
                self.rngs[i] = seeding.np_random(s)[0]
            episode, record = self.twins.episode(self.rngs[i], s)  # type: ignore[arg-type]
            episodes.append(episode)
            infos = self._add_info(infos, record, int(i))
        if rows.size:
            self.twins.reset(rows, episodes)
        return infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control period of every sub-environment (see the module docstring)."""
        if not self._started:
            raise ValueError("step before reset: call reset() first")
        restart = np.flatnonzero(self._autoreset)
        infos = self._start(restart, [None] * restart.size)
        skip = self.twins.core.cohorts[-1] if restart.size else None
        rewards, term, trunc = self.twins.step(np.asarray(actions, dtype=float), skip)
        rewards[restart], term[restart], trunc[restart] = 0.0, False, False
        ended = np.flatnonzero(term | trunc)
        for i in ended:
            out = self.twins.outcome(int(i))
            infos = self._add_info(infos, {"result": out, "success": out["success"]}, int(i))
        obs = self.twins.obs.copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.size:
            for i in ended:
                final = {
                    "final_obs": obs[i].copy(),
                    "final_info": {"result": self.twins.outcome(int(i))},
                }
                infos = self._add_info(infos, final, int(i))
            infos = _merge(infos, self._start(ended, [None] * ended.size))
            obs = self.twins.obs.copy()
        next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        self._autoreset = (term | trunc) if next_step else np.zeros(self.num_envs, dtype=bool)
        return obs, rewards, term, trunc, infos


def _mode(mode: str | AutoresetMode) -> AutoresetMode:
    """An autoreset mode: the enum, its value (``NextStep``) or its name (``next_step``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    for m in AutoresetMode:
        if mode in (m.value, m.name.lower()):
            return m
    names = ", ".join(m.name.lower() for m in AutoresetMode)
    raise ValueError(f"autoreset_mode: one of {names} (or the AutoresetMode), got {mode!r}")


def _mask(mask: Any, n: int) -> np.ndarray:
    """A valid ``reset_mask``: a (n,) bool array with some True."""
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
        raise ValueError(f"reset_mask: a numpy bool array of shape ({n},), got {mask!r}")
    if not mask.any():
        raise ValueError("reset_mask: at least one True (a sub-environment to reset)")
    return mask


def _merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Two info dicts of distinct keys in one."""
    return {**a, **b}
