"""Exit statuses of the ``twin`` command and the one line that reports each failure.

Exit status: 0 done; 1 the simulation failed (what was computed is still written), or an
internal error (one line asking for a report); 2 (:data:`EXIT_USAGE`) bad usage, with one
line on stderr naming the argument and the allowed values; 3 (:data:`EXIT_OUTPUT`) an output
could not be written: an operating-system error (full disk, read-only, permission, name too
long, stdout on a full device; a closed stdout pipe exits 3 without a message); 130
interrupted (SIGINT), 143 terminated (SIGTERM; a sweep stops at a chunk boundary).
No exception ends in a traceback, except with ``--debug`` (:func:`print_trace`): a
controller's failure shows, under its one line, the frames inside the user's own files
(``twin.sim.trace``); ``--debug`` shows the whole traceback of it, or of any other error.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from twin.fileio import OutputError
from twin.sim.contract import Signal

#: Exit status of bad usage (one line naming the argument).
EXIT_USAGE = 2
#: Exit status of an output that could not be written (an operating-system error).
EXIT_OUTPUT = 3
#: Exit status of an unexpected exception (reported as an internal error, one line).
EXIT_INTERNAL = 1
#: The name of stdout in messages (``cannot write '<stdout>': No space left on device``).
STDOUT = "<stdout>"


def fail_usage(command: str, message: str) -> int:
    """Writes ``twin COMMAND: error: MESSAGE`` on stderr; returns :data:`EXIT_USAGE`."""
    sys.stderr.write(f"twin {command}: error: {message}\n")
    return EXIT_USAGE


def refuse(command: str, err: BaseException, debug: bool = False) -> int:
    """A refused input or controller: its line (:func:`fail_usage`), :func:`print_trace`.

    Returns:
        :data:`EXIT_USAGE`.
    """
    status = fail_usage(command, str(err))
    print_trace(err, debug)
    return status


def print_trace(err: BaseException | None, debug: bool = False) -> None:
    """Under a failure's one line: its frames in the user's code, or the whole with ``debug``.

    Args:
        err: The failure (its ``trace``, ``twin.sim.trace.Trace``, if it has one).
        debug: ``--debug`` was given: the whole traceback (the twin's frames too), of a
            failure with a trace or of any other error.
    """
    import traceback

    from twin.sim.trace import trace_of

    trace = None if err is None else trace_of(err)
    if trace is not None:
        text = trace.text(debug)
    else:
        text = "".join(traceback.format_exception(err)) if debug and err is not None else ""
    if text:
        sys.stderr.write(text if text.endswith("\n") else text + "\n")


def print_failed_runs(
    command: str,
    failures: Sequence[Mapping[str, Any]],
    runs: int,
    traced: Mapping[str, Any] | None,
) -> None:
    """After a sweep or a scorecard: how many runs failed, the first, and where in user code.

    ``twin COMMAND: N of M runs failed; the first: variant V (CONTROLLER): REASON`` on
    stderr, then the frames in the user's code of ``traced``, the first failed run that
    has them (its row's ``trace``: ``twin.sweeps.run.first_traced``).  Nothing when no run
    failed.

    Args:
        command: The subcommand (``sweep``, ``score``).
        failures: The failed runs' ``variant``, ``controller`` and ``reason``, in order.
        runs: How many runs there were.
        traced: The first failed run's row with a ``trace``, or None.
    """
    from twin.sim.trace import ROW_HEADER, frames_text

    if not failures:
        return
    first = failures[0]
    sys.stderr.write(
        f"twin {command}: {len(failures)} of {runs} runs failed; the first: {_run_name(first)}: "
        f"{first['reason']}\n"
    )
    if traced is None:
        return
    if traced["variant"] != first["variant"] or traced["controller"] != first["controller"]:
        sys.stderr.write(f"{_run_name(traced)}: {traced['reason']}\n")
    sys.stderr.write(frames_text(traced["trace"], ROW_HEADER))


def _run_name(row: Mapping[str, Any]) -> str:
    """``variant 3 (smc)``; a scorecard's run names its criterion, part and level too."""
    where = [row["controller"]]
    if row.get("criterion"):
        where.append(" ".join(str(row[k]) for k in ("criterion", "part", "level") if row.get(k)))
    return f"variant {row['variant']} ({', '.join(where)})"


class NamedStdout:
    """sys.stdout whose operating-system errors name it (``filename`` ``<stdout>``)."""

    def __init__(self, stream: object) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        """Writes ``text`` to the stream; an OSError gets the filename ``<stdout>``."""
        try:
            return self.stream.write(text)
        except OSError as err:
            err.filename = err.filename or STDOUT
            raise

    def flush(self) -> None:
        """Flushes the stream; an OSError gets the filename ``<stdout>``."""
        try:
            self.stream.flush()
        except OSError as err:
            err.filename = err.filename or STDOUT
            raise

    def __getattr__(self, name: str) -> object:
        return getattr(self.stream, name)


def silence_stdout() -> None:
    """Points stdout at /dev/null, so that Python's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout closed or not a file: nothing left to flush
        pass


class Terminated(Signal):
    """SIGTERM outside a sweep (a sweep stops at its chunk boundary on its own)."""


def on_sigterm(signum: int, frame: object) -> None:
    """The SIGTERM handler of a command: raises :class:`Terminated`."""
    raise Terminated


def failed(prog: str, err: BaseException) -> int:
    """One line on stderr for an exception that ended ``prog`` (``twin run``); its status."""
    if isinstance(err, OSError) and err.filename == STDOUT:
        silence_stdout()
        if isinstance(err, BrokenPipeError):
            return EXIT_OUTPUT  # a closed pipe (twin list | head -1): quietly, as cat does
        line, status = f"cannot write {STDOUT!r}: {err.strerror}", EXIT_OUTPUT
    elif isinstance(err, OutputError):
        line, status = str(err), EXIT_OUTPUT
    elif isinstance(err, OSError):
        where = "" if err.filename is None else f" {str(err.filename)!r}"
        line, status = f"operating-system error{where}: {err.strerror or err}", EXIT_OUTPUT
    elif isinstance(err, Terminated):
        line, status = "terminated (SIGTERM)", 143
    elif isinstance(err, KeyboardInterrupt):
        line, status = "interrupted", 130
    else:
        text = " ".join(str(err).split())
        line = f"internal error: {type(err).__name__}: {text} (please report)"
        status = EXIT_INTERNAL
    try:
        sys.stderr.write(f"{prog}: {line}\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    return status
