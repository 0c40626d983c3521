"""Metrics as pure functions of logged arrays (numpy only).

Errors are of the *true* elbow angle against the reference (the twin knows the truth;
the rig's own plots could only show the encoder's view, which differs by < 1 count).
Angles are reported in degrees, torques in N m, times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: The numeric headline metrics of a run (printed by ``twin run``, summarized by sweeps).
HEADLINE = (
    "rms_error_deg",
    "max_error_deg",
    "final_error_deg",
    "rms_torque_nm",
    "max_torque_nm",
    "reach_time_s",
    "error_change_deg",
    "time_s",
    "stop_time_s",
    "slip_angle_deg",
    "peak_brake_torque_nm",
)


def rms(x: ArrayLike) -> float:
    """Root mean square of ``x`` (0 for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def informative(metric: str, value: Any) -> bool:
    """Whether a metric's value tells a reader anything: the rule of tables and sweep PNGs.

    None (no reference, no sliding surface, a brake that never engaged) does not, nor a
    ``reach_time_s`` of 0: the run started inside the boundary layer with nothing to reach
    (eq. (45) tracking starts on its reference, s = 0, so its reach time is 0 by
    construction; a tracking run from another ``q0`` has a real one).  The JSON and CSV
    files keep every value as it is; ``twin run``'s table and a sweep's PNGs leave out a
    metric no run has an informative value of.
    """
    if value is None:
        return False
    return not (metric == "reach_time_s" and value == 0)


def max_abs(x: ArrayLike) -> float:
    """Max |x| (0 for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.abs(x).max()) if x.size else 0.0


def reach_time(t: ArrayLike, s: ArrayLike, phi: ArrayLike) -> tuple[float | None, bool]:
    """First time |s| <= Phi (entering the boundary layer) and whether it stays inside.

    Args:
        t: Sample times [s], shape (N,).
        s: Sliding variable [rad/s], shape (N,).
        phi: Boundary-layer thickness [rad/s], scalar or (N,).

    Returns:
        (time or None if it never enters, True if |s| <= Phi at every later sample).
    """
    t, s = np.asarray(t, dtype=float), np.asarray(s, dtype=float)
    inside = np.abs(s) <= phi
    if not inside.any():
        return None, False
    k = int(np.argmax(inside))
    return float(t[k]), bool(inside[k:].all())


def reach_time_bound(s0: float, phi: float, eta: float) -> float:
    """Upper bound on the reaching time from the sliding condition (23): (|s0| - Phi) / eta."""
    return max(abs(s0) - phi, 0.0) / eta


def settle_time(t: ArrayLike, err: ArrayLike, tol: float) -> float | None:
    """First time after which |err| <= tol for good (None if it never settles)."""
    t, err = np.asarray(t, dtype=float), np.asarray(err, dtype=float)
    outside = np.abs(err) > tol
    if not outside.any():
        return float(t[0]) if t.size else None
    last = int(np.nonzero(outside)[0][-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def error_change(err_payload: ArrayLike, err_nominal: ArrayLike) -> float:
    """RMS of the tracking-error change caused by a payload (Fig. 16), same units as input."""
    a, b = np.asarray(err_payload, dtype=float), np.asarray(err_nominal, dtype=float)
    n = min(a.size, b.size)
    return rms(a[:n] - b[:n])


def reduction(smc: float, ctc: float) -> float:
    """How much smaller the SMC figure is than CTC's, in percent (negative: larger)."""
    return 100.0 * (1.0 - smc / ctc) if ctc else float("nan")


def tracking_metrics(log: Any, q_ref: ArrayLike | None = None) -> dict[str, Any]:
    """The METRICS block of a run (reads the log, never changes it).

    Args:
        log: A :class:`twin.sim.log.Log`; the reach time needs the controller's ``s`` and
            ``phi`` telemetry (a boundary-layer law such as ``SlidingMode``).
        q_ref: The elbow reference [rad] (scalar or (N,)); default: the logged ``q_ref``.

    Returns:
        rms/max/final error [deg] (None without a reference: an open-loop run, or a
        non-finite state), rms/max applied torque [N m], shoulder range [deg],
        reach time [s] or None, whether s stays in the layer, saturation counts.
    """
    err = log.q - (log.q_ref if q_ref is None else np.asarray(q_ref, dtype=float))
    has_ref = bool(np.isfinite(err).all())  # the engine logs NaN when there is no reference
    reach, stays = (None, False)
    if "s" in log.arrays and "phi" in log.arrays and log.length:
        reach, stays = reach_time(log.t, log.s, log.phi)
    z = log.z
    return {
        "rms_error_deg": math.degrees(rms(err)) if has_ref else None,
        "max_error_deg": math.degrees(max_abs(err)) if has_ref else None,
        "final_error_deg": math.degrees(float(err[-1])) if has_ref and err.size else None,
        "rms_torque_nm": rms(log.u_applied),
        "max_torque_nm": max_abs(log.u_applied),
        "shoulder_range_deg": [math.degrees(float(z.min())), math.degrees(float(z.max()))]
        if z.size
        else [0.0, 0.0],
        "reach_time_s": reach,
        "stays_in_layer": stays,
        "dac_saturated_samples": int(log.dac_saturated.sum()),
        "tach_saturated_samples": int(log.tach_saturated.sum()),
    }


def stop_metrics(hits: Sequence[Any]) -> dict[str, Any]:
    """The shoulder-stop block of a run's METRICS, from its stop hits.

    Args:
        hits: The run's :class:`twin.sim.log.StopHit` records, in time order.

    Returns:
        ``stop_hits`` (count), ``first_stop_hit_s`` [s] or None, ``after_stop_hit`` (True:
        the run's other metrics include the time after a stop hit, they are not tracking
        performance), ``max_stop_speed_rad_s`` and ``max_stop_penetration_deg`` (0 without
        a hit).
    """
    pens = [h.penetration_deg for h in hits if math.isfinite(h.penetration_deg)]
    return {
        "stop_hits": len(hits),
        "first_stop_hit_s": hits[0].t if hits else None,
        "after_stop_hit": bool(hits),
        "max_stop_speed_rad_s": max((h.speed for h in hits), default=0.0),
        "max_stop_penetration_deg": max(pens, default=0.0),
    }


def catch_metrics(log: Any) -> dict[str, Any]:
    """How the brake stopped a moving elbow (the ``brake-catch`` scenario; any run).

    The brake engages at sample k_e (the first sample with ``brake`` on) and holds from
    the first sample k_h >= k_e at which it does not slip.

    Args:
        log: A :class:`twin.sim.log.Log` with ``t q qd brake brake_slip brake_torque``.

    Returns:
        ``engage_rate_rad_s`` (elbow rate at k_e), ``stop_time_s`` (t[k_h] - t[k_e]: the
        slip's duration), ``slip_angle_deg`` (q[k_h] - q[k_e]), ``peak_brake_torque_nm``
        (max abs brake torque), ``holds`` (locked from k_h to the end, no further slip),
        ``hold_drift_deg`` (max abs elbow motion from q[k_h] on); None where the brake
        never engaged or never stopped the elbow.
    """
    t, q, qd = log.t, log.q, log.qd
    engaged, slip = np.asarray(log.brake, bool), np.asarray(log.brake_slip, bool)
    out: dict[str, Any] = dict.fromkeys(
        ("engage_rate_rad_s", "stop_time_s", "slip_angle_deg", "hold_drift_deg"), None
    )
    out["peak_brake_torque_nm"] = max_abs(log.brake_torque)
    out["holds"] = False
    if not engaged.any():
        return out
    k_e = int(np.argmax(engaged))
    out["engage_rate_rad_s"] = float(qd[k_e])
    held = engaged[k_e:] & ~slip[k_e:]
    if not held.any():
        return out
    k_h = k_e + int(np.argmax(held))
    drift = math.degrees(max_abs(q[k_h:] - q[k_h]))
    out.update(
        {
            "stop_time_s": float(t[k_h] - t[k_e]),
            "slip_angle_deg": math.degrees(float(q[k_h] - q[k_e])),
            "holds": bool(held[k_h - k_e :].all()),
            "hold_drift_deg": drift,
        }
    )
    return out
