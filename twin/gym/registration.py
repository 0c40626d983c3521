"""The environment ids of the twin in Gymnasium's registry (cheap: nothing is built)."""

from __future__ import annotations

import gymnasium

#: Gymnasium id -> task.
ENV_IDS = {
    "twin/Tracking-v0": "tracking",
    "twin/Step-v0": "step",
    "twin/Position-v0": "position",
    "twin/PaperSim-v0": "paper-sim",
}


def register_envs() -> None:
    """Registers every id once: the single and the vector entry point, the task as kwarg.

    The environments truncate their episodes themselves (``duration``), so no
    ``TimeLimit`` wrapper is registered.
    """
    for env_id, task in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            env_id,
            entry_point="twin.gym.env:TwinEnv",
            vector_entry_point="twin.gym.vector:TwinVectorEnv",
            kwargs={"task": task},
        )
