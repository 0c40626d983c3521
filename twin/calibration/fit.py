"""Plant calibration by simulation error over rig logs: :func:`calibrate`.

The fitted parameters (:data:`FITTABLE`, named as in the sweeps) change the twin; every log
is replayed open loop (``twin.calibration.replay``) and the twin's sensors are compared with
the rig's.  The optimizer is MuJoCo's own Levenberg-Marquardt with box bounds,
``mujoco.minimize.least_squares``, on a smooth residual (docs/calibration.md):

* encoders: the twin's true angle from the start, in counts, minus the middle of the rig's
  count interval (count + 0.5): a quantized reading has no useful derivative;
* tachometer: ``(tach_scale z' + tach_bias) / resolution`` of the twin's true rate minus
  the rig's count, on the samples where the rig's A/D was not clipped;

each channel divided by its pooled rig range and the square root of its sample count, so
the cost is the sum over channels of the squared NRMSE (the replay's measure, unquantized).
Jacobians are forward differences with a step per parameter (:data:`FITTABLE`), all
perturbed plants of one log in one batch; the tachometer's gain and offset change no
dynamics and cost no simulation.  The horizon grows (1 s, 2 s, 4 s, ... of each log's fit
part): open-loop replays of the passive elbow part ways fast with wrong parameters, and a
short horizon keeps the first steps in the basin of the answer.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from twin.calibration.replay import replay_batch
from twin.plant.config import PlantConfig
from twin.rig.logs import RigLog, format_constants
from twin.sim.engine import variant_result

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Fittable:
    """How a parameter is fitted.

    Attributes:
        step: Finite-difference step (and the optimizer's scale) [the parameter's unit].
        lower: Lower bound of the search.
        upper: Upper bound of the search.
        dynamics: Whether it changes the simulated motion (False: a sensor mapping only).
    """

    step: float
    lower: float
    upper: float
    dynamics: bool = True


PERIOD = 1.0 / 2900.0
#: The parameters ``--fit`` accepts.  Steps: about 1 % of the nominal value or of the
#: quantity it adds to (forward differences on a smooth replay need steps well above the
#: replay's rounding and well below its curvature); latencies step one control period (the
#: brake acts at whole samples, so a smaller step sees no change).  Bounds: the physical
#: domain, cut to what a rig of this size can have.
FITTABLE: dict[str, Fittable] = {
    "payload_mass": Fittable(0.01, 0.0, 5.0),
    "friction_coulomb": Fittable(0.005, 0.0, 10.0),
    "friction_viscous": Fittable(0.002, 0.0, 5.0),
    "I1_scale": Fittable(0.01, 0.2, 5.0),
    "I2_scale": Fittable(0.01, 0.2, 5.0),
    "m2_scale": Fittable(0.01, 0.2, 5.0),
    "lc2_scale": Fittable(0.01, 0.2, 2.0),
    "brake_engage_latency": Fittable(PERIOD, 0.0, 0.3),
    "brake_release_latency": Fittable(PERIOD, 0.0, 0.3),
    "tach_scale": Fittable(0.002, 0.5, 2.0, dynamics=False),
    "tach_bias": Fittable(0.0005411, -0.5, 0.5, dynamics=False),
}


def current_value(config: PlantConfig, name: str) -> float:
    """A parameter's value in ``config`` (friction None: the MJCF's)."""
    value = getattr(config, name)
    if value is None:  # friction_viscous / friction_coulomb: the MJCF's damping, frictionloss
        from twin.plant.mjcf import build_model

        model = build_model(config)
        value = model.dof_damping[0] if name == "friction_viscous" else model.dof_frictionloss[0]
    return float(value)


@dataclasses.dataclass(frozen=True)
class Target:
    """One log's data for the residual (the first ``n`` samples).

    Attributes:
        log: The rig log cut to ``n`` samples.
        config: The plant before calibration.
        state: Start state (z, q, zd, qd).
        enc_active, enc_passive: Rig counts + 0.5 (the middle of the interval), (n,).
        tach: Rig tachometer counts, (n,); ``tach_ok`` the samples not clipped, (n,) bool.
    """

    log: RigLog
    config: PlantConfig
    state: tuple[float, float, float, float]
    enc_active: Array
    enc_passive: Array
    tach: Array
    tach_ok: NDArray[np.bool_]


def head(log: RigLog, n: int) -> RigLog:
    """The first ``n`` samples of a log."""
    cut = {k: getattr(log, k)[:n] for k in ("t", "dac", "enc_active", "enc_passive", "tach")}
    return dataclasses.replace(log, **cut, brake=log.brake[:n])


def target(log: RigLog, config: PlantConfig, state: Sequence[float], n: int) -> Target:
    """The residual's data of the first ``n`` samples of ``log``."""
    c = format_constants()
    part = head(log, n)
    tach = part.tach.astype(float)
    return Target(
        log=part,
        config=config,
        state=tuple(float(s) for s in state),  # type: ignore[arg-type]
        enc_active=part.enc_active + 0.5,
        enc_passive=part.enc_passive + 0.5,
        tach=tach,
        tach_ok=(tach > c["code_min"]) & (tach < c["code_max"]),
    )


@dataclasses.dataclass(frozen=True)
class Motion:
    """A replay's true motion, (n,) each: angles from the start [rad] and shoulder rate."""

    z: Array
    q: Array
    zd: Array


def simulate(t: Target, configs: Sequence[PlantConfig]) -> list[Motion]:
    """Replays ``t.log`` on each config (one batch); a failed run holds its last value."""
    batch = replay_batch(t.log, configs, t.state, channels=("z", "q", "zd"))
    out = []
    n = len(t.log.t)
    for i in range(len(configs)):
        log = variant_result(batch, i).log
        rows = []
        for x in (log.z, log.q, log.zd):
            x = np.array(x[:n], dtype=float)
            bad = ~np.isfinite(x)
            if bad.any():  # a failed replay: hold the last finite value (a large residual)
                k = int(np.argmax(bad))
                x[k:] = x[k - 1] if k > 0 else 0.0
            if len(x) < n:
                x = np.concatenate([x, np.full(n - len(x), x[-1])])
            rows.append(x)
        out.append(Motion(rows[0] - rows[0][0], rows[1] - rows[1][0], rows[2]))
    return out


@dataclasses.dataclass(frozen=True)
class Weights:
    """Per channel: 1 / (pooled rig range x sqrt(pooled sample count)); 0 drops it."""

    enc_active: float
    enc_passive: float
    tach: float


def weights(targets: Sequence[Target]) -> Weights:
    """The channel weights of :class:`Weights` over all targets (a constant channel: 0)."""

    def one(values: list[Array]) -> float:
        x = np.concatenate(values)
        span = float(np.ptp(x)) if x.size else 0.0
        return 0.0 if span == 0 or x.size == 0 else 1.0 / (span * math.sqrt(x.size))

    return Weights(
        one([t.enc_active for t in targets]),
        one([t.enc_passive for t in targets]),
        one([t.tach[t.tach_ok] for t in targets]),
    )


def residual_of(t: Target, m: Motion, w: Weights, scale: float, bias: float) -> Array:
    """The weighted residual of one log's replay (see the module docstring), (3n',)."""
    c = format_constants()
    res, tres = c["encoder_resolution"], c["tach_resolution"]
    tach = (scale * m.zd[t.tach_ok] + bias) / tres - t.tach[t.tach_ok]
    return np.concatenate(
        [
            w.enc_active * (m.z / res - t.enc_active),
            w.enc_passive * (m.q / res - t.enc_passive),
            w.tach * tach,
        ]
    )


Progress = Callable[[str], None]


class Problem:
    """The least-squares problem over several logs: residual and Jacobian at x.

    Args:
        targets: One per log (their first samples, see :func:`target`).
        names: Fitted parameters (keys of :data:`FITTABLE`), x in this order.
    """

    def __init__(self, targets: Sequence[Target], names: Sequence[str]) -> None:
        self.targets, self.names = list(targets), tuple(names)
        self.w = weights(self.targets)
        self.evaluations = 0  # simulated log-runs, for the report

    def _values(self, x: Array) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def _config(self, t: Target, x: Array) -> PlantConfig:
        dyn = {n: v for n, v in self._values(x).items() if FITTABLE[n].dynamics}
        return t.config.replace(**dyn) if dyn else t.config

    def _sensor(self, t: Target, x: Array) -> tuple[float, float]:
        v = self._values(x)
        return v.get("tach_scale", t.config.tach_scale), v.get("tach_bias", t.config.tach_bias)

    def residual(self, x: Array) -> Array:
        """Residuals at x (n,) -> (m,), or at k points x (n, k) -> (m, k) in one batch each."""
        points = x.reshape(len(self.names), -1)
        blocks = []
        for t in self.targets:
            motions = simulate(t, [self._config(t, p) for p in points.T])
            self.evaluations += len(motions)
            blocks.append(
                np.stack(
                    [
                        residual_of(t, m, self.w, *self._sensor(t, p))
                        for m, p in zip(motions, points.T, strict=True)
                    ],
                    axis=1,
                )
            )
        out = np.concatenate(blocks, axis=0)
        return out[:, 0] if x.ndim == 1 else out

    def jacobian(self, x: Array, r: Array) -> Array:
        """Forward differences (m, n): the dynamic parameters' plants of a log in one batch.

        A step that would leave the bounds is taken backwards.  The tachometer's gain and
        offset enter the residual linearly and are differentiated exactly.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        r = np.asarray(r, dtype=float).reshape(-1)
        steps = np.array([FITTABLE[n].step for n in self.names])
        upper = np.array([FITTABLE[n].upper for n in self.names])
        steps = np.where(x + steps > upper, -steps, steps)
        dyn = [i for i, n in enumerate(self.names) if FITTABLE[n].dynamics]
        jac = np.zeros((len(r), len(x)))
        row = 0
        for t in self.targets:
            size = len(residual_of(t, _still(t), self.w, 1.0, 0.0))
            base = r[row : row + size]
            points = [x + steps[i] * np.eye(len(x))[i] for i in dyn]
            motions = simulate(t, [self._config(t, p) for p in points]) if dyn else []
            self.evaluations += len(motions)
            for i, m in zip(dyn, motions, strict=True):
                jac[row : row + size, i] = (residual_of(t, m, self.w, *self._sensor(t, x)) - base)
                jac[row : row + size, i] /= steps[i]
            self._sensor_columns(t, x, jac[row : row + size])
            row += size
        return jac

    def _sensor_columns(self, t: Target, x: Array, jac: Array) -> None:
        """The exact columns of tach_scale and tach_bias (tach block only)."""
        wanted = [n for n in ("tach_scale", "tach_bias") if n in self.names]
        if not wanted:
            return
        tres = format_constants()["tach_resolution"]
        zd = simulate(t, [self._config(t, x)])[0].zd[t.tach_ok]
        self.evaluations += 1
        start = 2 * len(t.log.t)
        for name in wanted:
            d = zd if name == "tach_scale" else np.ones_like(zd)
            jac[start:, self.names.index(name)] = self.w.tach * d / tres


def _still(t: Target) -> Motion:
    """A motion of the right length (for sizes)."""
    n = len(t.log.t)
    return Motion(np.zeros(n), np.zeros(n), np.zeros(n))
