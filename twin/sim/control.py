"""The computer's call of the controller at one sample, wherever the computer runs.

The batched engine (``twin.sim.engine``) and the software-in-the-loop client
(``twin.sil.client``, the rig's computer outside the twin) call a controller the same way:
its brake command (checked, then handed to the rig's brake or to the wire), the two-step
phase from the brakes the computer sees, the torque (checked), the telemetry into the log.
A contract break or an exception becomes one :class:`ControllerFailed` line, carrying the
frames in the user's code (``twin.sim.trace``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from twin.controllers.base import Observation
from twin.rig.frame import Frame
from twin.sim.contract import (
    Bound,
    ControllerError,
    TimedOut,
    is_signal,
    output_problem,
    telemetry_problem,
    written_field,
)
from twin.sim.trace import Trace, capture

F64 = np.dtype(np.float64)


def raised(err: BaseException, what: str = "raised") -> str:
    """``raised RuntimeError: oops``: an exception in one line (its text's whitespace folded)."""
    text = " ".join(str(err).split())
    return f"{what} {type(err).__name__}" + (f": {text}" if text else "")


class ControllerFailed(Exception):  # noqa: N818 - a failure, not an error of the twin
    """A controller broke the contract or raised: ``str`` is the one line (its name first).

    Attributes:
        trace: Where it failed (``twin.sim.trace.Trace``: the frames in the user's code and
            the whole traceback).
    """

    trace: Trace | None = None


class ControlStep:
    """One sample's controller call for B arms.

    Args:
        ctrl: The bound controller.
        obs: The observation the caller writes; ``view``: the read-only one handed over.
        frame: The frame (its brake rows give the two-step phase).
        two_step: The goal's two-step phase is kept in ``obs.phase``.
        telemetry: (log row, name) of each telemetry value, written at sample k.
        brakes: Called as ``brakes(t, command)`` with the checked (nb, B) or (B,) brake
            command, or None when the controller gives none.
    """

    def __init__(
        self,
        ctrl: Bound,
        obs: Observation,
        view: Observation,
        frame: Frame,
        two_step: bool,
        telemetry: list[tuple[np.ndarray, str]],
        brakes: Callable[[float, np.ndarray | None], None],
    ) -> None:
        self.ctrl, self.obs, self.view, self.frame = ctrl, obs, view, frame
        self.two_step, self.telemetry, self.brakes = two_step, telemetry, brakes
        layout, size = frame.layout, frame.values.shape[1]
        self.shape = (size,) if layout.r == 1 else (size, layout.r)
        self.brake_shape = (size,) if layout.nb == 1 else (size, layout.nb)
        self._first = frame.brake[0] if layout.nb else np.zeros(size, dtype=bool)
        self._one_brake = layout.nb == 1  # the phase reads that row, else every row

    def __call__(self, k: int, t: float) -> np.ndarray:
        """The (B,) or (B, r) torques [N m] of sample k at ``t`` [s].

        Raises:
            ControllerFailed: The controller broke the contract or raised (a real Ctrl-C
                or SIGTERM stays one), with its ``trace``.
        """
        obs, ctrl = self.view, self.ctrl
        stage = "call"
        try:
            cmd = None
            if ctrl.brake_command is not None:
                cmd = ctrl.brake_command(obs)  # None: no brake command this sample
                if cmd is not None:
                    if type(cmd) is not np.ndarray or cmd.shape != self.brake_shape:
                        per = self.brake_shape[-1] if len(self.brake_shape) == 2 else 1
                        size = self.shape[0]
                        raise ControllerError(output_problem(cmd, size, "brake command", per))
                    cmd = cmd if cmd.ndim == 1 else cmd.T
            self.brakes(t, cmd)
            if self.two_step:  # 2 once every brake is engaged
                locked = self._first if self._one_brake else self.frame.brake.all(0)
                np.add(locked, 1.0, out=self.obs.phase)
            u = ctrl.call(obs)
            if type(u) is not np.ndarray or u.shape != self.shape or u.dtype != F64:
                per = self.shape[-1] if len(self.shape) == 2 else 1
                raise ControllerError(output_problem(u, self.shape[0], "torque", per))
            if self.telemetry:
                stage = "telemetry"
                tele = ctrl.controller.telemetry
                for row, name in self.telemetry:
                    row[k] = tele[name]
            return u
        except BaseException as err:  # a user's controller may raise anything: contain it
            if is_signal(err):
                raise
            failed = ControllerFailed(f"controller {ctrl.name}: {self.problem(err, stage)}")
            failed.trace = capture(err, ctrl.controller)
            raise failed from None

    def problem(self, err: BaseException, stage: str) -> str:
        """What a controller's exception means, in one line (without the controller's name)."""
        if stage == "telemetry":
            problem = telemetry_problem(self.ctrl.controller, self.ctrl.telemetry_names)
            if problem is not None:
                return problem
        if isinstance(err, ControllerError):
            return str(err)
        if isinstance(err, TimedOut):
            return f"a call took longer than --controller-timeout {self.ctrl.timeout:g} s"
        field = written_field(err, self.view)
        if field is not None:
            return f"wrote into the observation's {field} (read-only: copy it to change it)"
        return raised(err)
