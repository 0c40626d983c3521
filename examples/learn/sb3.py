"""PPO or SAC of Stable-Baselines3 on the twin's tracking environment (the ``[rl]`` extra).

    python -m pip install -e ".[rl]"
    python examples/learn/sb3.py --algo sac --steps 200000 --out sac_tracking

It trains on ``twin/Tracking-v0`` with torques normalised to [-1, 1] and 2 s episodes
(PPO on ``--envs`` single environments in Stable-Baselines3's own ``DummyVecEnv``: it has
no adapter for Gymnasium's vector API; SAC on one environment), saves the model and prints
the mean return of 5 evaluation episodes.  Not run by the tests (torch is large).
"""

from __future__ import annotations

import argparse

import gymnasium

import twin.gym  # noqa: F401  (registers the ids)

KWARGS = {"duration": 2.0, "action": "normalized"}


def main() -> None:
    """Parses the arguments, trains, evaluates, saves."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=("ppo", "sac"), default="sac")
    p.add_argument("--steps", type=int, default=200_000, help="environment steps")
    p.add_argument("--envs", type=int, default=8, help="PPO's parallel environments")
    p.add_argument("--out", default="sb3_tracking", help="the saved model (.zip added)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    if args.algo == "ppo":
        env = make_vec_env("twin/Tracking-v0", n_envs=args.envs, seed=args.seed, env_kwargs=KWARGS)
        model = PPO("MlpPolicy", env, seed=args.seed, verbose=1)
    else:
        env = gymnasium.make("twin/Tracking-v0", **KWARGS)
        model = SAC("MlpPolicy", env, seed=args.seed, verbose=1)
    model.learn(total_timesteps=args.steps)
    model.save(args.out)
    test = gymnasium.make("twin/Tracking-v0", **KWARGS)
    mean, std = evaluate_policy(model, test, n_eval_episodes=5)
    print(f"saved {args.out}.zip; mean return {mean:.1f} +- {std:.1f} over 5 episodes")


if __name__ == "__main__":
    main()
