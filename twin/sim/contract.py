"""Checks a controller against the contract of ``twin.controllers.base``, once per run.

:func:`bind` looks at the controller before the first sample (methods, declared hooks,
telemetry names) and returns a :class:`Bound` the loop calls without further lookups;
:func:`output_problem` words what is wrong with a returned value.  A broken contract is a
:class:`ControllerError` (one line naming the controller): before the first physics step
it is a usage error, later the run fails with what it computed so far.

A controller is user code: whatever it raises (``SystemExit`` and other ``BaseException``
subclasses included) is a controller failure, except a real signal (:func:`is_signal`:
Ctrl-C, SIGTERM).  :class:`Timed` is the per-call time limit (``--controller-timeout``);
:func:`read_only` the observation a controller is handed (its arrays cannot be written).
"""

from __future__ import annotations

import dataclasses
import linecache
import re
import signal
import threading
import time
from collections.abc import Callable, Collection
from types import TracebackType
from typing import Any

import numpy as np


class ControllerError(ValueError):
    """The controller breaks the contract (the message names it and what is wrong).

    Attributes:
        trace: Where, when the controller raised or broke it at its first sample
            (``twin.sim.trace.Trace``), else None.
    """

    trace: Any = None


class Signal(BaseException):
    """A real signal that ends a command (SIGINT, SIGTERM): never a controller's failure."""


class Interrupted(Signal, KeyboardInterrupt):
    """A real Ctrl-C, raised by :func:`on_sigint` (the ``twin`` command's SIGINT handler)."""


def on_sigint(signum: int, frame: object) -> None:
    """The ``twin`` command's SIGINT handler: raises :class:`Interrupted`."""
    raise Interrupted


def is_signal(err: BaseException) -> bool:
    """Whether ``err`` is a real signal, not something a controller raised itself.

    Under the ``twin`` command a real Ctrl-C is an :class:`Interrupted`, so a controller's
    own ``raise KeyboardInterrupt`` is its failure; elsewhere (the Python API, whose SIGINT
    handler is Python's) every ``KeyboardInterrupt`` is taken for a Ctrl-C.
    """
    if isinstance(err, Signal):
        return True
    return isinstance(err, KeyboardInterrupt) and signal.getsignal(signal.SIGINT) is not on_sigint


class TimedOut(BaseException):
    """A controller call ran past its time limit (raised inside the call by SIGALRM)."""


class Timed:
    """A controller method with a wall-time limit per call (``--controller-timeout S``).

    In the main thread SIGALRM interrupts a call at the limit (Python code; a long C call
    ends first); elsewhere the call is measured when it returns.  Without a limit nothing
    is wrapped: the loop calls the controller itself, at no cost.

    Args:
        method: The bound method (``controller.__call__``, ``brake_command``).
        seconds: The limit [s], > 0.
    """

    def __init__(self, method: Callable[[Any], Any], seconds: float) -> None:
        self.method, self.seconds = method, seconds

    def _alarm(self, signum: int, frame: object) -> None:
        raise TimedOut

    def __call__(self, obs: Any) -> Any:
        """Calls the method; raises :class:`TimedOut` past the limit."""
        if threading.current_thread() is not threading.main_thread():
            start = time.perf_counter()
            out = self.method(obs)
            if time.perf_counter() - start > self.seconds:
                raise TimedOut
            return out
        old = signal.signal(signal.SIGALRM, self._alarm)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)
        try:
            return self.method(obs)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)


def check_timeout(seconds: float | None) -> None:
    """Validates a controller time limit [s] (None: off).

    Raises:
        ValueError: Not a finite number > 0.
    """
    if seconds is None:
        return
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not 0 < seconds < 1e6:
        raise ValueError(f"--controller-timeout must be a time in (0, 1e6) s, got {seconds!r}")


def controller_name(controller: Any) -> str:
    """The name a controller is known by in messages: its class name."""
    return type(controller).__name__


@dataclasses.dataclass(frozen=True)
class Bound:
    """A controller with its hooks resolved once.

    Attributes:
        name: Class name, for messages.
        controller: The controller itself (``controller(obs)`` gives the torque).
        brake_command: ``brake_command(obs) -> (B,) bool``, or None.
        telemetry_names: Declared extra log channels.
        elbow_locked_at_start: The run starts with the brake engaged.
        call: ``call(obs)`` gives the torque: the controller, or :class:`Timed` with a limit.
        timeout: The time limit per call [s], or None.
    """

    name: str
    controller: Any
    brake_command: Callable[[Any], Any] | None
    telemetry_names: tuple[str, ...]
    elbow_locked_at_start: bool
    call: Callable[[Any], Any] = None  # type: ignore[assignment]
    timeout: float | None = None


def bind(controller: Any, reserved: Collection[str] = (), timeout: float | None = None) -> Bound:
    """Checks the controller's methods and declared hooks.

    Args:
        controller: Any object following the contract.
        reserved: Log channel names a telemetry channel must not take.
        timeout: A wall-time limit per call [s] (None: none, the controller is called as is).

    Raises:
        ControllerError: A missing method or a malformed hook (names the controller).
    """
    name = controller_name(controller)
    for method in ("reset", "__call__"):
        if not callable(getattr(controller, method, None)):
            raise ControllerError(f"controller {name}: has no {method}() method")
    names = getattr(controller, "telemetry_names", ())
    if not isinstance(names, tuple | list) or not all(isinstance(n, str) for n in names):
        raise ControllerError(f"controller {name}: telemetry_names must be a tuple of str")
    bad = [n for n in names if not n.isidentifier() or n in reserved]
    if bad or len(set(names)) != len(names):
        raise ControllerError(
            f"controller {name}: telemetry name {(bad or list(names))[0]!r} is not a new "
            f"identifier (taken: {', '.join(sorted(reserved))})"
        )
    brake = getattr(controller, "brake_command", None)
    if brake is not None and not callable(brake):
        raise ControllerError(f"controller {name}: brake_command must be a method")
    locked = getattr(controller, "elbow_locked_at_start", False)
    if not isinstance(locked, bool | np.bool_):
        raise ControllerError(f"controller {name}: elbow_locked_at_start must be True or False")
    check_timeout(timeout)
    call = controller if timeout is None else Timed(controller.__call__, timeout)
    if timeout is not None and brake is not None:
        brake = Timed(brake, timeout)
    return Bound(name, controller, brake, tuple(names), bool(locked), call, timeout)


def output_problem(value: Any, size: int, what: str = "torque", per: int = 1) -> str:
    """What is wrong with a returned value.

    Expected: a float array of shape (size,), or (size, per) for ``per`` motors or brakes.
    """
    shape = f"({size},)" if per == 1 else f"({size}, {per})"
    if not isinstance(value, np.ndarray):
        return f"returned {type(value).__name__} as {what}, expected a numpy array {shape}"
    if value.shape != ((size,) if per == 1 else (size, per)):
        return f"returned {what} of shape {value.shape}, expected {shape}"
    return f"returned {what} of dtype {value.dtype}, expected float64"


def telemetry_problem(controller: Any, names: tuple[str, ...]) -> str | None:
    """None if ``controller.telemetry`` holds every declared channel, else what is missing."""
    tele = getattr(controller, "telemetry", None)
    if not hasattr(tele, "__getitem__"):
        return "declares telemetry_names but has no telemetry mapping"
    missing = [n for n in names if n not in tele]
    return f"telemetry lacks the declared channel {missing[0]!r}" if missing else None


def read_only(obs: Any) -> Any:
    """A copy of the observation whose arrays are non-writeable views of ``obs``'s.

    Made once when the loop is wired: the loop and the rig keep writing ``obs``'s arrays,
    the controller reads the same memory through the views, and a write raises at once.
    """
    views = {}
    for field in dataclasses.fields(obs):
        value = getattr(obs, field.name)
        if value is None:  # a paper field on an arm without it
            views[field.name] = None
            continue
        view = value.view()
        view.flags.writeable = False
        views[field.name] = view
    return type(obs)(**views)


_READ_ONLY = ("read-only", "not writeable")


def written_field(err: BaseException, obs: Any) -> str | None:
    """The observation field a controller tried to write, if ``err`` is that write.

    Looks at the line that raised (``obs.q_ref[:] = 0``, ``np.add(.., out=obs.t)``) and
    then at the raising frame's variables (``q = obs.q; q += 1``).

    Returns:
        The field's name; ``"?"`` if a read-only array was written but not recognised;
        None if ``err`` is not a write into a read-only array.
    """
    if not isinstance(err, ValueError) or not any(w in str(err) for w in _READ_ONLY):
        return None
    tb: TracebackType | None = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is None:
        return "?"
    names = [f.name for f in dataclasses.fields(obs)]
    line = linecache.getline(tb.tb_frame.f_code.co_filename, tb.tb_lineno)
    hits = [n for n in names if re.search(rf"\.{n}\b", line)]
    if len(hits) == 1:
        return hits[0]
    for value in tb.tb_frame.f_locals.values():
        if isinstance(value, np.ndarray) and not value.flags.writeable:
            for n in hits or names:
                if np.may_share_memory(value, getattr(obs, n)):
                    return n
    return hits[0] if hits else "?"
