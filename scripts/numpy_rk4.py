"""A hand-written peer of the twin: fixed-step RK4 of eqs. (37)-(39) in plain numpy.

This is the program a control engineer would otherwise write: the same controller and
reference, 2.9 kHz zero-order hold, ideal sensors, the Sec IV uncertainty torque held per period,
and RK4 with the twin's physics step (period / 4).  ``scripts/bench.py`` times it against
the twin; ``tests/test_peer.py`` uses it to cross-check the twin's trajectory.

Usage: python scripts/numpy_rk4.py [DURATION]
"""

from __future__ import annotations

import sys

import numpy as np

from twin.controllers.base import Controller, Observation
from twin.controllers.references import Reference
from twin.plant.config import SAMPLE_RATE_HZ, PlantConfig
from twin.plant.dynamics import accelerations
from twin.plant.params import ArmParams
from twin.rig.uncertainty import uncertainty_torque


def simulate_rk4(
    controller: Controller,
    params: ArmParams,
    *,
    reference: Reference,
    duration: float,
    rate: float = SAMPLE_RATE_HZ,
    substeps: int = 4,
    uncertainty: bool = True,
    torque_max: float = np.inf,
) -> dict[str, np.ndarray]:
    """Integrates the closed loop; returns t, z, q, zd, qd, u at the samples (N,)."""
    n = round(duration * rate)
    h = 1.0 / (rate * substeps)
    cfg = PlantConfig(uncertainty=True)  # the Sec IV amplitudes, from their one source
    x = np.zeros(4)  # z, q, zd, qd
    out = {k: np.zeros(n) for k in ("t", "z", "q", "zd", "qd", "u")}
    obs = Observation.zeros(1)
    controller.reset()

    def deriv(s: np.ndarray, torque: float) -> np.ndarray:
        zdd, qdd = accelerations(params, s[1], s[2], s[3], torque)
        return np.array([s[2], s[3], zdd, qdd])

    for k in range(n):
        t = k / rate
        obs.t[0], obs.z[0], obs.q[0], obs.zd[0], obs.qd[0] = t, x[0], x[1], x[2], x[3]
        reference(obs.t, obs.q_ref, obs.qd_ref, obs.qdd_ref)
        u = float(np.clip(controller(obs)[0], -torque_max, torque_max))
        tau = u
        if uncertainty:
            tau += float(
                uncertainty_torque(
                    params,
                    t,
                    x[1],
                    x[2],
                    x[3],
                    u,
                    cfg.uncertainty_f,
                    cfg.uncertainty_b,
                    cfg.uncertainty_hz,
                )
            )
        for key, value in zip(("t", "z", "q", "zd", "qd", "u"), (t, *x, u), strict=True):
            out[key][k] = value
        for _ in range(substeps):
            k1 = deriv(x, tau)
            k2 = deriv(x + 0.5 * h * k1, tau)
            k3 = deriv(x + 0.5 * h * k2, tau)
            k4 = deriv(x + h * k3, tau)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return out


def main() -> None:
    """Runs the peer on the paper-sim SMC case and prints the RMS tracking error."""
    from twin.controllers.passive import SlidingMode
    from twin.controllers.references import CosineTracking
    from twin.plant.nominal import NOMINAL

    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
    ref = CosineTracking()
    log = simulate_rk4(SlidingMode(NOMINAL), NOMINAL, reference=ref, duration=duration)
    qr, qd, qdd = (np.zeros_like(log["t"]) for _ in range(3))
    ref(log["t"], qr, qd, qdd)
    print(f"rms error {np.degrees(np.sqrt(np.mean((log['q'] - qr) ** 2))):.4f} deg")


if __name__ == "__main__":
    main()
