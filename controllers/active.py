"""Active-joint control while the brake locks the elbow: the arm is one rigid body.

With q locked, eq. (37) reduces to H11(q) z'' = u (C1 = 0 since q' = 0), so a PD law on
the shoulder with the inertia H11(q_measured) as feedforward scale gives the error
dynamics e'' + Kd e' + Kp e = 0 on the nominal model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from twin.controllers.base import Observation, gain
from twin.controllers.passive import KD, KP
from twin.controllers.references import Reference

from twin.plant.dynamics import mass_matrix
from twin.plant.params import ArmParams

Array = NDArray[np.float64]


class JointPD:
    """u = H11(q) ( z_d'' - Kd (z' - z_d') - Kp (z - z_d) ) for the shoulder.

    Args:
        params: Nominal arm parameters.
        reference: Desired shoulder trajectory z_d(t).
        kp: Position gain [1/s^2] (default 100: poles at -10 rad/s, as the passive laws).
        kd: Rate gain [1/s] (default 20).
    """

    telemetry_names = ("z_ref", "zd_ref", "zdd_ref")

    def __init__(
        self,
        params: ArmParams,
        reference: Reference,
        *,
        kp: ArrayLike = KP,
        kd: ArrayLike = KD,
    ) -> None:
        self.params, self.reference = params, reference
        self.kp, self.kd = gain("kp", kp), gain("kd", kd)
        self.telemetry: dict[str, Array] = {}
        self.out = np.zeros(0)

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Observation) -> Array:
        """Shoulder torque [N m], shape (B,)."""
        size = obs.t.shape[0]
        if self.out.shape[0] != size:
            self.telemetry = {k: np.zeros(size) for k in self.telemetry_names}
            self.out = np.zeros(size)
        tm = self.telemetry
        self.reference(obs.t, tm["z_ref"], tm["zd_ref"], tm["zdd_ref"])
        h11 = mass_matrix(self.params, obs.q)[0]
        acc = tm["zdd_ref"] - self.kd * (obs.zd - tm["zd_ref"]) - self.kp * (obs.z - tm["z_ref"])
        np.multiply(h11, acc, out=self.out)
        return self.out
