"""A twin run as a rig log (format v2, docs/rig-logs.md): :func:`log_from_run`.

``twin export-log`` writes what this returns; the format itself (:class:`RigLog`, the reader
and the writer) is the rig's, ``twin.rig.logs``.
"""

from __future__ import annotations

import functools

import numpy as np

from twin.plant.arm import Arm
from twin.rig.logs import RigLog, brake_commands, code_limits, columns_of
from twin.sim.log import SimResult


def log_from_run(result: SimResult) -> RigLog:
    """A twin run as a v2 log of its arm.

    ``dac_<motor>`` = rint(u_applied / torque_per_code) clipped to the codes; encoders from
    the true angles relative to the start, floor((theta - theta_0) / res) (the twin's own
    encoder reads floor(theta / res) of the absolute angle: the two are equal for theta_0 =
    0 and differ by at most one count otherwise); ``tach_<motor>`` = rint(measured rate /
    tach_res), the twin's tachometer A/D count (noise included; the true rate on an ideal
    plant), clipped; ``brake_<joint>`` from :func:`twin.rig.logs.brake_commands`.  A failed
    run's log ends before its first non-finite sample.  The units are the arm's
    description's (:func:`units`): a run with other converter, encoder or tachometer
    resolutions is logged in them, as a rig's data acquisition would convert its readings.
    """
    log, config = result.log, result.config
    arm, layout = log.layout.arm, log.layout
    unit = units(arm)
    angles = [log.arrays[s][: log.length] for s in arm.symbols]
    motors = [arm.names[i] for i in arm.motor_index]
    rates = {
        arm.names[i]: log.arrays[f"{arm.symbols[i]}d_meas"][: log.length] for i in arm.motor_index
    }
    applied = [log.arrays[c][: log.length] for c in layout.group("u_applied")]
    torques = dict(zip(motors, applied, strict=True))
    every = [*angles, *rates.values(), *torques.values()]
    finite = np.logical_and.reduce([np.isfinite(x) for x in every])
    n = len(finite) if finite.all() else int(np.argmin(finite))
    if n == 0:
        raise ValueError("the run has no finite sample to log")
    counts: dict[str, np.ndarray] = {}
    for name, u in torques.items():
        lo, hi = unit[f"dac_{name}"][1:]
        counts[f"dac_{name}"] = np.clip(np.rint(u[:n] / unit[f"dac_{name}"][0]), lo, hi)
    for name, x in zip(arm.names, angles, strict=True):
        counts[f"enc_{name}"] = np.floor((x[:n] - x[0]) / unit[f"enc_{name}"][0])
    for name, rate in rates.items():
        if f"tach_{name}" in unit:
            res, lo, hi = unit[f"tach_{name}"]
            counts[f"tach_{name}"] = np.clip(np.rint(rate[:n] / res), lo, hi)
    counts = {k: v.astype(np.int64) for k, v in counts.items()}
    for k, i in enumerate(arm.brake_index):
        applied = np.asarray(log.arrays[layout.group("brake")[k]][:n], dtype=bool)
        counts[f"brake_{arm.names[i]}"] = brake_commands(applied, config, arm.joints[i])
    order = columns_of(arm)[1:]
    return RigLog(
        t=np.array(log.t[:n], dtype=float),
        counts={k: counts[k] for k in order},
        sample_rate_hz=config.sample_rate_hz,
        arm=arm,
        start={name: float(x[0]) for name, x in zip(arm.names, angles, strict=True)},
    )


@functools.lru_cache(maxsize=16)
def units(arm: Arm) -> dict[str, tuple[float, float, float]]:
    """Each column's (SI value per count, lowest count, highest count), the description's.

    ``dac_<motor>``: N m per code (the rated torque over half the codes); ``enc_<joint>``:
    rad per count (2 pi / encoder_counts; no bounds: +-inf); ``tach_<motor>``: rad/s per
    count.  On the paper's arm these are :func:`twin.rig.logs.format_constants`'.  Computed
    once per arm (a model build; the calibration's residual reads them at every
    evaluation): do not change the dict returned.
    """
    from twin.plant.mjcf import build_model, resolve

    out: dict[str, tuple[float, float, float]] = {}
    full_scale = resolve(build_model(arm=arm), arm).torque_maxes  # the MJCF's, to the bit
    codes = code_limits(arm)  # the format's code ranges (the reader's)
    for i, full in zip(arm.motor_index, full_scale, strict=True):
        j = arm.joints[i]
        lo, hi = codes[f"dac_{j.name}"]
        out[f"dac_{j.name}"] = (full / -lo, lo, hi)  # full scale over half the codes
        if j.tach_resolution:
            out[f"tach_{j.name}"] = (j.tach_resolution, *codes[f"tach_{j.name}"])
    for j in arm.joints:
        out[f"enc_{j.name}"] = (2.0 * np.pi / j.encoder_counts, -np.inf, np.inf)
    return out
