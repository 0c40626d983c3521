"""What a scenario asks of the controller, handed to it in every observation.

A :class:`Goal` holds the references of the joints q = [q_act; q_pas] that the reduced
dynamics (10) control (``twin.plant.arm.Arm.q_index``; the paper's arm: the elbow), each
a callable ``ref(t, q, qd, qdd)`` writing q_d, q_d', q_d'' for (B,) times (see
``twin.controllers.references``), the final targets of the joints and whether the run is
a two-step positioning (Sec II), whose phase the observation reports.  The engine
evaluates the references at every sample and logs them (channels ``<s>_ref``,
``<s>d_ref``, ``<s>dd_ref``; the paper's ``q_ref``, ``qd_ref``, ``qdd_ref``), so metrics
never depend on what a controller echoes back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from twin.plant.arm import Arm, by_kind, two_link

Reference = Callable[..., Any]


@dataclasses.dataclass(frozen=True)
class Goal:
    """The scenario's references and targets.

    Attributes:
        reference: One reference per joint of q = [q_act; q_pas] (``Arm.q_index``; None
            for a joint without one), or one callable on an arm with r = 1 (the paper's
            elbow), or None (no reference: NaN).
        q_target: The paper's final elbow target q* [rad], scalar or (B,) (NaN: none);
            with ``z_target`` the two-link shorthand of ``targets``.
        z_target: The paper's final shoulder target z* [rad], scalar or (B,).
        two_step: Report the two-step phase (1 passive joints free, 2 all locked) in
            ``obs.phase``.
        targets: Every joint's final target [rad], (n,) or (B, n), joints base outwards
            (NaN: none); on any arm.  Not together with ``q_target``/``z_target``.
    """

    reference: Reference | Sequence[Reference | None] | None = None
    q_target: ArrayLike = np.nan
    z_target: ArrayLike = np.nan
    two_step: bool = False
    targets: ArrayLike | None = None

    def references(self, arm: Arm) -> tuple[Reference | None, ...]:
        """One reference (or None) per joint of q = [q_act; q_pas] of ``arm``.

        Raises:
            ValueError: One callable on an arm with r > 1, or a sequence of the wrong length.
        """
        ref = self.reference
        if ref is None:
            return (None,) * arm.r
        if callable(ref):
            if arm.r != 1:
                raise ValueError(
                    f"goal: arm {arm.name!r} controls r = {arm.r} joints (q = "
                    f"{', '.join(arm.names[i] for i in arm.q_index)}): give one reference each"
                )
            return (ref,)
        refs = tuple(ref)
        if len(refs) != arm.r or not all(r is None or callable(r) for r in refs):
            raise ValueError(
                f"goal: need {arm.r} references (callables or None) for q = "
                f"{', '.join(arm.names[i] for i in arm.q_index)}, got {len(refs)}"
            )
        return refs

    def joint_targets(self, arm: Arm, size: int) -> np.ndarray:
        """Every joint's final target [rad] as a (B, n) float array (NaN: none).

        Raises:
            ValueError: ``targets`` and the two-link shorthand both given, the shorthand on
                an arm of another kind, or ``targets`` of the wrong shape.
        """
        shorthand = not (_is_nan(self.q_target) and _is_nan(self.z_target))
        if self.targets is not None:
            if shorthand:
                raise ValueError("goal: give targets or q_target/z_target, not both")
            value = np.asarray(self.targets, dtype=float)
            if value.shape[-1:] != (arm.n,) or value.ndim > 2:
                raise ValueError(f"goal: targets need shape (n,) or (B, n), n = {arm.n}")
            return np.broadcast_to(value, (size, arm.n)).copy()
        if not shorthand:
            return np.full((size, arm.n), np.nan)
        if not two_link(arm):
            raise ValueError(f"goal: q_target/z_target are the two-link shorthand; arm "
                             f"{arm.name!r} takes targets (one per joint)")  # fmt: skip
        q = np.broadcast_to(np.asarray(self.q_target, dtype=float), (size,))
        z = np.broadcast_to(np.asarray(self.z_target, dtype=float), (size,))
        return np.stack(by_kind(arm, z, q), axis=1)  # z at the motor, q at the passive joint


def _is_nan(value: ArrayLike) -> bool:
    arr = np.asarray(value, dtype=float)
    return bool(np.isnan(arr).all())
