"""Gymnasium environments of the twin: importing this package registers them.

    import gymnasium
    import twin.gym  # registers twin/Tracking-v0, Step-v0, Position-v0, PaperSim-v0

    env = gymnasium.make("twin/Tracking-v0", arm="paper", randomize={"payload_mass": (0, 1.5)})
    envs = gymnasium.make_vec(
        "twin/Tracking-v0", num_envs=64, vectorization_mode="vector_entry_point"
    )

``gymnasium.make("twin.gym:twin/Tracking-v0")`` imports it for you.  Gymnasium 1.0
removed the loading of other packages' environments at its import (the ``gymnasium.envs``
entry points of Gymnasium 0.26-0.29), so the import is needed.  ``env`` is the single
environment (:class:`twin.gym.env.TwinEnv`), ``vector`` the vector environment on one
``mujoco.batch`` (:class:`twin.gym.vector.TwinVectorEnv`), ``twins`` the code both run,
``core`` the cohorts of rigs on the batch.  docs/learning.md.
"""

from __future__ import annotations

from twin.gym.registration import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "register_envs"]

register_envs()
