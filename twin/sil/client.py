"""The rig's computer outside the twin: any twin controller against a ``twin serve``.

:class:`Client` is what the 80486 did each sample, in another process: it receives the
sensor frame (encoder counts, tachometer codes, brake states), turns them into the
observation with the rig computer's own code (``twin.rig.computer``: counts to radians,
the filtered rate, the references of ``twin.sim.period.References``), calls the controller
through the engine's own call (``twin.sim.control.ControlStep``: brake command, two-step
phase, torque, telemetry, the contract), and sends the D/A codes (``dac_codes``) and the
brake bits.  The run it serves is assembled as ``twin run`` assembles it
(``twin.scenarios.runs.assemble``), so with the same scenario, arm and plant values the
controller sees the bits it sees in-process.

The scenario's brake schedule runs in the twin, as in-process (the engine's); a controller
with a ``brake_command`` has its level sent with every command (the twin applies it after
the schedule, in the same sample, as in-process); one without sends no brake bits
(``n_brake = 0``: no brake command).
"""

from __future__ import annotations

import dataclasses
import socket
import time
from typing import Any, NamedTuple

import numpy as np

from twin.rig.computer import dac_codes, readings
from twin.rig.frame import Frame
from twin.rig.layout import layout_of
from twin.rig.sensors import Sensors
from twin.scenarios.runs import Assembly
from twin.sil.protocol import (
    FLAG_LAST,
    I16,
    MAGIC_COMMAND,
    MAGIC_FRAME,
    VERSION,
    FrameError,
    command_struct,
    frame_struct,
    pack_hello,
    unpack_frame,
)
from twin.sil.remote import SPIN_S_DEFAULT, receive, wire_for
from twin.sim.contract import bind, read_only
from twin.sim.control import ControllerFailed, ControlStep
from twin.sim.engine import observation
from twin.sim.log import Log
from twin.sim.period import References
from twin.sim.trace import with_trace


class Received(NamedTuple):
    """A received sensor frame's fields (``twin.sil.protocol.SensorFrame``'s, unchecked)."""

    k: int
    flags: int
    n_dac: int
    enc: tuple[int, ...]
    tach: tuple[int, ...]
    brake: tuple[int, ...]


class ClientError(Exception):
    """The client stops: ``str`` is its one line (the exit status is 1).

    ``trace``: where its controller failed (``twin.sim.trace.Trace``), else None.
    """

    trace: Any = None


@dataclasses.dataclass
class ClientResult:
    """What the client computed.

    Attributes:
        samples: Commands sent.
        log: The computer's channels per sample (``t``, ``u_cmd``, the readings, the
            references and the telemetry, named as in the twin's log).
    """

    samples: int
    log: dict[str, np.ndarray]


class Client:
    """The rig's computer of one run, across a UDP socket from ``twin serve``.

    Args:
        address: The server's numeric (IPv4 address, port).
        assembly: The run, assembled for this side (B = 1: the controller, goal, states).
        n: The run's samples (the serve's duration times the rate): the log's length.
        timeout: s; silence of the server that ends the client.
        spin: s; how long a receive polls before it blocks (``twin.sil.remote``).
    """

    def __init__(
        self,
        address: tuple[str, int],
        assembly: Assembly,
        n: int,
        timeout: float = 1.0,
        spin: float = SPIN_S_DEFAULT,
    ) -> None:
        arm, run = assembly.arm, assembly.runs[0]
        self.address, self.timeout, self.arm, self.spin = address, timeout, arm, spin
        layout = layout_of(arm)
        self.frame = frame = Frame(1, layout)
        self.wire = wire_for(run.config, arm, assembly.states[0, : arm.n])
        self.computer = Sensors([run.config], [np.random.default_rng(0)], arm=arm)
        state = assembly.states.T  # (2n, 1)
        self.computer.filter.reset(state[: arm.n], state[arm.n :])
        self.references = References(frame, assembly.goal.references(arm))
        obs = observation(arm, frame, assembly.goal, self.references.t)
        view = read_only(obs)
        self.controller = assembly.controller
        self.ctrl = bind(self.controller, reserved={*layout.channels, *layout.flags})
        n_, r_ = layout.n, layout.r
        kept = [*layout.group("u_cmd"), *layout.rows[2 * n_ : 4 * n_ + 3 * r_]]  # readings, refs
        self.log = Log(n, 1, kept, layout)
        self.telemetry = [(self.log.add_channel(name), name) for name in self.ctrl.telemetry_names]
        two_step = assembly.goal.two_step
        self.step = ControlStep(self.ctrl, obs, view, frame, two_step, self.telemetry,
                                self._brakes)  # fmt: skip
        self.level = np.full(self.wire.nb, self.ctrl.elbow_locked_at_start, dtype=bool)
        self._commands = self.ctrl.brake_command is not None
        self._command = command_struct(len(self.wire.torque_per_code), self.wire.nb)
        self._bare = command_struct(len(self.wire.torque_per_code), 0)
        self._counts = (arm.n, len(self.wire.tach_rows), self.wire.nb, arm.r)
        self._frame = frame_struct(*self._counts[:3])
        w = self.wire  # (k, 1) buffers and constants of the conversions, made once
        self._cnt, self._codes = np.zeros((arm.n, 1)), np.zeros((len(w.tach_rows), 1))
        self._origin, self._res = w.origin[:, None], w.encoder_res[:, None]
        self._tres = w.tach_res[:, None]

    def _brakes(self, t: float, command: np.ndarray | None) -> None:
        """The controller's brake command becomes the commanded level (the wire's bits)."""
        if command is not None:
            self.level[:] = np.asarray(command).reshape(-1)[: self.wire.nb]

    def run(self) -> ClientResult:
        """Hello, then a command per frame until the last frame.

        Raises:
            ClientError: The server fell silent, served another arm, or the controller
                failed (one line each).
        """
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.sendto(pack_hello(), self.address)
            return self._loop(sock)
        finally:
            sock.close()

    def _loop(self, sock: socket.socket) -> ClientResult:
        self.controller.reset()
        log, k_next, last = self.log, 0, False
        while not last:
            frame = self._receive(sock, k_next)
            k, last = frame.k, bool(frame.flags & FLAG_LAST)
            if last and not frame.n_dac:  # the run stopped early: no command is wanted
                break
            if k >= log.n:
                raise ClientError(f"the twin runs past this client's {log.n} samples: give "
                                  "the serve's --duration")  # fmt: skip
            t = k / self.wire.rate
            codes = self._compute(frame, k, t)
            bits = self.level.astype(np.uint8).tolist() if self._commands else []
            fmt = self._command if bits else self._bare
            sock.sendto(fmt.pack(MAGIC_COMMAND, VERSION, 0, k, len(codes), len(bits), 0,
                                 *codes, *bits), self.address)  # fmt: skip
            log.record(k, self.frame)
            log.length = k_next = k + 1
        log.arrays["t"][: log.length] = np.arange(log.length) / self.wire.rate  # as the engine's
        log.lengths[0] = log.length
        return ClientResult(log.length, log.variant(0).as_dict())

    def _receive(self, sock: socket.socket, k: int) -> Any:
        """The frame of sample ``k`` (older or foreign datagrams are skipped)."""
        until = time.perf_counter() + self.timeout
        while True:
            got = receive(sock, until, self.spin)
            if got is None:
                if time.perf_counter() < until:  # an ICMP error: nothing listens there
                    host, port = self.address
                    raise ClientError(f"no twin serve at {host}:{port}")
                hint = " (is a twin serve listening there?)" if k == 0 else ""
                raise ClientError(f"server silent for {float(self.timeout)} s at sample {k}{hint}")
            data, addr = got
            if addr[1] != self.address[1]:
                continue
            frame = self._parse(data)
            if frame is None or frame.k < k:
                continue
            if frame.flags & FLAG_LAST and frame.n_dac == 0:
                return frame
            if (len(frame.enc), len(frame.tach), len(frame.brake), frame.n_dac) != self._counts:
                raise ClientError(
                    f"the server's arm has {len(frame.enc)} joints, {frame.n_dac} motors and "
                    f"{len(frame.brake)} brakes; this client's {self.arm.name} has "
                    f"{self.arm.n}, {self.arm.r} and {self.wire.nb} (give the same --arm)"
                )
            if k == 0 and frame.brake and bool(frame.brake[0]) != bool(self.level[:1].any()):
                raise ClientError(self._locked_mismatch(bool(frame.brake[0])))
            return frame

    def _parse(self, data: bytes) -> Any:
        """A sensor frame, or None for a datagram that is none (the arm's: one unpack)."""
        if len(data) == self._frame.size and data[:4] == MAGIC_FRAME:  # the common case
            v = self._frame.unpack(data)
            if v[1] == VERSION and v[5:9] == self._counts:
                n, nt = self._counts[0], self._counts[1]
                return Received(v[3], v[2], v[8], v[9 : 9 + n], v[9 + n : 9 + n + nt],
                              v[9 + n + nt :])  # fmt: skip
        try:
            f = unpack_frame(data)
        except FrameError:
            return None
        return Received(f.k, f.flags, f.n_dac, f.enc, f.tach, f.brake)

    def _locked_mismatch(self, engaged: bool) -> str:
        if self.ctrl.elbow_locked_at_start:
            return (f"controller {self.ctrl.name} starts with the brakes engaged: start "
                    "twin serve with --locked-at-start")  # fmt: skip
        return (
            "twin serve starts with the brakes engaged (--locked-at-start): "
            f"controller {self.ctrl.name} does not"
        )

    def _compute(self, frame: Any, k: int, t: float) -> list[int]:
        """The observation of ``frame``, the controller's call, the D/A codes."""
        fr, w = self.frame, self.wire
        if frame.brake:
            fr.brake[:, 0] = frame.brake
        counts, codes = self._cnt, self._codes
        counts[:, 0] = frame.enc
        counts += self._origin
        codes[:, 0] = frame.tach
        readings(counts, codes, self._res, self._tres, w.tach_rows, fr.meas)
        self.computer.filter(fr.meas)
        self.references.at(t)
        try:
            u = self.step(k, t)
        except ControllerFailed as err:
            raise with_trace(ClientError(f"{err} (sample {k})"), err.trace) from None
        u = np.asarray(u, dtype=float).reshape(-1)
        if not np.isfinite(u).all():
            raise ClientError(
                f"controller {self.ctrl.name} returned a non-finite torque (sample {k})"
            )
        fr.u_cmd[:, 0] = u
        code = np.clip(dac_codes(u, w.torque_per_code), *I16)  # the wire's; the D/A clips
        return [int(c) for c in code]
