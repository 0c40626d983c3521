"""The cross-entropy method (CEM) on a linear tracking policy, numpy only.

On the twin's Gymnasium vector environment: each iteration runs one episode of every
sub-environment at once, one ``mujoco.batch`` call per control period.  Sub-environment 0
runs the current mean policy (its return is the training curve), the others policies drawn
from a Gaussian around it; every sub-environment of an iteration has the same seed (the
same plant and noise: the ranking compares policies, not plants), a new one each
iteration.  The best ``--elite`` refit the Gaussian (mean, and standard deviation plus a
decaying extra noise).  Observations are normalised by their running mean and standard
deviation, frozen after ``--normalize`` iterations.  The policy is
``a = W (s - mu) / sd + b``, the torque ``a`` x the motor's rating (the environment's
``action="normalized"``).

    python examples/learn/train.py --out examples/learn/randomized.npz --randomize
    python examples/learn/train.py --out examples/learn/nominal.npz

The file holds the weights (w, b, mu, sd), the settings and the training curve (per
iteration: the mean policy's return, wall time, diverged episodes, episode length);
``policy.py`` loads it as a controller.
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
    """Running mean and variance of the observations (Welford)."""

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
    """CEM iterations; returns the weights, the normaliser and the curve."""
    env = TwinVectorEnv(args.envs, "tracking", duration=args.duration, action="normalized",
                        randomize=RANDOMIZE if args.randomize else None,
                        autoreset_mode="disabled")  # fmt: skip
    size = env.single_observation_space.shape[0] + 1  # weights and the bias
    rng = np.random.default_rng(args.seed)
    mean, std = np.zeros(size), np.full(size, args.spread)
    stats, mu, sd = Stats(size - 1), np.zeros(size - 1), np.ones(size - 1)
    curve, start, first = [], time.perf_counter(), 0
    if args.init is not None:  # go on from a saved policy: its mean, normaliser, curve
        with np.load(args.init) as f:
            mean = np.append(f["w"], f["b"])
            mu, sd, old = f["mu"].copy(), f["sd"].copy(), f["curve"]
            if old.shape[1] == 4:  # a file of one phase: its episodes' length added
                length = json.loads(str(f["settings"]))["duration"]
                old = np.column_stack([old, np.full(len(old), length)])
        curve, first = [tuple(row) for row in old], len(old)
        start -= old[-1, 2]
        std = np.full(size, args.spread)
    for it in range(first, first + args.iterations):
        thetas = mean + std * rng.standard_normal((args.envs, size))
        thetas[0] = mean
        seed = int(rng.integers(2**31))
        returns = rollouts(env, thetas, mu, sd, [seed] * args.envs, stats)
        elite = thetas[np.argsort(-returns)[: args.elite]]
        extra = args.extra * max(0.0, 1.0 - (it - first) / (0.75 * args.iterations))
        mean, std = elite.mean(axis=0), elite.std(axis=0) + extra
        if it < args.normalize and args.init is None:
            mu, sd = stats.mean.copy(), stats.sd()
        diverged = int((returns <= DIVERGED).sum())
        row = (it, float(returns[0]), time.perf_counter() - start, diverged, args.duration)
        curve.append(row)
        print(f"iteration {it:3d}  mean policy's return {returns[0]:12.2f}  best "
              f"{returns.max():12.2f}  diverged {diverged:3d}  {curve[-1][2]:7.1f} s",
              flush=True)  # fmt: skip
    return {"w": mean[:-1], "b": mean[-1], "mu": mu, "sd": sd, "curve": np.array(curve)}


def main() -> None:
    """Parses the arguments, trains, saves."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="the weights file (.npz)")
    p.add_argument("--randomize", action="store_true", help="randomise the plant per episode")
    p.add_argument("--envs", type=int, default=64, help="sub-environments: the population")
    p.add_argument("--elite", type=int, default=12, help="best policies that refit the mean")
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--duration", type=float, default=2.0, help="episode length [s]")
    p.add_argument("--spread", type=float, default=0.3, help="initial std of the weights")
    p.add_argument("--extra", type=float, default=0.02, help="extra std, decaying to 0")
    p.add_argument("--normalize", type=int, default=5, help="iterations updating mu, sd")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init", type=Path, help="go on from this weights file (--spread: its std)")
    args = p.parse_args()
    found = train(args)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    settings["randomize_ranges"] = RANDOMIZE if args.randomize else None
    np.savez(args.out, **found, settings=json.dumps(settings))
    print(f"saved {args.out}: w = {np.array2string(found['w'], precision=4)}, b = {found['b']:.4f}")


if __name__ == "__main__":
    main()
