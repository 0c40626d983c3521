"""A twin run as a rig log (format v1, docs/rig-logs.md): :func:`log_from_run`.

``twin export-log`` writes what this returns; the format itself (:class:`RigLog`, the reader
and the writer) is the rig's, ``twin.rig.logs``.
"""

from __future__ import annotations

import numpy as np

from twin.rig.logs import RigLog, brake_commands, format_constants
from twin.sim.log import SimResult


def log_from_run(result: SimResult) -> RigLog:
    """A twin run as a format v1 log.

    ``dac`` = rint(u_applied / torque_per_code) clipped to the codes; encoders from the true
    angles relative to the start, floor((z - z0) / res) (the twin's own encoder reads
    floor(z / res) of the absolute angle: the two are equal for z0 = 0 and differ by at
    most one count otherwise); ``tach`` = rint(z'_meas / tach_res), the twin's tachometer
    A/D count (noise included; the true rate on an ideal plant), clipped; ``brake`` from
    :func:`twin.rig.logs.brake_commands`.  A failed run's log ends before its first
    non-finite sample.  The units are the format's (the default plant's,
    :func:`twin.rig.logs.format_constants`): a run with other converter, encoder or
    tachometer resolutions is logged in them, as a rig's data acquisition would convert its
    readings.
    """
    log, config = result.log, result.config
    c = format_constants()
    lo, hi = c["code_min"], c["code_max"]
    res = c["encoder_resolution"]
    z, q, zd, u = log.z, log.q, log.zd_meas, log.u_applied
    finite = np.isfinite(z) & np.isfinite(q) & np.isfinite(zd) & np.isfinite(u)
    n = len(z) if finite.all() else int(np.argmin(finite))
    if n == 0:
        raise ValueError("the run has no finite sample to log")
    z, q, zd, u = z[:n], q[:n], zd[:n], u[:n]
    z0, q0 = float(z[0]), float(q[0])
    dac = np.clip(np.rint(u / c["torque_per_code"]), lo, hi)
    tach = np.clip(np.rint(zd / c["tach_resolution"]), lo, hi)
    return RigLog(
        t=np.array(log.t[:n], dtype=float),
        dac=dac.astype(np.int64),
        enc_active=np.floor((z - z0) / res).astype(np.int64),
        enc_passive=np.floor((q - q0) / res).astype(np.int64),
        tach=tach.astype(np.int64),
        brake=brake_commands(np.asarray(log.brake[:n], dtype=bool), config),
        sample_rate_hz=config.sample_rate_hz,
        z0=z0,
        q0=q0,
    )
