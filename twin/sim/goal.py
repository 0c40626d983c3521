"""What a scenario asks of the controller, handed to it in every observation.

A :class:`Goal` holds the elbow reference (a callable ``ref(t, q, qd, qdd)`` writing q_d,
q_d', q_d'' for (B,) times, see ``twin.controllers.references``), the final targets and
whether the run is a two-step positioning (Sec II), whose phase the observation reports.
The engine evaluates the reference at every sample and logs it (channels ``q_ref``,
``qd_ref``, ``qdd_ref``), so metrics never depend on what a controller echoes back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


@dataclasses.dataclass(frozen=True)
class Goal:
    """The scenario's reference and targets.

    Attributes:
        reference: ``ref(t, q, qd, qdd)`` for (B,) arrays, or None (no reference: NaN).
        q_target: Final elbow target [rad], scalar or (B,) (NaN: none).
        z_target: Final shoulder target [rad], scalar or (B,) (NaN: none).
        two_step: Report the two-step phase (1 elbow free, 2 locked) in ``obs.phase``.
    """

    reference: Callable[..., Any] | None = None
    q_target: ArrayLike = np.nan
    z_target: ArrayLike = np.nan
    two_step: bool = False

    def targets(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """(q_target, z_target) as (B,) float arrays."""
        return (
            np.broadcast_to(np.asarray(self.q_target, dtype=float), (size,)).copy(),
            np.broadcast_to(np.asarray(self.z_target, dtype=float), (size,)).copy(),
        )
