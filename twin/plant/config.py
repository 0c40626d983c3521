"""Configuration of the plant around the model: I/O board, sensors, brake timing, options.

Physical parameters of the arm live in its description only (``models/paper.toml``, read by
``twin.plant.arm``); so do the numbers of its converters, encoders, motor rating and brake
that the defaults below take (read from the paper's description, not typed again).  This
module holds what the description does not carry: the sample rate, the D/A's volts, the
elbow-rate filter, friction switches and the Sec IV uncertainty.  Every default is
documented in docs/assumptions.md with its source.

``ideal=True`` switches every sensor, converter, filter, latency and friction effect off:
the controller sees the true state, the motor applies the commanded torque exactly, and the
brake holds any torque (infinite rating, the paper's rigid lock of eq. (1)).
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from twin.plant.arm import Joint, paper_arm

_SHOULDER, _ELBOW = paper_arm().joints  # the paper's motor joint and its braked passive joint

SAMPLE_RATE_HZ = 2900.0  # Sec V.A: "sampling rate of 2.9 kHz"
#: Sec V.A: 1000 pulses/rev -> 0.006283 rad, no x4 decoding (models/paper.toml).
ENCODER_COUNTS_PER_REV = _SHOULDER.encoder_counts
#: Sec V.A: rad/s per A/D count at the shoulder (models/paper.toml).
TACH_RESOLUTION = _SHOULDER.tach_resolution
#: Sec V.A: 12-bit D/A and A/D on the DT2811-PGH (models/paper.toml's dac_bits).
CONVERTER_BITS = _SHOULDER.dac_bits
DAC_VOLTS = 5.0  # Sec V.A: D/A range +-5.0 V
MAX_ENCODER_COUNTS = 2**24  # counts per revolution: a 24-bit absolute encoder, the finest sold
#: The motor's rated joint torque [N m]: models/paper.toml's rated_torque (229.585 N m).
RATED_TORQUE = _SHOULDER.rated_torque
MAX_DELAY_SAMPLES = 1000  # a delay line's bound (0.34 s at 2.9 kHz); the paper gives no delay
DELAYS = ("compute_delay", "shoulder_encoder_delay", "elbow_encoder_delay", "tach_delay")
#: The brake's rating: the paper gives only its mass (m3 = 2.857 kg).  Assumptions, see
#: docs/assumptions.md: a spring-applied electromagnetic brake of about 3 kg holds some
#: 16-32 N m in catalogues; the twin takes the low end.  Dynamic (slip) torque is 70-85 %
#: of static in catalogues (0.8 in the usual sizing rule); the twin takes 0.75.  Both, and
#: the latencies (20 ms engage, 10 ms release), are models/paper.toml's.
BRAKE_HOLDING_TORQUE = _ELBOW.brake_holding_torque  # N m, static
BRAKE_KINETIC_RATIO = _ELBOW.brake_kinetic_ratio  # kinetic / static torque
BRAKE_ENGAGE_LATENCY = _ELBOW.brake_engage_latency  # s
BRAKE_RELEASE_LATENCY = _ELBOW.brake_release_latency  # s
#: The fields whose default (None) is each joint's number in the arm's description.
JOINT_FIELDS = (
    "encoder_counts",
    "tach_resolution",
    "tach_noise_std",
    "converter_bits",
    "brake_engage_latency",
    "brake_release_latency",
    "brake_holding_torque",
    "brake_kinetic_ratio",
)
#: Re-lock slip rate [rad/s]: about one control period of kinetic deceleration of the
#: elbow (T_k / I_eff / 2900 Hz = 0.17-0.22 rad/s), below which a slip cannot be resolved.
BRAKE_RELOCK_RATE = 0.25
#: Factors on the links' inertials (model inaccuracies; 1: Table 1).
SCALES = ("m1_scale", "m2_scale", "I1_scale", "I2_scale", "lc1_scale", "lc2_scale")
#: Any arm's per-link factors (``link<i>.<kind>_scale``, i from 1; the paper's names above
#: are aliases of links 1 and 2's) and per-joint friction (``<joint>.friction_coulomb``,
#: ``<joint>.friction_viscous``; the bare names set every motor joint's).
LINK_KINDS = ("mass", "inertia", "com")
FRICTION_KINDS = ("friction_viscous", "friction_coulomb")  # the cards' order of parts
LINK_SCALE = re.compile(rf"link([1-9][0-9]*)\.({'|'.join(LINK_KINDS)})_scale")
JOINT_FRICTION = re.compile(rf"([A-Za-z][A-Za-z0-9_-]*)\.({'|'.join(FRICTION_KINDS)})")
_ALIAS = {"mass": "m", "inertia": "I", "com": "lc"}


def per_part(name: str) -> bool:
    """Whether ``name`` is a per-link factor or a per-joint friction (dotted)."""
    return bool(LINK_SCALE.fullmatch(name) or JOINT_FRICTION.fullmatch(name))


#: Torque pulses (off by default): one per second per joint on average, Gaussian in time
#: with a 20 ms standard deviation - a push by hand lasts some 50-100 ms (an assumption,
#: docs/assumptions.md), in the manner of the double_pendulum benchmark's perturbations.
PERTURBATION_RATE = 1.0
PERTURBATION_WIDTH = 0.02


@dataclasses.dataclass(frozen=True, kw_only=True)
class PlantConfig:
    """Options of the simulated plant.  All fields are keyword-only, with defaults.

    Attributes:
        ideal: Turn every quantization, filter, D/A, latency and friction effect off.
        sample_rate_hz: Control/sampling rate [Hz].
        substeps: Physics steps per control period (positive integer).
        payload_mass: Payload mass at the payload body [kg] (0 = nominal arm).
        payload_distance: Elbow to payload [m] along link 2; None keeps the tip.
        friction: Harmonic-drive friction at the shoulder on/off.
        friction_viscous: Viscous coefficient [N m s/rad]; None keeps the description's.
        friction_coulomb: Coulomb level [N m]; None keeps the description's.
        encoder_counts: Encoder counts per revolution on every joint (None: each joint's
            from the arm's description; the fields of :data:`JOINT_FIELDS` all work so,
            read through :meth:`of`).
        tach_resolution: Tachometer A/D resolution of every motor [rad/s per count].
        tach_noise_std: Gaussian noise on the tachometer voltage, in rad/s, before the A/D
            (None: one count of each tachometer's A/D in the description, rms, also where
            ``tach_resolution`` changes the A/D).
        tach_scale: Gain error of the tachometer: the A/D sees tach_scale * z' + tach_bias
            (+ noise) [-]; 1 on the paper's rig (the twin's reading is the true rate).
        tach_bias: Offset of the tachometer [rad/s], before the A/D (0 by default).
        converter_bits: Bits of every D/A and tachometer A/D (None: the description's
            ``dac_bits`` and ``tach_bits``).
        dac_volts: D/A full scale [V]; +-dac_volts maps to +-rated joint torque.
        velocity_filter_hz: Cut-off of the 2nd-order Butterworth on the differentiated
            elbow encoder [Hz].
        brake_engage_latency: Delay from engage command to lock [s] (this and the other
            ``brake_*`` numbers: every brake's; None: each brake's description).
        brake_release_latency: Delay from release command to free [s].
        brake_holding_torque: Static holding torque of the brake [N m]: the locked elbow
            slips when the lock needs more.
        brake_kinetic_ratio: Kinetic (slip) torque / holding torque, in (0, 1]: the
            friction torque the slipping brake applies (same clamp force, lower friction
            coefficient; a reduced holding torque reduces it in proportion).
        brake_relock_rate: Slip rate [rad/s] below which a slipping (or engaging) brake
            locks.
        uncertainty: Apply the Sec IV uncertainty, eqs. (41)-(42), while the elbow is free.
        uncertainty_f: Amplitude on f (0.5 in the paper).
        uncertainty_b: Amplitude on b (0.2 in the paper).
        uncertainty_hz: Frequency of the sin term [Hz] (sin 6 pi t -> 3 Hz).
        uncertainty_cap: Bound on abs(disturbance torque) [N m]; None: the motor's rated
            joint torque from the description (229.585 N m).  Near the elbow's singularity the
            Sec IV torque f / b grows without bound; capped samples are counted.
        compute_delay: Computation delay [samples]: the command computed from sample k is
            applied from sample k + d (the D/A outputs 0 before the first one arrives).
        shoulder_encoder_delay: Delay of the shoulder encoder reading [samples].
        elbow_encoder_delay: Delay of the elbow encoder reading and of the elbow-rate
            estimate computed from it [samples].
        tach_delay: Delay of the tachometer reading [samples].
        overrun_probability: Chance per sample that the loop overruns: the sample's D/A
            update is missed and the previous command is held (drawn from a generator of
            its own, seeded from the run's seed).
        m1_scale, m2_scale: Factors on the masses of link 1 and link 2 (a model
            inaccuracy the controller, which keeps the nominal model, does not know).
        I1_scale, I2_scale: Factors on the links' inertias about their centres of mass.
        lc1_scale, lc2_scale: Factors on the distances of the links' centres of mass from
            their joints.
        torque_response: The motor's response k per sample to the D/A output,
            tau_k = tau_{k-1} + k (tau_DA - tau_{k-1}), in (0, 2]: 1 is immediate, below 1
            a lag, above 1 an overshoot (clipped to the rated torque).
        torque_noise_std: Gaussian noise on the applied joint torque [N m rms], per
            sample, after the D/A and the response (clipped to the rated torque).
        elbow_rate_noise_std: Gaussian noise on the elbow-rate estimate [rad/s rms], per
            sample, after the filter (the tachometer has ``tach_noise_std``).
        perturbation_torque: Peak of random Gaussian torque pulses on both joints [N m]:
            pulses arrive as a Poisson process on each joint, with a random sign.
        perturbation_rate: Mean pulses per second on each joint [1/s].
        perturbation_width: Standard deviation of a pulse's Gaussian shape in time [s].
        link_scales: Any arm's per-link factors, ``(("link3.mass_scale", 1.2), ...)``
            (:data:`LINK_SCALE`; kinds ``mass``, ``inertia`` about the centre of mass,
            ``com`` its distance from the joint); ``m1_scale`` ... ``lc2_scale`` are links
            1 and 2's (give one of the two names).
        joint_friction: Any arm's per-motor-joint friction, ``(("wrist.friction_coulomb",
            0.3), ...)`` [N m, N m s/rad] (:data:`JOINT_FRICTION`), over ``friction_*``.

    The delays, the overrun model, the factors, the torque response, the noises and the
    pulses are off by default (0 or 1) and act also with ``ideal=True`` (the ideal switch
    turns off what is on by default).  Each random effect draws from a generator of its
    own, seeded from the run's seed (turning one on leaves the others' numbers alone).
    """

    ideal: bool = False
    sample_rate_hz: float = SAMPLE_RATE_HZ
    substeps: int = 4
    payload_mass: float = 0.0
    payload_distance: float | None = None
    friction: bool = True
    friction_viscous: float | None = None
    friction_coulomb: float | None = None
    encoder_counts: int | None = None
    tach_resolution: float | None = None
    tach_noise_std: float | None = None
    tach_scale: float = 1.0
    tach_bias: float = 0.0
    converter_bits: int | None = None
    dac_volts: float = DAC_VOLTS
    velocity_filter_hz: float = 25.0
    brake_engage_latency: float | None = None
    brake_release_latency: float | None = None
    brake_holding_torque: float | None = None
    brake_kinetic_ratio: float | None = None
    brake_relock_rate: float = BRAKE_RELOCK_RATE
    uncertainty: bool = False
    uncertainty_f: float = 0.5
    uncertainty_b: float = 0.2
    uncertainty_hz: float = 3.0
    uncertainty_cap: float | None = None
    compute_delay: int = 0
    shoulder_encoder_delay: int = 0
    elbow_encoder_delay: int = 0
    tach_delay: int = 0
    overrun_probability: float = 0.0
    m1_scale: float = 1.0
    m2_scale: float = 1.0
    I1_scale: float = 1.0
    I2_scale: float = 1.0
    lc1_scale: float = 1.0
    lc2_scale: float = 1.0
    torque_response: float = 1.0
    torque_noise_std: float = 0.0
    elbow_rate_noise_std: float = 0.0
    perturbation_torque: float = 0.0
    perturbation_rate: float = PERTURBATION_RATE
    perturbation_width: float = PERTURBATION_WIDTH
    link_scales: tuple[tuple[str, float], ...] = ()
    joint_friction: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        self._check_parts()
        for name in ("substeps", "encoder_counts", "converter_bits"):
            value = getattr(self, name)
            if value is None and name != "substeps":
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PlantConfig.{name} must be a positive integer, got {value!r}")
        for name in DELAYS:
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int)
                or not 0 <= value <= MAX_DELAY_SAMPLES
            ):
                raise ValueError(
                    f"PlantConfig.{name} must be a whole number of samples in "
                    f"[0, {MAX_DELAY_SAMPLES}], got {value!r}"
                )
        for name in ("ideal", "friction", "uncertainty"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"PlantConfig.{name} must be True or False, got {getattr(self, name)!r}"
                )
        positive = (
            "sample_rate_hz",
            "tach_resolution",
            "dac_volts",
            "velocity_filter_hz",
            "uncertainty_hz",
            "uncertainty_cap",
            "brake_holding_torque",
            "brake_kinetic_ratio",
            "brake_relock_rate",
            *SCALES,
            "tach_scale",
            "torque_response",
            "perturbation_rate",
            "perturbation_width",
        )
        nonneg = (
            "payload_mass",
            "tach_noise_std",
            "brake_engage_latency",
            "brake_release_latency",
            "uncertainty_f",
            "uncertainty_b",
            "overrun_probability",
            "torque_noise_std",
            "elbow_rate_noise_std",
            "perturbation_torque",
        )
        optional_nonneg = ("payload_distance", "friction_viscous", "friction_coulomb")
        may_be_none = (*optional_nonneg, "uncertainty_cap", *JOINT_FIELDS)
        for name in positive + nonneg + optional_nonneg:
            value = getattr(self, name)
            if value is None and name in may_be_none:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"PlantConfig.{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0 or (name in positive and value == 0):
                bound = "> 0" if name in positive else ">= 0"
                raise ValueError(f"PlantConfig.{name} must be finite and {bound}, got {value!r}")
        if isinstance(self.tach_bias, bool) or not isinstance(self.tach_bias, int | float):
            raise ValueError(f"PlantConfig.tach_bias must be a number, got {self.tach_bias!r}")
        if not math.isfinite(self.tach_bias):
            raise ValueError(f"PlantConfig.tach_bias must be finite, got {self.tach_bias!r}")
        if self.velocity_filter_hz >= self.sample_rate_hz / 2:
            raise ValueError(
                f"PlantConfig.velocity_filter_hz must be below the Nyquist rate "
                f"{self.sample_rate_hz / 2:g} Hz, got {self.velocity_filter_hz!r}"
            )
        if self.overrun_probability > 1.0:
            p = self.overrun_probability
            raise ValueError(f"PlantConfig.overrun_probability must be in [0, 1], got {p!r}")
        if self.brake_kinetic_ratio is not None and self.brake_kinetic_ratio > 1.0:
            raise ValueError(
                "PlantConfig.brake_kinetic_ratio must be <= 1 (a brake slips at no more than "
                f"its holding torque), got {self.brake_kinetic_ratio!r}"
            )
        if self.torque_response > 2.0:
            raise ValueError(
                "PlantConfig.torque_response must be in (0, 2] (above 2 the motor's response "
                f"diverges), got {self.torque_response!r}"
            )
        if self.uncertainty_b >= 1.0:
            raise ValueError(f"PlantConfig.uncertainty_b must be < 1, got {self.uncertainty_b!r}")

    def _check_parts(self) -> None:
        """The per-link factors and per-joint frictions: names, values, no alias twice."""
        for field, pattern, positive in (
            ("link_scales", LINK_SCALE, True),
            ("joint_friction", JOINT_FRICTION, False),
        ):
            items = getattr(self, field)
            if not isinstance(items, tuple) or not all(
                isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str) for x in items
            ):
                raise ValueError(f"PlantConfig.{field} must be ((NAME, VALUE), ...), got {items!r}")
            names = [k for k, _ in items]
            for key, value in items:
                if not pattern.fullmatch(key):
                    raise ValueError(f"PlantConfig.{field}: {key!r} is not {pattern.pattern}")
                if names.count(key) > 1:
                    raise ValueError(f"PlantConfig.{field}: {key} is given twice")
                ok = not isinstance(value, bool) and isinstance(value, int | float)
                if not ok or not math.isfinite(value) or value < 0 or (positive and value == 0):
                    bound = "> 0" if positive else ">= 0"
                    raise ValueError(f"parameter {key} must be finite and {bound}, got {value!r}")
        for key, _ in self.link_scales:
            i, kind = LINK_SCALE.fullmatch(key).groups()  # type: ignore[union-attr]
            alias = f"{_ALIAS[kind]}{i}_scale"
            if int(i) <= 2 and getattr(self, alias) != 1.0:
                raise ValueError(f"give {alias} or {key}, not both (one is the other's name)")

    def link_factor(self, i: int, kind: str) -> float:
        """The factor on link ``i``'s (from 1) ``mass``, ``inertia`` or ``com``."""
        value = dict(self.link_scales).get(f"link{i}.{kind}_scale")
        if value is not None:
            return float(value)
        return getattr(self, f"{_ALIAS[kind]}{i}_scale") if i <= 2 else 1.0

    def friction_of(self, joint: str, kind: str) -> float | None:
        """A motor joint's ``friction_coulomb`` or ``friction_viscous`` (None: the arm's)."""
        value = dict(self.joint_friction).get(f"{joint}.{kind}")
        return getattr(self, kind) if value is None else float(value)

    # The effective switches: every consumer reads these, never the raw fields.
    @property
    def period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.sample_rate_hz

    @property
    def timestep(self) -> float:
        """Physics timestep [s], an exact integer fraction of the period."""
        return 1.0 / (self.sample_rate_hz * self.substeps)

    @property
    def use_friction(self) -> bool:
        """Whether the harmonic-drive friction acts."""
        return self.friction and not self.ideal

    @property
    def use_sensors(self) -> bool:
        """Whether encoders, tachometer A/D and the velocity filter are modelled."""
        return not self.ideal

    @property
    def use_dac(self) -> bool:
        """Whether the command goes through the quantizing D/A."""
        return not self.ideal

    def of(self, name: str, joint: Joint | None = None) -> Any:
        """A per-joint number: this config's where set, else the joint's description's.

        Args:
            name: A field of :data:`JOINT_FIELDS`, or ``dac_bits`` / ``tach_bits`` (both
                ``converter_bits`` where set).
            joint: The joint (default: the paper's shoulder for a motor's number, its
                elbow for a brake's).
        """
        own = "converter_bits" if name in ("dac_bits", "tach_bits") else name
        value = getattr(self, own)
        if value is not None:
            return value
        if joint is None:
            joint = _ELBOW if name.startswith("brake_") else _SHOULDER
        if name == "tach_noise_std":  # the analog signal's: one count of the description's
            return joint.tach_resolution  # A/D, rms (a finer A/D leaves the noise alone)
        return getattr(joint, name)

    def engage_latency(self, joint: Joint | None = None) -> float:
        """Effective brake engage latency [s] (default: the paper's elbow brake)."""
        return 0.0 if self.ideal else float(self.of("brake_engage_latency", joint))

    def release_latency(self, joint: Joint | None = None) -> float:
        """Effective brake release latency [s]."""
        return 0.0 if self.ideal else float(self.of("brake_release_latency", joint))

    def holding_torque(self, joint: Joint | None = None) -> float:
        """Effective static holding torque of a brake [N m] (infinite in the ideal case)."""
        return math.inf if self.ideal else float(self.of("brake_holding_torque", joint))

    @property
    def relock_rate(self) -> float:
        """Effective re-lock slip rate [rad/s] (infinite in the ideal case: never slips)."""
        return math.inf if self.ideal else self.brake_relock_rate

    def replace(self, **changes: object) -> PlantConfig:
        """Returns a copy with the given fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def ideal_config(**changes: object) -> PlantConfig:
    """Config with every non-ideal effect off, plus any field changes."""
    return PlantConfig(ideal=True, **changes)
