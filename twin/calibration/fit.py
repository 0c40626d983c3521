"""Plant calibration by simulation error over rig logs: :func:`calibrate`.

The fitted parameters (:data:`twin.calibration.fittable.FITTABLE`, named as in the sweeps)
change the twin; every log is replayed open loop (``twin.calibration.replay``) and the
twin's sensors are compared with the rig's.  The optimizer is MuJoCo's own
Levenberg-Marquardt with box bounds, ``mujoco.minimize.least_squares``, on a smooth
residual (docs/calibration.md):

* encoders: the twin's true angle from the start, in counts, minus the middle of the rig's
  count interval (count + 0.5): a quantized reading has no useful derivative;
* tachometer: ``(tach_scale z' + tach_bias) / resolution`` of the twin's true rate minus
  the rig's count, on the samples where the rig's A/D was not clipped;

each channel divided by its pooled rig range and the square root of its sample count, so
the cost is the sum over channels of the squared NRMSE (the replay's measure, unquantized).
Jacobians are forward differences with a step per parameter
(:data:`twin.calibration.fittable.FITTABLE`), all perturbed plants of one log in one
batch; the tachometer's gain and offset change no dynamics and cost no simulation.  The
horizon grows (1 s, 2 s, 4 s, ... of each log's fit part): open-loop replays of the
passive elbow part ways fast with wrong parameters, and a short horizon keeps the first
steps in the basin of the answer.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from twin.calibration.fittable import fittable
from twin.calibration.replay import replay_batch
from twin.plant.arm import Arm, paper_arm
from twin.plant.config import (
    JOINT_FIELDS,
    JOINT_FRICTION,
    LINK_SCALE,
    PlantConfig,
    per_part,
)
from twin.plant.mjcf import shoulder_friction
from twin.rig.logs import RigLog
from twin.scenarios.parameters import parts
from twin.sim.engine import variant_result
from twin.sim.export import units

Array = NDArray[np.float64]


def with_values(config: PlantConfig, values: Mapping[str, float]) -> PlantConfig:
    """``config`` with fitted values, the per-link and per-joint ones included."""
    plain = {k: v for k, v in values.items() if not per_part(k)}
    return config.replace(**plain, **parts(values, config)) if values else config


def current_value(config: PlantConfig, name: str, arm: Arm | None = None) -> float:
    """A parameter's value in ``config`` (friction None: the MJCF's) on ``arm``."""
    if LINK_SCALE.fullmatch(name):
        i, kind = LINK_SCALE.fullmatch(name).groups()  # type: ignore[union-attr]
        return config.link_factor(int(i), kind)
    if JOINT_FRICTION.fullmatch(name):
        joint, kind = JOINT_FRICTION.fullmatch(name).groups()  # type: ignore[union-attr]
        value = config.friction_of(joint, kind)
        if value is None:  # the description's
            j = (arm or paper_arm()).joints[(arm or paper_arm()).names.index(joint)]
            value = j.friction_coulomb if kind == "friction_coulomb" else j.friction_viscous
        return float(value)
    value = getattr(config, name)
    if value is None and name in JOINT_FIELDS:  # the description's (the paper's joint)
        value = config.of(name)
    if value is None:  # friction_viscous / friction_coulomb: the MJCF's damping, frictionloss
        viscous, coulomb = shoulder_friction(config)
        value = viscous if name == "friction_viscous" else coulomb
    return float(value)


@dataclasses.dataclass(frozen=True)
class Target:
    """One log's data for the residual (the first ``n`` samples), for any arm.

    Attributes:
        log: The rig log cut to ``n`` samples.
        config: The plant before calibration.
        state: Start state (2n,): angles, then rates (the paper's: z, q, zd, qd).
        counts: Each compared channel's rig counts, in the residual's order (every
            ``enc_<joint>`` + 0.5, the middle of the interval; then every ``tach_<motor>``),
            (n,) each.
        ok: Per tachometer channel, the samples not clipped, (n,) bool.
    """

    log: RigLog
    config: PlantConfig
    state: tuple[float, ...]
    counts: dict[str, Array]
    ok: dict[str, NDArray[np.bool_]]

    @property
    def size(self) -> int:
        """The residual's length for this log."""
        return sum(
            int(self.ok[k].sum()) if k in self.ok else len(v) for k, v in self.counts.items()
        )


def target(log: RigLog, config: PlantConfig, state: Sequence[float], n: int) -> Target:
    """The residual's data of the first ``n`` samples of ``log``."""
    part = log.head(n)
    unit = units(log.arm)
    counts: dict[str, Array] = {}
    ok: dict[str, NDArray[np.bool_]] = {}
    for key, values in part.counts.items():
        if key.startswith("enc_"):
            counts[key] = values + 0.5
    for key, values in part.counts.items():
        if key.startswith("tach_"):
            counts[key] = values.astype(float)
            _, lo, hi = unit[key]
            ok[key] = (counts[key] > lo) & (counts[key] < hi)
    return Target(part, config, tuple(float(s) for s in state), counts, ok)


@dataclasses.dataclass(frozen=True)
class Motion:
    """A replay's true motion, (n,) each, by channel name.

    ``enc_<joint>``: the joint's angle from the start [rad]; ``tach_<motor>``: the motor
    joint's rate [rad/s].
    """

    values: dict[str, Array]


def replay_motions(t: Target, configs: Sequence[PlantConfig]) -> list[Motion]:
    """Replays ``t.log`` on each config (one batch); a failed run holds its last value."""
    arm = t.log.arm
    source = {f"enc_{j}": s for j, s in zip(arm.names, arm.symbols, strict=True)}
    source |= {f"tach_{arm.names[i]}": f"{arm.symbols[i]}d" for i in arm.motor_index}
    source = {k: v for k, v in source.items() if k in t.counts}
    batch = replay_batch(t.log, configs, t.state, channels=tuple(source.values()))
    out = []
    n = len(t.log.t)
    for i in range(len(configs)):
        log = variant_result(batch, i).log
        values = {}
        for key, channel in source.items():
            x = np.array(log.arrays[channel][: log.length][:n], dtype=float)
            bad = ~np.isfinite(x)
            if bad.any():  # a failed replay: hold the last finite value (a large residual)
                k = int(np.argmax(bad))
                x[k:] = x[k - 1] if k > 0 else 0.0
            if len(x) < n:
                x = np.concatenate([x, np.full(n - len(x), x[-1])])
            values[key] = x - x[0] if key.startswith("enc_") else x
        out.append(Motion(values))
    return out


def weights(targets: Sequence[Target]) -> dict[str, float]:
    """Per channel: 1 / (pooled rig range x sqrt(pooled sample count)); 0 drops it."""

    def one(values: list[Array]) -> float:
        x = np.concatenate(values)
        span = float(np.ptp(x)) if x.size else 0.0
        return 0.0 if span == 0 or x.size == 0 else 1.0 / (span * math.sqrt(x.size))

    return {
        key: one([t.counts[key][t.ok[key]] if key in t.ok else t.counts[key] for t in targets])
        for key in targets[0].counts
    }


def residual_of(t: Target, m: Motion, w: Mapping[str, float], scale: float, bias: float) -> Array:
    """The weighted residual of one log's replay (see the module docstring), (size,)."""
    unit = units(t.log.arm)
    parts = []
    for key, rig in t.counts.items():
        res = unit[key][0]
        if key in t.ok:  # a tachometer: its gain and offset before the A/D
            keep = t.ok[key]
            parts.append(w[key] * ((scale * m.values[key][keep] + bias) / res - rig[keep]))
        else:
            parts.append(w[key] * (m.values[key] / res - rig))
    return np.concatenate(parts)


Progress = Callable[[str], None]


class Problem:
    """The least-squares problem over several logs: residual and Jacobian at x.

    Args:
        targets: One per log (their first samples, see :func:`target`).
        names: Fitted parameters (keys of :data:`twin.calibration.fittable.FITTABLE`), x in
            this order.
    """

    def __init__(self, targets: Sequence[Target], names: Sequence[str]) -> None:
        self.targets, self.names = list(targets), tuple(names)
        self.w = weights(self.targets)
        self.evaluations = 0  # simulated log-runs, for the report
        self.primed: tuple[Array, Array] | None = None  # (x, J) known before the first call
        self._last: tuple[Array, list[Motion]] | None = None  # the last residual's x, motions

    def _values(self, x: Array) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def _config(self, t: Target, x: Array) -> PlantConfig:
        dyn = {n: v for n, v in self._values(x).items() if fittable(n).dynamics}
        return with_values(t.config, dyn)

    def _sensor(self, t: Target, x: Array) -> tuple[float, float]:
        v = self._values(x)
        return v.get("tach_scale", t.config.tach_scale), v.get("tach_bias", t.config.tach_bias)

    def residual(self, x: Array) -> Array:
        """Residuals at x (n,) -> (m,), or at k points x (n, k) -> (m, k) in one batch each."""
        points = x.reshape(len(self.names), -1)
        blocks, last = [], []
        for t in self.targets:
            motions = replay_motions(t, [self._config(t, p) for p in points.T])
            self.evaluations += len(motions)
            last.append(motions[0])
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
        self._last = (np.array(x, dtype=float), last) if x.ndim == 1 else None
        return out[:, 0] if x.ndim == 1 else out

    def jacobian(self, x: Array, r: Array) -> Array:
        """Forward differences (m, n): the dynamic parameters' plants of a log in one batch.

        A step that would leave the bounds is taken backwards.  The tachometer's gain and
        offset enter the residual linearly and are differentiated exactly, from the rate of
        the plant at x: the last :meth:`residual`'s run when it was at x (the optimizer asks
        for the Jacobian where it has just evaluated the residual), else simulated in the
        same batch (the same bits either way: a batch's runs are independent).
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        r = np.asarray(r, dtype=float).reshape(-1)
        if self.primed is not None and np.array_equal(self.primed[0], x):
            return self.primed[1].copy()
        steps = np.array([fittable(n).step for n in self.names])
        upper = np.array([fittable(n).upper for n in self.names])
        steps = np.where(x + steps > upper, -steps, steps)
        dyn = [i for i, n in enumerate(self.names) if fittable(n).dynamics]
        sensor = [n for n in ("tach_scale", "tach_bias") if n in self.names]
        jac = np.zeros((len(r), len(x)))
        row = 0
        last = self._last[1] if self._last and np.array_equal(self._last[0], x) else None
        for n_t, t in enumerate(self.targets):
            size = t.size
            base = r[row : row + size]
            here = sensor and last is None  # the rate at x is simulated with the steps
            points = ([x] if here else []) + [x + steps[i] * np.eye(len(x))[i] for i in dyn]
            motions = replay_motions(t, [self._config(t, p) for p in points]) if points else []
            self.evaluations += len(motions)
            if sensor:
                at_x = motions.pop(0) if here else last[n_t]  # type: ignore[index]
                self._sensor_columns(t, at_x, sensor, jac[row : row + size])
            for i, m in zip(dyn, motions, strict=True):
                diff = residual_of(t, m, self.w, *self._sensor(t, x)) - base
                jac[row : row + size, i] = diff / steps[i]
            row += size
        return jac

    def _sensor_columns(self, t: Target, m: Motion, names: list[str], jac: Array) -> None:
        """The exact columns of tach_scale and tach_bias (the tachometers' blocks only)."""
        unit = units(t.log.arm)
        start = 0
        for key, rig in t.counts.items():
            if key not in t.ok:
                start += len(rig)
                continue
            rate = m.values[key][t.ok[key]]
            stop = start + len(rate)
            for name in names:
                d = rate if name == "tach_scale" else np.ones_like(rate)
                jac[start:stop, self.names.index(name)] = self.w[key] * d / unit[key][0]
            start = stop


#: A parameter whose one step (FITTABLE) changes the residual's norm by less than this
#: fraction is not in the logs (friction from a log where the shoulder never moves): 1e-3
#: of the residual, where the residual at a good fit is sensor noise and quantization.
NO_INFORMATION = 1e-3
#: |correlation| above this: the logs tell the two parameters apart poorly.
CORRELATED = 0.95
#: Levenberg-Marquardt settings (mujoco.minimize.least_squares, its column scaling
#: x_scale='jac'; with fixed scales = the steps it crawled: 20 iterations where 'jac' took
#: 4, on two 1 s logs and 7 parameters): a relative step of 1e-4
#: ends a stage (0.1 g of payload, 0.05 mN m of friction); mu grows tenfold on a rejected
#: step (its default 1.26 spends dozens of 6 s replays near the optimum, where the
#: objective is flat to its rounding); at most 20 iterations a stage.
XTOL, MU_FACTOR, MAX_ITER = 1e-4, 10.0, 20
#: The first horizon [s]; each stage doubles it until the fit part of every log is in.
FIRST_HORIZON = 1.0


@dataclasses.dataclass(frozen=True)
class Stage:
    """One horizon of the fit: horizon [s], iterations, cost at its end, its x."""

    horizon: float
    iterations: int
    cost: float
    x: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Fit:
    """What :func:`fit` found.

    Attributes:
        names: Fitted parameters, in x order.
        start: Their values before, (n,).
        value: Their estimates, (n,).
        std: Standard deviations from the Jacobian at the estimate, (n,) (NaN: none).
        correlation: (n, n) correlations (NaN rows for a parameter without information).
        warnings: One line per identifiability problem.
        stages: The horizons of the fit.
        evaluations: Log replays simulated.
    """

    names: tuple[str, ...]
    start: Array
    value: Array
    std: Array
    correlation: Array
    warnings: tuple[str, ...]
    stages: tuple[Stage, ...]
    evaluations: int


def fit_length(samples: int, holdout: float) -> int:
    """Samples of a log the fit sees: the first (1 - holdout), at least 2."""
    return max(2, int((1.0 - holdout) * samples))


def horizons(lengths: Sequence[int], rate: float) -> list[float]:
    """1 s, 2 s, 4 s, ... [s]: doubling while below half the longest fit part, then that part."""
    longest = max(lengths) / rate
    out, h = [], FIRST_HORIZON
    while 2.0 * h < longest:
        out.append(h)
        h *= 2.0
    return [*out, longest]


def statistics(problem: Problem, x: Array, r: Array, jac: Array) -> tuple[Array, Array, list[str]]:
    """Standard deviations, correlations and identifiability warnings at x.

    The covariance is s^2 (J^T J)^-1 with s^2 = |r|^2 / (m - n), over the parameters the
    logs carry information on (the others: NaN).  It takes the residuals as independent;
    a simulation error is correlated over many samples, so the figures are a lower bound
    (docs/calibration.md).
    """
    names, n = problem.names, len(problem.names)
    steps = np.array([fittable(k).step for k in names])
    norm = float(np.linalg.norm(r)) or 1.0
    sens = np.linalg.norm(jac, axis=0) * steps / norm
    warnings = [
        f"{k}: the logs carry no information on it (one step of {fittable(k).step:.3g} changes "
        f"the fit by {100 * s:.2g} %, under {100 * NO_INFORMATION:g} %); kept at its start value"
        for k, s in zip(names, sens, strict=True)
        if s < NO_INFORMATION
    ]
    ok = sens >= NO_INFORMATION
    std, corr = np.full(n, np.nan), np.full((n, n), np.nan)
    if ok.any():
        j = jac[:, ok]
        s2 = float(r @ r) / max(1, len(r) - int(ok.sum()))
        cov = s2 * np.linalg.pinv(j.T @ j)
        d = np.sqrt(np.maximum(np.diag(cov), 0.0))
        std[ok] = d
        idx = np.flatnonzero(ok)
        sub = cov / np.outer(d, d) if (d > 0).all() else np.full_like(cov, np.nan)
        corr[np.ix_(idx, idx)] = sub
    for i, k in enumerate(names):
        if ok[i] and std[i] > 0.5 * max(abs(x[i]), fittable(k).typical):
            warnings.append(f"{k}: poorly determined (std {std[i]:.3g} for {x[i]:.4g})")
        for j2 in range(i + 1, n):
            if ok[i] and ok[j2] and abs(corr[i, j2]) > CORRELATED:
                warnings.append(
                    f"{k} and {names[j2]} are correlated (r = {corr[i, j2]:+.3f}): the logs "
                    "tell them apart poorly"
                )
    return std, corr, warnings


def fit(
    logs: Sequence[RigLog],
    config: PlantConfig,
    states: Sequence[Sequence[float]],
    names: Sequence[str],
    *,
    holdout: float = 0.25,
    progress: Callable[[float, float, str], None] | None = None,
) -> Fit:
    """Fits ``names`` to the first 1 - ``holdout`` of every log together.

    Args:
        logs: The rig logs (one sample rate).
        config: The plant before calibration (its values are the start).
        states: Each log's start state (z, q, zd, qd).
        names: Parameters to fit (keys of :data:`twin.calibration.fittable.FITTABLE`).
        holdout: Fraction of each log's end left out of the fit (for validation), [0, 1).
        progress: Called as ``progress(done, total, note)`` per stage.

    Returns:
        The :class:`Fit` (parameters without information stay at their start values).
    """
    rate = logs[0].sample_rate_hz
    lengths = [fit_length(len(log.t), holdout) for log in logs]
    x0 = np.array([current_value(config, k, logs[0].arm) for k in names])

    def problem(names_: Sequence[str], x: Array, horizon: float) -> Problem:
        cfg = with_values(config, dict(zip(names, x.tolist(), strict=True)))
        n = [min(k, round(horizon * rate)) for k in lengths]
        targets = [target(g, cfg, s, k) for g, s, k in zip(logs, states, n, strict=True)]
        return Problem(targets, names_)

    x, stages, evaluations = x0.copy(), [], 0
    plan = horizons(lengths, rate)
    for done, h in enumerate(plan):
        stage, evaluations = _stage(problem, names, x, h, evaluations)
        if stage is not None:
            stages.append(stage)
        if progress is not None:
            progress(done + 1, len(plan), f"horizon {h:g} s")
    end = problem(names, x, max(lengths) / rate)
    r = end.residual(x)
    std, corr, warnings = statistics(end, x, r, end.jacobian(x, r))
    evaluations += end.evaluations
    return Fit(tuple(names), x0, x, std, corr, tuple(warnings), tuple(stages), evaluations)


def _stage(
    problem: Callable[[Sequence[str], Array, float], Problem],
    names: Sequence[str],
    x: Array,
    horizon: float,
    evaluations: int,
) -> tuple[Stage | None, int]:
    """One horizon: the parameters this horizon has information on, fitted (x updated).

    A parameter without information here (the brake's engage latency before the first
    engage) is left out of this stage: with a zero Jacobian column the optimizer's column
    scaling is undefined.
    """
    import mujoco.minimize as minimize

    check = problem(names, x, horizon)
    r = check.residual(x)
    jac = check.jacobian(x, r)
    steps = np.array([fittable(k).step for k in names])
    sens = np.linalg.norm(jac, axis=0) * steps / (float(np.linalg.norm(r)) or 1.0)
    idx = np.flatnonzero(sens >= NO_INFORMATION)
    evaluations += check.evaluations
    if idx.size == 0:
        return None, evaluations
    free = [names[i] for i in idx]
    p = problem(free, x, horizon)
    p.primed = (x[idx].copy(), jac[:, idx])
    xf, trace = minimize.least_squares(
        x[idx],
        p.residual,
        bounds=[
            np.array([fittable(k).lower for k in free]),
            np.array([fittable(k).upper for k in free]),
        ],
        jacobian=p.jacobian,
        x_scale="jac",
        mu_factor=MU_FACTOR,
        xtol=XTOL,
        max_iter=MAX_ITER,
        verbose=0,
    )
    x[idx] = xf
    cost = float(trace[-1].objective) if trace else float(0.5 * r @ r)
    return Stage(horizon, len(trace), cost, tuple(x.tolist())), evaluations + p.evaluations
