"""What a controller sees and returns.  Controllers never import mujoco.

A controller is called once per 2.9 kHz sample with an :class:`Observation` (the sampled
sensor readings, as the rig's computer has them) and returns the commanded shoulder torque
[N m], shape (B,).  The twin holds it over the period (zero-order hold).  A controller that
also wants to drive the brake implements ``brake_command(obs) -> (B,) bool`` (True = engage).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclasses.dataclass
class Observation:
    """One sample of the rig's sensors for a batch of B arms.  Arrays are reused in place.

    Attributes:
        t: Sample time [s], shape (B,).
        z: Active (shoulder) encoder angle [rad], shape (B,).
        q: Passive (elbow) encoder angle [rad], shape (B,).
        zd: Active tachometer rate [rad/s], shape (B,).
        qd: Passive filtered-derivative rate [rad/s], shape (B,).
        brake: Brake engaged (the elbow is locked), shape (B,), bool.
    """

    t: Array
    z: Array
    q: Array
    zd: Array
    qd: Array
    brake: NDArray[np.bool_]

    @classmethod
    def zeros(cls, size: int) -> Observation:
        """An observation of B = ``size`` arms, all zero, brake released."""
        return cls(*(np.zeros(size) for _ in range(5)), brake=np.zeros(size, dtype=bool))


def gain(
    name: str, value: ArrayLike, *, positive: bool = False, below: float | None = None
) -> Array:
    """A controller gain as a float array (scalar or (B,)), validated.

    Raises:
        ValueError: Not finite, negative (or zero if ``positive``), or not below ``below``.
    """
    arr = np.asarray(value, dtype=float)
    bad = ~np.isfinite(arr) | (arr <= 0 if positive else arr < 0)
    if below is not None:
        bad |= arr >= below
    if np.any(bad):
        rule = "> 0" if positive else ">= 0"
        rule += f" and < {below:g}" if below is not None else ""
        raise ValueError(f"{name} must be finite and {rule}, got {value!r}")
    return arr


@runtime_checkable
class Controller(Protocol):
    """Torque law: ``controller(obs) -> (B,) shoulder torque [N m]``."""

    def reset(self) -> None:
        """Clears internal state before a run."""

    def __call__(self, obs: Observation) -> Array:
        """Returns the commanded shoulder torque [N m], shape (B,)."""
        ...


class NoControl:
    """Zero torque: the arm coasts (or stays put)."""

    def __init__(self) -> None:
        self._out = np.zeros(1)

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Observation) -> Array:
        """Returns zeros of shape (B,)."""
        if self._out.shape != obs.t.shape:
            self._out = np.zeros(obs.t.shape)
        return self._out
