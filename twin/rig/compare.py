"""Twin against rig, channel by channel, in the rig's own units (counts).

The one definition of the replay error, used by ``twin replay``'s JSON, ``twin calibrate``
and the replay recording (``twin.viz.replay_recording``).  For each sensor channel of
:data:`COMPARED` (format v1 counts, ``docs/rig-logs.md``), over the samples both logs have
(the *common length*: a twin run that failed part way is compared on what it logged)::

    residual = twin - rig                                   [counts], per sample
    max_abs  = max |residual|                               [counts]
    nrmse    = RMS(residual) / (max(rig) - min(rig))        [1]

with the rig's range taken over the same samples.  A channel whose rig values do not move
(range 0: say, the shoulder's encoder in a log where it never turns) has ``nrmse`` None:
no scale to normalise by.  Pooled over several logs, the residuals of every log form one
set and the range is that of all their rig values together (the largest rig value of any
log minus the smallest of any), so a long log weighs more than a short one, sample by
sample.  Nothing to compare (no common sample at all) gives None for both numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from twin.plant.arm import two_link
from twin.rig.logs import RigLog

#: The compared channels of the paper's arm: shoulder encoder, elbow encoder, shoulder
#: tachometer (counts; the v1 names, :class:`twin.rig.logs.RigLog`'s properties).
COMPARED = ("enc_active", "enc_passive", "tach")


def compared(log: Channels) -> tuple[str, ...]:
    """A log's compared channels.

    :data:`COMPARED` on a two-link arm of the paper's kind, else every ``enc_<joint>`` and
    ``tach_<motor>`` column; a mapping's own channels of either kind, in its order.
    """
    if not isinstance(log, RigLog):
        return tuple(k for k in log if k in COMPARED or k.startswith(("enc_", "tach_")))
    if two_link(log.arm):
        return COMPARED
    return tuple(k for k in log.counts if k.startswith(("enc_", "tach_")))


#: A log's channels: a :class:`RigLog`, or a mapping channel name -> (N,) counts.
Channels = RigLog | Mapping[str, ArrayLike]
#: Per channel: ``{"nrmse": float | None, "max_abs": float | None}``.
Errors = dict[str, dict[str, float | None]]


def channel_values(log: Channels, channel: str) -> np.ndarray:
    """One channel of a log as float64, (N,)."""
    if isinstance(log, RigLog):
        raw: Any = log.counts[channel] if channel in log.counts else getattr(log, channel)
    else:
        raw = log[channel]
    return np.asarray(raw, dtype=np.float64).ravel()


def common_length(rig: Channels, twin: Channels) -> int:
    """Samples both logs have in every compared channel (the shorter log's length)."""
    return min(len(channel_values(log, c)) for log in (rig, twin) for c in compared(rig))


def pooled_errors(pairs: Sequence[tuple[Channels, Channels]]) -> Errors:
    """NRMSE and max |twin - rig| per channel, pooled over (rig, twin) pairs of logs.

    Args:
        pairs: (rig, twin) per log, each a :class:`RigLog` or a mapping channel -> (N,)
            counts; each pair is compared over its common length.

    Returns:
        ``{channel: {"nrmse": ..., "max_abs": ...}}`` for each channel of :data:`COMPARED`:
        ``nrmse`` = RMS of every residual of every log / (max of every rig value - min of
        every rig value) [1], None when that range is 0 or nothing is compared; ``max_abs``
        the largest |twin - rig| [counts], None when nothing is compared.  Plain floats
        (JSON-ready, never NaN).
    """
    out: Errors = {}
    lengths = [common_length(rig, twin) for rig, twin in pairs]
    for channel in compared(pairs[0][0]) if pairs else COMPARED:
        count, square, largest = 0, 0.0, 0.0
        lo, hi = math.inf, -math.inf
        for (rig, twin), n in zip(pairs, lengths, strict=True):
            if n == 0:
                continue
            r = channel_values(rig, channel)[:n]
            d = channel_values(twin, channel)[:n] - r
            count += n
            square += float(np.dot(d, d))
            largest = max(largest, float(np.max(np.abs(d))))
            lo, hi = min(lo, float(r.min())), max(hi, float(r.max()))
        if count == 0:
            out[channel] = {"nrmse": None, "max_abs": None}
            continue
        span = hi - lo
        nrmse = math.sqrt(square / count) / span if span > 0 else None
        out[channel] = {"nrmse": nrmse, "max_abs": largest}
    return out


def channel_errors(rig: Channels, twin: Channels) -> Errors:
    """NRMSE and max |twin - rig| per channel of one log (see :func:`pooled_errors`).

    Args:
        rig: The rig's log (:class:`RigLog` or channel -> (N,) counts).
        twin: The twin's replay of it, same format; may be shorter (a failed replay): the
            common length is compared.

    Returns:
        ``{channel: {"nrmse": float | None, "max_abs": float | None}}``.
    """
    return pooled_errors([(rig, twin)])
