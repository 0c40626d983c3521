"""A learned linear policy as a twin controller: ``examples/learn/policy.py:Randomized``.

``train.py`` (beside this file) trains the weights on the Gymnasium vector environment and
saves them (``randomized.npz``: with domain randomisation; ``nominal.npz``: without).  Here
they become a controller of the twin's contract (docs/controllers.md), so ``twin run`` and
``twin score`` judge the learned policy beside sliding mode:

    twin run tracking --controller examples/learn/policy.py:Randomized --controller smc
    twin score --controller examples/learn/policy.py:Randomized --controller smc --out card

The policy is the environment's: ``a = W (s - mu) / sd + b`` on the observation s = (z, q,
zd, qd, brake, q_d, q_d', q_d'') of ``twin/Tracking-v0``, the torque ``a`` x the motor's
rating (229.585 N m, the environment's ``action="normalized"``).  numpy only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: The motor's rated torque at the shoulder [N m] (64 x 508 x 7.0615518e-3, the D/A's range).
RATED = 229.5851712


def features(obs) -> np.ndarray:
    """The environment's observation rows from the twin's ``Observation``: (8, B)."""
    return np.stack([obs.z, obs.q, obs.zd, obs.qd, obs.brake.astype(float),
                     obs.q_ref, obs.qd_ref, obs.qdd_ref])  # fmt: skip


class LinearPolicy:
    """A linear policy loaded from a ``.npz`` of ``train.py`` (keys w, b, mu, sd).

    Args:
        path: The weights file.
    """

    def __init__(self, path: str | Path) -> None:
        with np.load(path) as f:
            self.w, self.b = f["w"].astype(float), float(f["b"])
            self.mu, self.sd = f["mu"].astype(float), f["sd"].astype(float)

    def reset(self) -> None:
        """No state."""

    def __call__(self, obs) -> np.ndarray:
        """The shoulder torque [N m], (B,)."""
        s = (features(obs) - self.mu[:, None]) / self.sd[:, None]
        return (self.w @ s + self.b) * RATED


class Randomized(LinearPolicy):
    """The policy trained with the plant randomised (``randomized.npz``)."""

    def __init__(self) -> None:
        super().__init__(HERE / "randomized.npz")


class Nominal(LinearPolicy):
    """The policy trained on the nominal plant only (``nominal.npz``)."""

    def __init__(self) -> None:
        super().__init__(HERE / "nominal.npz")
