"""Which controller: a built-in name or your own class, as one ``--controller SPEC``.

SPEC is one of

* a built-in name (``smc``, ``ctc``, ``pd``, ``none``, ``pulse``; which apply to a scenario
  follows from its kind), keyed in results by that name;
* ``package.module:Class``, importable from the current environment;
* ``path/to/file.py:Class``, a file anywhere (imported under a private module name);

the last two keyed by the class name.  Constructor keywords come from parameters named
``ctrl.NAME`` (``--set ctrl.kp=400``, ``--grid ctrl.kp=100,400``); every error is one line
naming the controller (an unknown keyword lists the constructor's signature).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from twin.controllers.active import JointPD, MultiJointPD
from twin.controllers.base import NoControl
from twin.controllers.multi_input import MultiComputedTorque, MultiCouplingPD, MultiSlidingMode
from twin.controllers.open_loop import CosinePulse
from twin.controllers.passive import (
    ETA,
    KD,
    KP,
    LAMBDA,
    PHI,
    ComputedTorque,
    CouplingPD,
    SlidingMode,
)
from twin.controllers.position import MultiTwoStep, TwoStepPosition
from twin.plant.arm import Arm, paper_arm
from twin.sim.trace import capture, with_trace

_STEER = ("tracking", "step")


@dataclasses.dataclass(frozen=True)
class Builtin:
    """A built-in controller: its line for ``twin list`` and its class per scenario kind.

    Attributes:
        summary: The line for ``twin list``.
        factories: Its class per kind on the paper's arm (the paper's scalar laws, whose
            runs are pinned to the bit).
        general: Its class per kind on any other arm, built with ``arm=`` (Sec III's
            multi-input laws, ``twin.controllers.multi_input``); kinds missing here use
            ``factories``.
    """

    summary: str
    factories: Mapping[str, Callable[..., Any]]
    general: Mapping[str, Callable[..., Any]] = dataclasses.field(default_factory=dict)


BUILTINS: dict[str, Builtin] = {
    "smc": Builtin(
        f"sliding mode with boundary layer, eqs. (48)-(49): lambda {LAMBDA:g}, Phi {PHI:g}, "
        f"eta {ETA:g} (position: steers the elbow, then locks it and moves the shoulder)",
        {
            **dict.fromkeys(_STEER, SlidingMode),
            "position": functools.partial(TwoStepPosition, steer="smc"),
        },
        {
            **dict.fromkeys(_STEER, MultiSlidingMode),
            "position": functools.partial(MultiTwoStep, steer="smc"),
        },
    ),
    "ctc": Builtin(
        f"computed torque on eq. (39): Kp = lambda^2 = {KP:g}, Kd = 2 lambda = {KD:g}",
        {
            **dict.fromkeys(_STEER, ComputedTorque),
            "position": functools.partial(TwoStepPosition, steer="ctc"),
        },
        {
            **dict.fromkeys(_STEER, MultiComputedTorque),
            "position": functools.partial(MultiTwoStep, steer="ctc"),
        },
    ),
    "pd": Builtin(
        "PD without model terms: tracking/step, the elbow error through the constant coupling "
        "gain b(0); position, a shoulder PD scaled by H11 with the elbow locked from the start",
        {**dict.fromkeys(_STEER, CouplingPD), "position": JointPD},
        {**dict.fromkeys(_STEER, MultiCouplingPD), "position": MultiJointPD},
    ),
    "none": Builtin("zero torque", dict.fromkeys((*_STEER, "catch"), NoControl)),
    "pulse": Builtin("open-loop 1.5 N m cosine torque pulse of 1 s", {"open-loop": CosinePulse}),
}


def builtins_for(kind: str) -> tuple[str, ...]:
    """The built-in controllers that apply to a scenario kind."""
    return tuple(name for name, b in BUILTINS.items() if kind in b.factories)


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A parsed ``--controller`` value.

    Attributes:
        text: The SPEC as given.
        name: Key of its results: the built-in name or the class name.
        target: The class (or factory) for user controllers; None for built-ins.
        arm: The run's arm (None: the paper's): a built-in on another arm is its general
            class built with ``arm=``; a user's constructor taking ``arm`` receives it.
    """

    text: str
    name: str
    target: Callable[..., Any] | None = None
    arm: Arm | None = None

    def for_arm(self, arm: Arm | None) -> ControllerSpec:
        """The same SPEC for a run on ``arm`` (None: the paper's)."""
        return dataclasses.replace(self, arm=arm)

    @property
    def builtin(self) -> bool:
        """Whether this is one of :data:`BUILTINS`."""
        return self.target is None

    def factory(self, kind: str) -> Callable[..., Any]:
        """The class to construct for a scenario kind.

        Raises:
            ValueError: A built-in that does not apply to the kind.
        """
        if self.target is not None:
            if "arm" in _parameters(self.target):
                return functools.partial(self.target, arm=self.arm or paper_arm())
            return self.target
        builtin = BUILTINS[self.name]
        if self.arm not in (None, paper_arm()) and kind in builtin.general:
            return functools.partial(builtin.general[kind], arm=self.arm)
        factories = builtin.factories
        if kind not in factories:
            raise ValueError(
                f"controller {self.name!r} does not apply to {kind} scenarios; built-ins "
                f"that do: {', '.join(builtins_for(kind)) or 'none'}"
            )
        return factories[kind]

    def batched(self, kind: str) -> bool:
        """Whether its constructor takes (B,) arrays (``batched_params``): one batch per sweep."""
        factory = self.factory(kind)
        target = factory.func if isinstance(factory, functools.partial) else factory
        return getattr(target, "batched_params", False) is True

    def build(self, kind: str, kwargs: Mapping[str, Any] | None = None) -> Any:
        """Constructs the controller with constructor keywords ``kwargs``.

        Raises:
            ValueError: Unknown keyword (with the signature) or a value the constructor
                refuses, in one line naming the controller; its ``trace``
                (``twin.sim.trace.Trace``) holds the frames in the user's code.
        """
        factory = self.factory(kind)
        try:
            return factory(**dict(kwargs or {}))
        except TypeError as err:
            trace = capture(err, factory)
            line = f"controller {self.name}: {err}; signature: {signature(factory)}"
            raise with_trace(ValueError(line), trace) from None
        except Exception as err:  # a user's constructor may raise anything: one line
            trace = capture(err, factory)
            line = f"controller {self.name}: {type(err).__name__}: {err}"
            raise with_trace(ValueError(line), trace) from None

    def accepts(self, kind: str, keyword: str) -> bool:
        """Whether the constructor takes ``keyword`` (by signature; ``**kw`` by trying)."""
        factory = self.factory(kind)
        params = _parameters(factory)
        if keyword in params:
            return True
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            return False
        try:  # e.g. TwoStepPosition passes **gains to its steering law; probe with 1.0
            factory(**{keyword: 1.0})
        except TypeError:
            return False
        except Exception:  # the keyword was taken; the probe value may be refused
            return True
        return True


def _parameters(factory: Callable[..., Any]) -> Mapping[str, inspect.Parameter]:
    try:
        return inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return {}


def signature(factory: Callable[..., Any]) -> str:
    """``Name(arg, *, kw=default, ...)`` of a controller's constructor."""
    target = factory.func if isinstance(factory, functools.partial) else factory
    name = getattr(target, "__name__", repr(target))
    try:
        return f"{name}{inspect.signature(factory)}"
    except (TypeError, ValueError):
        return f"{name}(...)"


def parse_controller(text: str) -> ControllerSpec:
    """Parses a SPEC (see the module docstring).

    Raises:
        ValueError: Unknown name, unimportable module or file, missing class (one line).
    """
    text = str(text).strip()
    if text in BUILTINS:
        return ControllerSpec(text, text)
    source, sep, cls_name = text.rpartition(":")
    if not sep or not source or not cls_name.isidentifier():
        raise ValueError(
            f"controller {text!r}: expected a built-in ({', '.join(BUILTINS)}), "
            f"package.module:Class or path/to/file.py:Class"
        )
    module = _load_file(source) if source.endswith(".py") or "/" in source else _import(source)
    target = getattr(module, cls_name, None)
    if target is None or not callable(target):
        raise ValueError(f"controller {text!r}: {source} has no class {cls_name!r}")
    return ControllerSpec(text, cls_name, target)


def check_unique(specs: Sequence[ControllerSpec]) -> None:
    """Every controller once: results, rows and cards are keyed by its name.

    Raises:
        ValueError: The first name given twice (one line).
    """
    names = [s.name for s in specs]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(f"controller {name!r} is given twice (results are keyed by name)")


def _import(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except Exception as err:  # ImportError, or anything the module raises at import
        path = Path(*name.split(".")).with_suffix(".py")
        hint = f" (give the file, {path}:CLASS, or put its folder on PYTHONPATH)"
        hint = hint if isinstance(err, ModuleNotFoundError) and path.is_file() else ""
        raise ValueError(f"controller module {name!r} does not import: {_why(err)}{hint}") from None


@functools.cache
def _load_file(source: str) -> Any:
    """Imports a controller file once per process under a private, path-derived name."""
    path = Path(source).expanduser().resolve()
    if not path.is_file():
        raise ValueError(f"controller file {source!r} does not exist")
    name = f"_twin_user_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:10]}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"controller file {source!r} is not a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        del sys.modules[name]
        trace = capture(err, files=[path])
        line = f"controller file {source!r} does not import: {_why(err)}"
        raise with_trace(ValueError(line), trace) from None
    return module


def _why(err: BaseException) -> str:
    if isinstance(err, SyntaxError):
        return f"SyntaxError: {err.msg} (line {err.lineno})"
    return f"{type(err).__name__}: {err}"
