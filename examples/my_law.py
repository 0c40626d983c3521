"""my_law.py: your own controller, the one the README's tour runs, sweeps and scores.

A controller is any class with ``reset()`` and ``__call__(obs) -> torque`` (the whole
contract: docs/controllers.md).  This one steers the passive elbow through the dynamic
coupling: a PD on the elbow error, through the nominal model of eq. (39) (q'' = f + b u),
with the gains as constructor keywords, so every command sets them as ``ctrl.NAME``:

    twin run tracking --controller examples/my_law.py:MyLaw --set ctrl.kp=400
    twin sweep tracking --controller examples/my_law.py:MyLaw --grid ctrl.kp=100,400 --out kp
    twin score --controller examples/my_law.py:MyLaw --quick --out my-card

With its default gains (kp 100, kd 20) it is the built-in ``ctc`` written out.  Copy the
file, change the law, keep the two methods: every command takes it as
``--controller path/to/file.py:Class``.
"""

from __future__ import annotations

import numpy as np

from twin.controllers.base import ControllerBase, gain
from twin.plant.dynamics import reduced
from twin.plant.nominal import NOMINAL


class MyLaw(ControllerBase):
    """u = b^-1 (q_d'' - f - kd (q' - q_d') - kp (q - q_d)) on the nominal eq. (39).

    Args:
        kp: Proportional gain on the elbow error [1/s^2].
        kd: Derivative gain on the elbow rate error [1/s].
    """

    telemetry_names = ("e",)  # the elbow error [rad], logged as channel "e"
    batched_params = True  # kp, kd may be (B,) arrays: a sweep over them is one batch

    def __init__(self, kp: float = 100.0, kd: float = 20.0) -> None:
        super().__init__()
        self.kp = gain("kp", kp, positive=True)  # a float array; refused unless > 0
        self.kd = gain("kd", kd)  # refused unless >= 0

    def __call__(self, obs) -> np.ndarray:
        """The shoulder torque [N m], shape (B,), from what the sensors read."""
        e = np.subtract(obs.q, obs.q_ref)
        ed = np.subtract(obs.qd, obs.qd_ref)
        f, b = reduced(NOMINAL, obs.q, obs.zd, obs.qd)
        self.telemetry = {"e": e}
        return (obs.qdd_ref - f - self.kd * ed - self.kp * e) / b
