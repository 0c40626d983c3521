"""Augmented random search (ARS, Mania, Guy and Recht 2018, V2-t) of a linear tracking policy.

numpy only, on the twin's Gymnasium vector environment: each iteration runs 2 x K
episodes at once, one ``mujoco.batch`` call per control period, the policy's weights
perturbed +- nu delta_k for K random directions (each pair on the same plant and seed);
the b best directions move the weights.  Observations are normalised by running means and
standard deviations (V2).  The policy is ``a = W (s - mu) / sd + b``, the torque ``a`` x
the motor's rating (the environment's ``normalize_action``).

    python examples/learn/train.py --out examples/learn/randomized.npz --randomize
    python examples/learn/train.py --out examples/learn/nominal.npz

The file holds the weights (w, b, mu, sd), the settings and the training curve (mean
return of each iteration's episodes, wall time); ``policy.py`` loads it as a controller.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from twin.gym.vector import TwinVectorEnv

#: The randomisation of ``--randomize``: ranges as a sweep's (docs/sweeps.md).
RANDOMIZE = {
    "payload_mass": (0.0, 1.5),
    "tach_noise_std": (0.0, 0.005),
    "friction_coulomb": (0.0, 3.0),
    "compute_delay": (0, 3),
}
#: A diverged episode's return (far below any finished one's).
DIVERGED = -1e6


class Stats:
    """Running mean and variance of the observations (Welford, batched)."""

    def __init__(self, size: int) -> None:
        self.n, self.mean, self.m2 = 0, np.zeros(size), np.zeros(size)

    def add(self, x: np.ndarray) -> None:
        """Adds the rows of ``x`` (M, size)."""
        for row in x:
            self.n += 1
            d = row - self.mean
            self.mean += d / self.n
            self.m2 += d * (row - self.mean)

    def sd(self) -> np.ndarray:
        """Standard deviations, 1 where a coordinate never varied (the brake)."""
        var = self.m2 / max(self.n - 1, 1)
        return np.where(var > 1e-12, np.sqrt(var), 1.0)


def rollouts(env: TwinVectorEnv, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray,
             seeds: list[int], stats: Stats) -> np.ndarray:  # fmt: skip
    """Returns of one episode per sub-environment, policy ``thetas[i]`` = (w, b) on each."""
    obs, _ = env.reset(seed=seeds)
    w, b = thetas[:, :-1], thetas[:, -1]
    total, alive = np.zeros(env.num_envs), np.ones(env.num_envs, dtype=bool)
    k = 0
    while True:
        a = np.einsum("ij,ij->i", w, (obs - mu) / sd) + b
        obs, reward, term, trunc, _ = env.step(a[:, None])
        total += np.where(alive, reward, 0.0)
        total[term & alive] = DIVERGED
        alive &= ~term
        if k % 29 == 0:  # observations for the normaliser, every 10 ms
            stats.add(obs[alive])
        k += 1
        if (trunc | term).all() or not alive.any():
            return total


def train(args: argparse.Namespace) -> dict:
    """ARS iterations; returns the weights, the settings and the curve."""
    pairs = args.envs // 2
    env = TwinVectorEnv(2 * pairs, "tracking", duration=args.duration, normalize_action=True,
                        randomize=RANDOMIZE if args.randomize else None,
                        autoreset_mode="disabled")  # fmt: skip
    size = env.single_observation_space.shape[0]
    rng = np.random.default_rng(args.seed)
    theta, stats = np.zeros(size + 1), Stats(size)
    mu, sd = np.zeros(size), np.ones(size)
    curve, start = [], time.perf_counter()
    for it in range(args.iterations):
        delta = rng.standard_normal((pairs, size + 1))
        thetas = np.repeat(theta[None], 2 * pairs, axis=0)
        thetas[0::2] += args.noise * delta
        thetas[1::2] -= args.noise * delta
        seeds = [int(s) for s in np.repeat(rng.integers(2**31, size=pairs), 2)]
        returns = rollouts(env, thetas, mu, sd, seeds, stats)
        plus, minus = returns[0::2], returns[1::2]
        top = np.argsort(-np.maximum(plus, minus))[: args.top]
        spread = np.concatenate([plus[top], minus[top]]).std() or 1.0
        theta = theta + args.step / (args.top * spread) * ((plus[top] - minus[top]) @ delta[top])
        mu, sd = stats.mean.copy(), stats.sd()
        done = returns > DIVERGED
        mean = float(np.mean(returns[done])) if done.any() else DIVERGED
        curve.append((it, mean, time.perf_counter() - start, int((returns <= DIVERGED).sum())))
        print(f"iteration {it:3d}  mean return {mean:12.2f}  diverged {curve[-1][3]:3d}  "
              f"{curve[-1][2]:7.1f} s", flush=True)  # fmt: skip
    return {"w": theta[:-1], "b": theta[-1], "mu": mu, "sd": sd, "curve": np.array(curve)}


def main() -> None:
    """Parses the arguments, trains, saves."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="the weights file (.npz)")
    p.add_argument("--randomize", action="store_true", help="randomise the plant per episode")
    p.add_argument("--envs", type=int, default=64, help="sub-environments (2 per direction)")
    p.add_argument("--top", type=int, default=16, help="best directions used per update")
    p.add_argument("--iterations", type=int, default=25)
    p.add_argument("--duration", type=float, default=2.0, help="episode length [s]")
    p.add_argument("--step", type=float, default=0.02, help="step size alpha")
    p.add_argument("--noise", type=float, default=0.005, help="exploration noise nu")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    found = train(args)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    settings["randomize_ranges"] = RANDOMIZE if args.randomize else None
    np.savez(args.out, **found, settings=json.dumps(settings))
    print(f"saved {args.out}: w = {np.array2string(found['w'], precision=4)}, b = {found['b']:.4f}")


if __name__ == "__main__":
    main()
