"""Why the tracking error falls as the payload grows: each effect alone, then together.

Runs the SMC on eq. (45) for 4 s with one non-ideal effect at a time (the others made
negligible: 10^7-count encoders, 24-bit converters, no tachometer noise, no friction) and
prints the RMS elbow error at 0, 0.45 and 0.9 kg of payload, then the correlation between
the error the 25 Hz elbow-rate filter causes and the error the payload causes.  The result
is discussed in docs/claims.md.

Usage: python scripts/payload_error.py
"""

from __future__ import annotations

import numpy as np

import twin
from twin.controllers.passive import SlidingMode
from twin.controllers.references import CosineTracking
from twin.sim.goal import Goal

#: Every sensor and converter effect made negligible, friction off.
FINE = dict(
    friction=False, tach_noise_std=0.0, tach_resolution=1e-6, converter_bits=24,
    encoder_counts=10**7,
)  # fmt: skip
CASES = {
    "realistic rig": {},
    "fine sensors, 25 Hz elbow-rate filter": FINE,
    "fine sensors, 400 Hz elbow-rate filter": {**FINE, "velocity_filter_hz": 400.0},
    "realistic, 24-bit converters, wide tachometer": {
        "converter_bits": 24,
        "tach_resolution": 1e-6,
    },
}


def error_deg(**config: object) -> np.ndarray:
    """The SMC's elbow error q - q_d [deg], (N,), on the tracking task for a plant config."""
    run = twin.simulate(
        controller=SlidingMode(),
        duration=4.0,
        config=twin.PlantConfig(**config),
        goal=Goal(CosineTracking()),
    )
    return np.degrees(run.log.q - run.log.q_ref)


def rms(x: np.ndarray) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(x * x)))


def main() -> None:
    """Prints the table and the correlation."""
    for name, config in CASES.items():
        cells = [
            f"{m:.2f} kg {rms(error_deg(**config, payload_mass=m)):.3f}" for m in (0, 0.45, 0.9)
        ]
        print(f"{name:48s} " + "   ".join(cells))
    lag = error_deg(**FINE)
    load = error_deg(**FINE, velocity_filter_hz=400.0, payload_mass=0.9)
    both = error_deg(**FINE, payload_mass=0.9)
    print(
        f"filter lag alone {rms(lag):.3f} deg, payload alone {rms(load):.3f} deg, both "
        f"{rms(both):.3f} deg (the two alone added: {rms(lag + load):.3f} deg); "
        f"correlation {np.corrcoef(lag, load)[0, 1]:+.3f}"
    )


if __name__ == "__main__":
    main()
