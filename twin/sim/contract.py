"""Checks a controller against the contract of ``twin.controllers.base``, once per run.

:func:`bind` looks at the controller before the first sample (methods, declared hooks,
telemetry names) and returns a :class:`Bound` the loop calls without further lookups;
:func:`output_problem` words what is wrong with a returned value.  A broken contract is a
:class:`ControllerError` (one line naming the controller): before the first physics step
it is a usage error, later the run fails with what it computed so far.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection
from typing import Any

import numpy as np


class ControllerError(ValueError):
    """The controller breaks the contract (the message names it and what is wrong)."""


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
    """

    name: str
    controller: Any
    brake_command: Callable[[Any], Any] | None
    telemetry_names: tuple[str, ...]
    elbow_locked_at_start: bool


def bind(controller: Any, reserved: Collection[str] = ()) -> Bound:
    """Checks the controller's methods and declared hooks.

    Args:
        controller: Any object following the contract.
        reserved: Log channel names a telemetry channel must not take.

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
    return Bound(name, controller, brake, tuple(names), bool(locked))


def output_problem(value: Any, size: int, what: str = "torque") -> str:
    """What is wrong with a returned value (expected a float array of shape (size,))."""
    if not isinstance(value, np.ndarray):
        return f"returned {type(value).__name__} as {what}, expected a numpy array ({size},)"
    if value.shape != (size,):
        return f"returned {what} of shape {value.shape}, expected ({size},)"
    return f"returned {what} of dtype {value.dtype}, expected float64"


def telemetry_problem(controller: Any, names: tuple[str, ...]) -> str | None:
    """None if ``controller.telemetry`` holds every declared channel, else what is missing."""
    tele = getattr(controller, "telemetry", None)
    if not hasattr(tele, "__getitem__"):
        return "declares telemetry_names but has no telemetry mapping"
    missing = [n for n in names if n not in tele]
    return f"telemetry lacks the declared channel {missing[0]!r}" if missing else None
