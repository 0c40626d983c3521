"""A watcher thread that reports a run's progress by wall time (a slow controller's run).

The loop reports progress once per simulated second; a controller that takes seconds per
call makes that hours.  :func:`watch` reads the sample time the loop writes (no per-sample
cost) about once per wall-clock second and hands it to a thread-safe callback.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator

import numpy as np

#: Seconds of wall time between two heartbeats.
PERIOD_S = 1.0


@contextlib.contextmanager
def watch(
    clock: np.ndarray,
    total: float,
    beat: Callable[[float, float], None] | None,
    period: float = PERIOD_S,
) -> Iterator[None]:
    """Calls ``beat(clock[0], total)`` every ``period`` seconds while the block runs.

    Args:
        clock: (B,) sample times [s] the loop writes each sample (read, never written).
        total: The run's simulated length [s].
        beat: The thread-safe callback, or None (then nothing is started).
        period: Wall time between calls [s].
    """
    if beat is None:
        yield
        return
    stop = threading.Event()

    def run() -> None:
        while not stop.wait(period):
            beat(float(clock[0]), total)

    thread = threading.Thread(target=run, name="twin-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
