"""The METRICS of a closed-loop run on any arm, per joint (pure functions of the log).

The paper's two-link arm keeps the scalar block of ``twin.scenarios.metrics`` (its JSON is
pinned); every other arm reports, for each joint of q = [q_act; q_pas]
(``Arm.q_index``), ``<joint>_rms_error_deg``, ``<joint>_max_error_deg`` and
``<joint>_final_error_deg`` against the reference the engine logged, and over all of them
the scalar names a sweep or a scorecard reads: ``rms_error_deg`` (the RMS over time and
joints), ``max_error_deg`` (the largest) and ``final_error_deg`` (the final error of
largest magnitude).  Torques are over every motor; each steering joint's range is
``<joint>_range_deg``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.plant.arm import Arm
from twin.rig.timing import TIME_EPS
from twin.scenarios.metrics import max_abs, reach_time, rms, settle_time
from twin.scenarios.registry import STEP_HOLD_FROM


def channel(log: Any, name: str) -> np.ndarray:
    """A channel's filled part."""
    return log.arrays[name][: log.length]


def q_errors(log: Any, arm: Arm) -> dict[str, np.ndarray]:
    """Each joint of q's error against its logged reference [rad], (N,) by joint name."""
    out = {}
    for i in arm.q_index:
        s = arm.symbols[i]
        out[arm.names[i]] = channel(log, s) - channel(log, f"{s}_ref")
    return out


def motion_metrics(log: Any, arm: Arm) -> dict[str, Any]:
    """Per-joint and overall errors [deg], torques [N m], ranges, reach time, saturations."""
    errors = q_errors(log, arm)
    has_ref = all(bool(np.isfinite(e).all()) for e in errors.values()) and log.length > 0
    out: dict[str, Any] = {}
    finals = []
    for name, err in errors.items():
        final = math.degrees(float(err[-1])) if has_ref else None
        out[f"{name}_rms_error_deg"] = math.degrees(rms(err)) if has_ref else None
        out[f"{name}_max_error_deg"] = math.degrees(max_abs(err)) if has_ref else None
        out[f"{name}_final_error_deg"] = final
        finals.append(final)
    stacked = np.array(list(errors.values()))
    out["rms_error_deg"] = math.degrees(rms(stacked)) if has_ref else None
    out["max_error_deg"] = math.degrees(max_abs(stacked)) if has_ref else None
    out["final_error_deg"] = max(finals, key=abs) if has_ref else None
    torque = np.array([channel(log, k) for k in log.layout.group("u_applied")])
    out["rms_torque_nm"], out["max_torque_nm"] = rms(torque), max_abs(torque)
    for i in arm.steer_index:
        z = channel(log, arm.symbols[i])
        span = [math.degrees(float(z.min())), math.degrees(float(z.max()))] if z.size else [0, 0]
        out[f"{arm.names[i]}_range_deg"] = span
    out["reach_time_s"], out["stays_in_layer"] = _reach(log, arm)
    for flag in ("dac_saturated", "tach_saturated"):
        total = sum(int(channel(log, k).sum()) for k in log.layout.group(flag))
        out[f"{flag}_samples"] = total
    return out


def _reach(log: Any, arm: Arm) -> tuple[float | None, bool]:
    """When every |s_i| first entered its boundary layer (telemetry ``s_<j>``, ``phi_<j>``)."""
    names = [arm.names[i] for i in arm.q_index]
    if not log.length or not all(f"s_{j}" in log.arrays and f"phi_{j}" in log.arrays
                                 for j in names):  # fmt: skip
        return None, False
    ratio = np.max([np.abs(channel(log, f"s_{j}")) / channel(log, f"phi_{j}") for j in names], 0)
    return reach_time(channel(log, "t"), ratio, np.ones_like(ratio))


def hold_errors(log: Any, arm: Arm, targets: np.ndarray) -> float | None:
    """Largest abs error [deg] of the joints of q from ``STEP_HOLD_FROM`` on (None: none)."""
    t = channel(log, "t")
    late = t >= STEP_HOLD_FROM - TIME_EPS
    q = list(arm.q_index)
    if not late.any() or not np.isfinite(targets[q]).all():
        return None
    worst = max(max_abs(channel(log, arm.symbols[i])[late] - targets[i]) for i in q)
    return math.degrees(worst) if math.isfinite(worst) else None


def position_success(
    log: Any, arm: Arm, targets: np.ndarray, tolerances: tuple[float, float], stop_hits: int
) -> dict[str, Any]:
    """Success and final errors per joint of a two-step run (the paper's rule, per joint).

    Success: every brake engaged at the end, every passive joint within ``tolerances[0]``
    and every motor joint within ``tolerances[1]`` [rad] of its target, no stop hit.
    ``time_s``: when the motor joints' largest error last entered its tolerance;
    ``position_error_deg``: the largest final passive-joint error (the scorecard's metric).
    """
    out: dict[str, Any] = {}
    ok = all(bool(channel(log, k)[-1]) for k in log.layout.group("brake")) and stop_hits == 0
    motor_err = []
    for i, name in enumerate(arm.names):
        err = channel(log, arm.symbols[i]) - targets[i]
        tol = tolerances[1] if arm.joints[i].is_motor else tolerances[0]
        ok = ok and abs(float(err[-1])) <= tol
        out[f"final_{name}_error_deg"] = math.degrees(float(err[-1]))
        if arm.joints[i].is_motor:
            motor_err.append(np.abs(err))
    worst = np.max(motor_err, axis=0)
    done = settle_time(channel(log, "t"), worst, tolerances[1]) if ok else None
    passive = [abs(out[f"final_{arm.names[i]}_error_deg"]) for i in arm.passive_index]
    return {"success": bool(ok), **out, "position_error_deg": max(passive), "time_s": done}
