"""The Gymnasium environment of one twin: ``gymnasium.make("twin/Tracking-v0")``.

One step is one 2.9 kHz control period of the rig (sensors, D/A, brake, faults, loop
timing, Sec IV disturbance: the rig component of ``twin.simulate`` and the dm_control
environment, ``twin.sim.wiring.wire_rig``).  For the same torques and seed an episode is
bit-identical to ``twin.simulate`` (tested).  It is :class:`twin.gym.twins.Twins` with
N = 1, the code the vector environment (``twin.gym.vector``) runs for every N.

* Observation (float64): encoder angles (n,) [rad], rates (n,) [rad/s] (the paper's arm:
  z, q, tachometer zd, filtered elbow rate qd), brake states (nb,) (1 engaged), then the
  goal (``observe_goal``): the reference (q_d [rad], q_d' [rad/s], q_d'' [rad/s^2]) of
  ``tracking``, ``step``, ``paper-sim`` (another arm: those of each joint of q = [q_act;
  q_pas] in turn); the targets (q*, z*) [rad] of ``position`` (another arm: every joint's).
* Action: the r motor torques [N m] (``action="normalized"``: in [-1, 1] x the motor's
  rating at the joint, +-229.585 N m; ``action="dac"``: the D/A codes the rig's computer
  writes, -2048 ... 2047, rounded to whole codes), then in ``position`` one brake command
  per brake in [0, 1] (>= 0.5 engages, after the brake's latency).
* Reward per step, at the sample after it: ``-(w_e e^2 + w_u (u / rating)^2) - w_s hits``,
  e the true elbow error to the reference [deg] (``position``: to both targets, summed
  squares), u the applied torque, hits the new stop hits; ``reward_weights`` (w_e, w_u,
  w_s) = (0.01, 0.001, 10).
* Terminated when the run monitor saw the simulation fail (diverged, a MuJoCo error);
  truncated at the episode length (the scenario's duration, or ``duration``).
* ``info``: at reset ``seed`` (the rig's seed of the episode) and ``values`` (the plant
  values drawn from ``randomize``); at the episode's end ``result``: the scorecard's
  result row (``rms_error_deg``, ``hold_error_deg``, ``stop_hits``, ``failed``, ...)
  and ``success``, the scorecard's success rule over the samples a ``twin run`` of the
  same length logs.

Seeds: ``reset(seed=s)`` seeds the environment's generator and runs the rig on seed s
(as ``twin.simulate(seed=s)``); each later ``reset()`` draws the rig's seed, then the
randomised plant values, from that generator.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from twin.gym.twins import Twins, options


def spaces_of(twins: Twins) -> tuple[spaces.Box, spaces.Box]:
    """The (observation, action) spaces of one environment."""
    opts = twins.opts
    obs = spaces.Box(-np.inf, np.inf, (twins.obs_size,), np.float64)
    if opts.action == "dac":  # the D/A's codes, -2^(bits-1) ... 2^(bits-1) - 1
        lo, hi = twins.dac_codes
    else:
        hi = np.ones(opts.arm.r) if opts.action == "normalized" else twins.torque_max
        lo = -hi
    low = np.concatenate([lo, np.zeros(twins.brakes)])
    high = np.concatenate([hi, np.ones(twins.brakes)])
    return obs, spaces.Box(low, high, dtype=np.float64)


def check_render_mode(render_mode: str | None) -> None:
    """Refuses a render mode (the twin's environments do not render; one line)."""
    if render_mode is not None:
        raise ValueError(f"render_mode: the twin's environments do not render, got {render_mode!r}")


class TwinEnv(gymnasium.Env):
    """One twin of a task (``tracking``, ``step``, ``position``, ``paper-sim``).

    Args:
        task: The task: its scenario's goal, plant and duration.
        render_mode: None (the environment does not render).

    Keyword Args:
        arm: The arm (an :class:`twin.plant.arm.Arm`, a shipped arm's name or a file).
        config: The base plant config (default: the scenario's).
        values: Parameter values over it, by their ``twin run --set`` names
            (``{"payload_mass": 0.5, "tach_noise_std": 0.002}``).
        randomize: Parameter ranges drawn at each reset, as a sweep's:
            ``{"payload_mass": (0.0, 1.5)}`` uniform (whole numbers for integer
            parameters), or a list of values to choose from.
        faults: Scheduled faults of every episode (``"motor_loss@2.0"``, ...).
        duration: Episode length [s] (default: the scenario's).
        observe_goal: End the observation with the reference or the targets.
        action: ``torque`` [N m] (default), ``normalized`` ([-1, 1] x the rating) or
            ``dac`` (D/A codes).
        reward_weights: (per deg^2 of error, per (u / rating)^2, per stop hit).

    The keyword args are :func:`twin.gym.twins.options`'s keywords, its
    signature their one source (names and defaults), as the vector environment's.

    Raises:
        ValueError: A bad option (one line naming it).
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (Gymnasium's class attribute)

    def __init__(
        self,
        task: str = "tracking",
        *,
        render_mode: str | None = None,
        **opts: Any,
    ) -> None:
        check_render_mode(render_mode)
        opts = options(task, **opts)
        self.twins = Twins(opts, 1)
        self.observation_space, self.action_space = spaces_of(self.twins)
        self.render_mode = None
        self._done = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: seed ``seed`` (else drawn from the environment's generator).

        Raises:
            ValueError: An option (this environment takes none).
        """
        if options:
            raise ValueError(f"reset options: this environment takes none, got {sorted(options)}")
        super().reset(seed=seed)
        episode, record = self.twins.episode(self.np_random, seed)
        self.twins.reset(np.zeros(1, dtype=np.intp), [episode])
        self._done = False
        return self.twins.obs[0].copy(), record

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control period with ``action`` (see the module docstring)."""
        rewards, term, trunc = self.twins.step(np.asarray(action, dtype=float)[None, :])
        info: dict[str, Any] = {}
        if term[0] or trunc[0]:
            out = self.twins.outcome(0)
            info = {"result": out, "success": out["success"]}
        return self.twins.obs[0].copy(), float(rewards[0]), bool(term[0]), bool(trunc[0]), info

    @property
    def events(self) -> list:
        """Events of the current episode (``twin.sim.log.Event``), as the run's."""
        return self.twins.core.cohorts[0].monitor.events[0]
