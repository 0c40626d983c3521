"""Rig logs whose truth is known, for the replay and calibration tests (docs/calibration.md).

Each log is a twin run with perturbed plant parameters (:data:`TRUE`) and a noisier
tachometer than the default (three A/D counts rms, :data:`TACH_NOISE`), written in rig
log format v1: the calibration must find :data:`TRUE` from the logs alone.
"""

from __future__ import annotations

import math

import numpy as np

from twin.controllers.base import ControllerBase, Observation
from twin.plant.config import TACH_RESOLUTION, PlantConfig
from twin.rig.logs import RigLog
from twin.scenarios.runs import run_scenario
from twin.sim.export import log_from_run
from twin.sim.simulate import simulate

#: Three tachometer counts rms (the default is one): a ripple a real tachometer can have.
TACH_NOISE = 3 * TACH_RESOLUTION
#: The "rig": payload, friction 20 % / 30 % above the MJCF's, tachometer gain and offset,
#: brake latencies 1.5 x the defaults.
TRUE = {
    "payload_mass": 0.25,
    "friction_coulomb": 0.6,
    "friction_viscous": 0.13,
    "tach_bias": 0.003,
    "tach_scale": 1.02,
    "brake_engage_latency": 0.03,
    "brake_release_latency": 0.015,
}
DURATION = 6.0  # s, the length of a test log
#: Brake commands of the locked-elbow log: engage while the elbow swings, release while the
#: shoulder pushes (so both latencies move the elbow).
BRAKE_SCHEDULE = ((1.2, True), (2.3, False), (3.2, True), (4.3, False))


class Pulses(ControllerBase):
    """Open-loop shoulder torque: cosine pulses of +-amp [N m], 1 s long, starting each 2 s."""

    def __init__(self, amp: float = 2.0) -> None:
        super().__init__()
        self.amp = amp

    def __call__(self, obs: Observation) -> np.ndarray:
        """The torque at ``obs.t`` [N m], (B,)."""
        phase = np.mod(obs.t, 2.0)
        sign = np.where(np.mod(np.floor(obs.t / 2.0), 2.0) == 0, 1.0, -1.0)
        pulse = 0.5 * (1.0 - np.cos(2.0 * math.pi * phase))
        return np.where(phase < 1.0, sign * self.amp * pulse, 0.0)


def free_log(seed: int = 1) -> RigLog:
    """6 s of the tracking scenario under SMC (elbow free), on the perturbed plant."""
    done = run_scenario(
        "tracking",
        ["smc"],
        duration=DURATION,
        seed=seed,
        values={**TRUE, "tach_noise_std": TACH_NOISE},
    )
    return log_from_run(next(iter(done.runs.values())).result)


def brake_log(seed: int = 2) -> RigLog:
    """6 s of shoulder pulses with the brake engaged and released twice, perturbed plant."""
    result = simulate(
        controller=Pulses(),
        duration=DURATION,
        config=PlantConfig(**TRUE, tach_noise_std=TACH_NOISE),
        brake_schedule=BRAKE_SCHEDULE,
        seed=seed,
    )
    return log_from_run(result)
