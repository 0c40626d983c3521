"""What ``twin calibrate --fit`` accepts, and how each parameter is stepped and bounded.

Apart from the fit itself (``twin.calibration.fit``, which simulates), so that the command
line's help can name the parameters without importing the simulator.
"""

from __future__ import annotations

import dataclasses

from twin.plant.config import SAMPLE_RATE_HZ, TACH_RESOLUTION, per_part


@dataclasses.dataclass(frozen=True)
class Fittable:
    """How a parameter is fitted.

    Attributes:
        step: Finite-difference step (and the optimizer's scale) [the parameter's unit].
        lower: Lower bound of the search.
        upper: Upper bound of the search.
        typical: The size of a value that matters [unit]: a standard deviation above half
            of max(|value|, typical) is "poorly determined".
        dynamics: Whether it changes the simulated motion (False: a sensor mapping only).
    """

    step: float
    lower: float
    upper: float
    typical: float
    dynamics: bool = True


PERIOD = 1.0 / SAMPLE_RATE_HZ  # s, one control period of the rig (Sec V.A)
#: The parameters ``--fit`` accepts.  Steps: about 1 % of the nominal value or of the
#: quantity it adds to (forward differences on a smooth replay need steps well above the
#: replay's rounding and well below its curvature); latencies step one control period (the
#: brake acts at whole samples, so a smaller step sees no change).  Bounds: the physical
#: domain, cut to what a rig of this size can have.
FITTABLE: dict[str, Fittable] = {
    "payload_mass": Fittable(0.01, 0.0, 5.0, 0.1),
    "friction_coulomb": Fittable(0.005, 0.0, 10.0, 0.5),
    "friction_viscous": Fittable(0.002, 0.0, 5.0, 0.1),
    "I1_scale": Fittable(0.01, 0.2, 5.0, 1.0),
    "I2_scale": Fittable(0.01, 0.2, 5.0, 1.0),
    "m2_scale": Fittable(0.01, 0.2, 5.0, 1.0),
    "lc2_scale": Fittable(0.01, 0.2, 2.0, 1.0),
    "brake_engage_latency": Fittable(PERIOD, 0.0, 0.3, 0.01),
    "brake_release_latency": Fittable(PERIOD, 0.0, 0.3, 0.01),
    "tach_scale": Fittable(0.002, 0.5, 2.0, 1.0, dynamics=False),
    "tach_bias": Fittable(TACH_RESOLUTION, -0.5, 0.5, 0.01, dynamics=False),
}


#: What a per-link or per-joint parameter (``link3.mass_scale``, ``wrist.friction_coulomb``)
#: steps and is bounded by: its two-link namesake's.
PART_FITTABLE = {
    "mass_scale": "m2_scale",
    "inertia_scale": "I2_scale",
    "com_scale": "lc2_scale",
    "friction_coulomb": "friction_coulomb",
    "friction_viscous": "friction_viscous",
}


def fittable(name: str) -> Fittable:
    """A fitted parameter's step and bounds: :data:`FITTABLE`, or a part's namesake's.

    Raises:
        KeyError: Not a fitted parameter.
    """
    if name in FITTABLE:
        return FITTABLE[name]
    if per_part(name):
        return FITTABLE[PART_FITTABLE[name.split(".", 1)[1]]]
    raise KeyError(name)
