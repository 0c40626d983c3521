"""Progress bars of the ``twin`` command (tqdm), on stderr and only when it is a terminal.

One bar per long job (``sweep``, ``score``, ``reproduce``, long ``run``s): a bar counts
work units (variants, runs, simulated seconds) and shows the rate and the time left.  When
stderr is not a terminal (CI, a pipe, a log file) the bar is silent and writes nothing, so
captured output holds only results and one-line errors.
"""

from __future__ import annotations

import math
import sys
import threading
from types import TracebackType
from typing import Self

from tqdm import tqdm

#: A bar held back this many seconds appears only when the job's wall time grows long (a
#: short ``twin run`` whose controller is slow).
LONG_WALL_S = 2.0


def interactive() -> bool:
    """Whether stderr is a terminal (a person watching)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # closed or replaced stream
        return False


class _Closing:
    """A context manager that calls ``self.close()`` when the block ends."""

    def close(self) -> None:
        """Ends what was started."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Bar(_Closing):
    """A progress bar over ``total`` units, silent when stderr is not a terminal.

    Use as a context manager; :meth:`update` adds done units, :meth:`note` sets the text
    after the bar (e.g. the failures so far).

    Args:
        total: Units of the whole job (variants, runs, simulated seconds).
        desc: What is running, shown before the bar.
        unit: The unit's name (``variant``, ``run``, ``s``).
        enabled: Force the bar on or off (None: on when stderr is a terminal).
        delay: Seconds of wall time before the bar first shows (0: at once).
    """

    def __init__(
        self,
        total: float,
        desc: str,
        unit: str = "it",
        *,
        enabled: bool | None = None,
        delay: float = 0.0,
    ) -> None:
        on = interactive() if enabled is None else enabled
        self._bar = tqdm(
            total=total,
            desc=desc,
            unit=unit,
            disable=not on,
            file=sys.stderr,
            dynamic_ncols=True,
            leave=True,
            delay=delay,
        )

    @property
    def n(self) -> float:
        """Units done so far."""
        return self._bar.n

    def update(self, done: float) -> None:
        """Adds ``done`` units."""
        self._bar.update(done)

    def note(self, text: str) -> None:
        """The text after the bar (replaces the previous one); redrawn like an update.

        ``update(0)`` keeps tqdm's rules (its ``delay`` and minimum interval): a heartbeat
        whose note changes keeps a bar whose count stands still alive (a long log read).
        """
        self._bar.set_postfix_str(text, refresh=False)
        self._bar.update(0)

    def close(self) -> None:
        """Ends the bar (a terminal keeps its last state on its own line)."""
        self._bar.close()


class ProgressBar(_Closing):
    """A library progress callback ``progress(done, total, note)`` drawn as one :class:`Bar`.

    The library (``run_scenario``, ``reproduce``, ``run_sweep``) reports cumulative work
    and its total (``twin.scenarios.runs.Progress``); the bar is made at the first call,
    advances in whole units (the last call reaches the total exactly) and shows the note.
    It is thread-safe: a run's heartbeat (``twin.sim.heartbeat``) calls it from a watcher
    thread between the loop's calls, with the fraction of a unit done shown as the note.

    Args:
        desc: What is running, shown before the bar.
        unit: The unit's name (``variant``, ``s``).
        enabled: Force the bar on or off (None: on when stderr is a terminal).
        delay: Seconds of wall time before the bar first shows (0: at once).
    """

    def __init__(
        self, desc: str, unit: str, *, enabled: bool | None = None, delay: float = 0.0
    ) -> None:
        self._desc, self._unit, self._enabled, self._delay = desc, unit, enabled, delay
        self._bar: Bar | None = None
        self._shown: float = 0
        self._note = ""
        self._lock = threading.Lock()

    def __call__(self, done: float, total: float, note: str = "") -> None:
        """Moves the bar to ``done`` of ``total`` units (never back) and sets the note."""
        with self._lock:
            self._move(done, total, note)

    def _move(self, done: float, total: float, note: str) -> None:
        if float(total).is_integer():  # 10/10, not 10.0/10
            total = int(total)
        if self._bar is None:
            self._bar = Bar(total, self._desc, self._unit, enabled=self._enabled, delay=self._delay)
        if note != self._note:
            self._note = note
            self._bar.note(note)
        shown = total if done >= total else math.floor(done)
        if shown > self._shown:
            self._bar.update(shown - self._shown)
            self._shown = shown

    def close(self) -> None:
        """Ends the bar (if one was made)."""
        if self._bar is not None:
            self._bar.close()
