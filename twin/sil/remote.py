"""The twin's side of the wire: a controller in another process, seen as a twin controller.

``twin serve`` runs the scenario exactly as ``twin run`` does (``twin.scenarios.runs``, the
one engine and its one period order), with :class:`Remote` as the controller.  At each
sample the engine hands :class:`Remote` the observation, which holds the rig computer's
readings (``twin.rig.computer``: encoder counts times the resolution, tachometer codes
times theirs); :class:`Remote` turns them back into the hardware's whole numbers (exact:
they are integers times the resolution), sends the sensor frame, receives the command,
and returns its D/A codes as torques (code x torque per code, which the D/A converts back
into the same code, clipping and counting as in-process) and its brake bits as the brake
command.  Lockstep waits for each command; real time paces the frames by the wall clock.

See docs/sil.md for the protocol, the modes and what is measured.
"""

from __future__ import annotations

import dataclasses
import math
import select
import socket
import time
from typing import Any

import numpy as np

from twin.plant.arm import Arm
from twin.plant.config import PlantConfig
from twin.plant.mjcf import build_model, resolve
from twin.rig.actuator import torque_per_code
from twin.rig.sensors import Sensors
from twin.sil.protocol import (
    FLAG_LAST,
    FLAG_MISSED,
    I16,
    I32,
    MAGIC_COMMAND,
    MAGIC_FRAME,
    REASONS,
    VERSION,
    frame_struct,
    is_hello,
    parse_command,
)

#: Modes of ``twin serve``.
MODES = ("lockstep", "realtime")
#: s; the twin's own share of a real-time period: a command must arrive this long before
#: the next frame is due, so the twin can step the period and send that frame on time.
RESERVE_S = 100e-6
#: s; how long a real-time serve whose last command was missed keeps taking late answers
LINGER_S = 0.5
#: Periods; a frame this late restarts the real-time schedule from its send time (a
#: "slip", counted), instead of every later frame being late: a stall of the machine
#: costs its own samples, not the rest of the run's.
SLIP_PERIODS = 10
#: s; in real time the server sleeps until this long before a frame is due, then spins:
#: more than a period, so in steady state it never sleeps (a sleeping thread wakes up to
#: milliseconds late on a virtual machine's idle core, measured: 2 ms p99).
SPIN_S = 2e-3
#: µs; the width of a histogram bin (cyclictest's is 1 µs; 10 µs keeps the JSON short).
BIN_US = 10
#: Histogram bins (0 ... BIN_US * BINS µs; later values are counted as overflow).
BINS = 200
#: Bytes; larger than any datagram of the protocol (a longer one is cut and rejected).
MAX_DATAGRAM = 2048
#: s; a receiver polls its socket this long before it blocks (``--spin-us``): the other
#: side's answer then costs no scheduler wake-up (20-100 µs on a 2-core machine), at the
#: price of a busy core while it waits.  0 on a loaded machine (docs/sil.md).
SPIN_S_DEFAULT = 1e-3


_NONE_WAITING = object()  # what _waiting returns when no datagram waits


def _waiting(sock: socket.socket) -> Any:
    """The datagram waiting in a non-blocking ``sock`` (:data:`_NONE_WAITING`: none).

    None when the socket reported an earlier send's ICMP error (the peer is gone).
    """
    try:
        return sock.recvfrom(MAX_DATAGRAM)
    except (BlockingIOError, InterruptedError):
        return _NONE_WAITING
    except ConnectionError:
        return None


def receive(sock: socket.socket, until: float, spin: float) -> tuple[bytes, Any] | None:
    """One datagram from a non-blocking ``sock`` before ``until`` (perf_counter [s]).

    Polls for ``spin`` seconds, then waits in ``select``.  None when nothing came in time
    (or the socket reported an earlier send's ICMP error: the peer is gone).
    """
    now = time.perf_counter()
    polls = min(until, now + spin)
    while (got := _waiting(sock)) is _NONE_WAITING and (now := time.perf_counter()) < polls:
        pass
    while got is _NONE_WAITING and now < until:
        if select.select([sock], [], [], until - now)[0]:
            got = _waiting(sock)
        now = time.perf_counter()
    return None if got is _NONE_WAITING else got


class Silent(Exception):  # noqa: N818 - the controller's state, raised to end the run
    """The controller sent no valid command for the timeout (its one line is ``str``)."""


@dataclasses.dataclass(frozen=True)
class Wire:
    """What turns the computer's readings into the hardware's numbers, and codes back.

    Attributes:
        encoder_res: (n,) [rad per count].
        origin: (n,) the counts at the start angle (a frame's counts are relative to it).
        tach_rows: Joints with a tachometer (their rates are A/D codes on the wire).
        tach_res: (nt,) [rad/s per code].
        torque_per_code: (r,) [N m per D/A code].
        nb: Brakes.
        rate: Sample rate [Hz].
    """

    encoder_res: np.ndarray
    origin: np.ndarray
    tach_rows: np.ndarray
    tach_res: np.ndarray
    torque_per_code: np.ndarray
    nb: int
    rate: float


def wire_for(config: PlantConfig, arm: Arm, start: np.ndarray) -> Wire:
    """The wire of one run: its rig's sensors and D/A (the same objects the rig builds).

    Args:
        config: The run's plant config.
        arm: The arm.
        start: (n,) the start angles [rad].
    """
    sensors = Sensors([config], [np.random.default_rng(0)], arm=arm)
    res = sensors.encoder_res[:, 0]
    top = resolve(build_model(config, arm=arm), arm).torque_maxes
    return Wire(
        encoder_res=res,
        origin=np.floor(np.asarray(start, dtype=float) / res),
        tach_rows=sensors.tach_rows,
        tach_res=sensors.tach_res[:, 0],
        torque_per_code=torque_per_code(config, arm, top),
        nb=len(arm.brake_index),
        rate=config.sample_rate_hz,
    )


def over_sil(config: PlantConfig) -> str | None:
    """Why a plant cannot run over the wire (None: it can).

    The wire carries counts, A/D codes and D/A codes: ideal sensors or an ideal D/A have
    none, and the rate-estimate noise acts inside the rig's computer, which is remote.
    """
    if not config.use_sensors:
        return "ideal sensors (use_sensors = false) have no counts to send"
    if not config.use_dac:
        return "an ideal D/A (use_dac = false) has no codes to receive"
    if config.elbow_rate_noise_std:
        return (
            "elbow_rate_noise_std acts on the computer's rate estimate, which is the "
            "client's: leave it 0"
        )
    return None


class Link:
    """The server's UDP socket and the one controller it serves.

    Args:
        sock: A bound UDP socket.
        mode: ``lockstep`` or ``realtime``.
        timeout: s; silence that ends the run.
        connect_timeout: s; how long to wait for the hello.
        spin: s; how long a receive polls before it blocks (:data:`SPIN_S_DEFAULT`).
    """

    def __init__(
        self,
        sock: socket.socket,
        mode: str,
        timeout: float,
        connect_timeout: float,
        spin: float = SPIN_S_DEFAULT,
    ) -> None:
        self.sock, self.mode, self.spin = sock, mode, spin
        sock.setblocking(False)
        self.timeout, self.connect_timeout = timeout, connect_timeout
        self.peer: Any = None
        self.rejected = dict.fromkeys((*REASONS, "late", "address"), 0)

    def receive(self, until: float) -> tuple[bytes, Any] | None:
        """One datagram before ``until`` (perf_counter [s]), or None when none came."""
        return receive(self.sock, until, self.spin)

    def wait_hello(self) -> None:
        """Waits for a hello; its sender is the controller from then on.

        Raises:
            Silent: No hello within the connect timeout.
        """
        until = time.perf_counter() + self.connect_timeout
        while True:
            got = self.receive(until)
            if got is None:
                if time.perf_counter() >= until:
                    raise Silent(f"no controller said hello within {self.connect_timeout:g} s")
                continue
            data, addr = got
            if is_hello(data):
                self.peer = addr
                return
            self.rejected["counts" if data[:4] == MAGIC_COMMAND else "magic"] += 1

    def send(self, data: bytes) -> None:
        """Sends to the controller (a vanished peer is the receive side's to notice)."""
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass


class Remote:
    """A controller across the wire, as a controller of the twin (B = 1).

    Args:
        link: The socket and the controller's address.
        wire: The conversions of the run.
        n: Samples of the run (the last frame carries :data:`FLAG_LAST`).
        locked: The run starts with the brakes engaged (``--locked-at-start``).
    """

    telemetry_names = ("sil_latency_us", "sil_missed")

    def __init__(self, link: Link, wire: Wire, n: int, locked: bool = False) -> None:
        self.link, self.wire, self.n = link, wire, n
        self.elbow_locked_at_start = locked
        self.telemetry: dict[str, float] = {"sil_latency_us": 0.0, "sil_missed": 0.0}
        if wire.nb:  # the engine asks for the brake command first: the exchange is there
            self.brake_command = self._brake_command
        n_enc, nt = len(wire.encoder_res), len(wire.tach_rows)
        self._frame = frame_struct(n_enc, nt, wire.nb)
        self._enc = [
            (r, int(o)) for r, o in zip(wire.encoder_res.tolist(), wire.origin, strict=True)
        ]
        self._tach = list(zip(wire.tach_rows.tolist(), wire.tach_res.tolist(), strict=True))
        self._counts = (n_enc, nt, wire.nb, len(wire.torque_per_code))
        #: A frame's exchange: the link's mode, chosen once
        self._send = self._realtime if link.mode == "realtime" else self._lockstep
        self.reset()

    def reset(self) -> None:
        """Before the run: sample 0 next, no command yet (torque 0, the start brakes)."""
        self.k, self.flags, self.sent = 0, 0, 0  # sent: the frames of samples sent
        r, nb = len(self.wire.torque_per_code), self.wire.nb
        self._u = np.zeros(r)
        self._bits = np.zeros((1, nb) if nb > 1 else 1, dtype=bool)  # the last brake bits
        #: This sample's brake command: the command's bits, or None when it carried none
        #: (n_brake = 0) or none came: the twin's own schedule and the held command stand.
        self._brake: np.ndarray | None = None
        self.latency_us: list[float] = []
        self.pacing_us: list[float] = []
        self.misses = 0  # the controller's: no command within its window
        self.late_frames = 0  # the twin's: a frame sent past its command's deadline
        self.slips, self.slipped_s = 0, 0.0  # the schedule restarted late, how often, by [s]
        self.hello_at: float | None = None  # perf_counter [s] of the hello
        self.ended = False
        #: The one line of a silence that ended the run (None: none did).
        self.silence: str | None = None
        self._t0: float | None = None
        self._last_heard = time.perf_counter()

    # -- what the engine calls ---------------------------------------------------

    def _brake_command(self, obs: Any) -> np.ndarray | None:
        """Sample k's exchange (the engine asks for the brake first); its brake bits or None.

        None (the command carried no brake bits, or none came) is no brake command this
        sample, as in-process: the scenario's schedule, run by the twin, and the brakes'
        last command stand.
        """
        self._exchange(obs)
        return self._brake

    def __call__(self, obs: Any) -> np.ndarray:
        """The torque of sample k's command [N m], (1,) or (1, r)."""
        if not self.wire.nb:
            self._exchange(obs)
        u = self._u * self.wire.torque_per_code
        return u[None, :] if len(u) > 1 else u

    # -- the exchange ------------------------------------------------------------

    def _exchange(self, obs: Any) -> None:
        """Sample k's frame out, its command in; a silence is kept as :attr:`silence`."""
        try:
            self._trade(obs)
        except Silent as err:
            self.silence = str(err)
            raise

    def _trade(self, obs: Any) -> None:
        w, k = self.wire, self.k
        if k == 0:
            self.link.wait_hello()
            self.hello_at = time.perf_counter()
            self._t0 = time.perf_counter() + 1e-3  # frame 0 leaves 1 ms after the hello
            self._last_heard = time.perf_counter()
        # the readings are whole counts and codes times their resolutions: exact inverses
        # (Python's round is numpy's rint, half to even; x / r the same IEEE division)
        theta, rates = obs.theta[0].tolist(), obs.thetad[0].tolist()
        enc = [_whole(x / r, I32) - o for x, (r, o) in zip(theta, self._enc, strict=True)]
        tach = [_whole(rates[j] / r, I16) for j, r in self._tach]
        brakes = [int(b) for b in obs.brakes[0].tolist()]
        flags = self.flags | (FLAG_LAST if k == self.n - 1 else 0)
        data = self._frame.pack(MAGIC_FRAME, VERSION, flags, k, k / w.rate, *self._counts,
                                *enc, *tach, *brakes)  # fmt: skip
        self._send(data)
        self.k += 1

    def _lockstep(self, data: bytes) -> None:
        sent = time.perf_counter()
        self.link.send(data)
        self.sent += 1
        command = self._await(sent + self.link.timeout)
        if command is None:
            raise Silent(self._silent())
        self._take(command, sent)

    def _realtime(self, data: bytes) -> None:
        rate, k = self.wire.rate, self.k
        due = self._t0 + k / rate  # type: ignore[operator]
        _wait_until(due)
        sent = time.perf_counter()
        self.link.send(data)
        self.sent += 1
        self.pacing_us.append((sent - due) * 1e6)
        if sent - due > SLIP_PERIODS / rate:  # far behind: the schedule restarts from here
            self._t0 += sent - due  # type: ignore[operator]
            self.slips += 1
            self.slipped_s += sent - due
        deadline = self._t0 + (k + 1) / rate - RESERVE_S  # type: ignore[operator]
        late = sent >= deadline  # the twin itself is behind: no window for the controller
        command = self._await(deadline)
        if command is not None:
            self._take(command, sent)
            self.flags = 0
            return
        if late:  # the D/A and the brake hold the previous command either way
            self.late_frames += 1
        else:
            self.misses += 1
        self.flags = FLAG_MISSED
        self._brake = None  # no command: the brakes' last command holds
        self.telemetry["sil_missed"] = 1.0
        self.telemetry["sil_latency_us"] = math.nan  # no command: no round trip (a gap)
        if time.perf_counter() - self._last_heard > self.link.timeout:
            raise Silent(self._silent())

    def _await(self, until: float) -> Any:
        """The command answering sample k, or None at ``until``; the rest rejected, counted."""
        link, w = self.link, self.wire
        while True:
            got = link.receive(until)
            if got is None:
                if time.perf_counter() >= until:
                    return None
                continue
            data, addr = got
            if addr != link.peer:
                link.rejected["address"] += 1
                continue
            parsed = parse_command(data, self.k, len(w.torque_per_code), w.nb)
            if parsed == "k" and _answered(data) < self.k:
                parsed = "late"  # a command of an earlier sample, after its deadline
            if isinstance(parsed, str):
                link.rejected[parsed] += 1
                continue
            return parsed

    def _take(self, command: Any, sent: float) -> None:
        now = time.perf_counter()
        self._last_heard = now
        latency = (now - sent) * 1e6
        self.latency_us.append(latency)
        self.telemetry["sil_latency_us"] = latency
        self.telemetry["sil_missed"] = 0.0
        self._u[:] = command.dac
        if command.brake:
            self._bits.reshape(-1)[:] = command.brake
            self._brake = self._bits
        else:
            self._brake = None

    def _silent(self) -> str:
        return f"controller silent for {float(self.link.timeout)} s at sample {self.k}"

    def close(self) -> None:
        """After the run: a run that ended early tells the controller with a last frame."""
        if self.ended or self.link.peer is None:
            return
        self.ended = True
        if self.k < self.n:  # the run stopped early: a last frame that wants no command
            w = self.wire
            zeros = [0] * (len(w.encoder_res) + len(w.tach_rows) + w.nb)
            counts = (*self._counts[:3], 0)  # n_dac = 0
            data = self._frame.pack(MAGIC_FRAME, VERSION, FLAG_LAST | self.flags, self.k,
                                    self.k / w.rate, *counts, *zeros)  # fmt: skip
            self.link.send(data)
        elif self.flags & FLAG_MISSED:  # real time: the last frame's answer is still coming
            self._linger()

    def _linger(self) -> None:
        """Takes the late answers to the last frames for up to :data:`LINGER_S`.

        A controller behind the clock is still answering frames it has queued; were the
        socket closed now, its next send would come back as a refused port and end it
        before it reads the last frame.
        """
        until = time.perf_counter() + LINGER_S
        while (got := self.link.receive(until)) is not None:
            if got[1] == self.link.peer and _answered(got[0]) == self.n - 1:
                return

    def stats(self) -> dict[str, Any]:
        """The exchange's figures for the JSON (see docs/sil.md)."""
        out: dict[str, Any] = {
            "mode": self.link.mode,
            "samples": self.sent,
            "misses": self.misses,
            "late_frames": self.late_frames,
            "slips": self.slips,
            "slipped_s": round(self.slipped_s, 6),
            "rejected": dict(self.link.rejected),
            "latency_us": summary(self.latency_us),
        }
        if self.link.mode == "realtime":
            out["pacing_us"] = summary(self.pacing_us)
            out["histogram"] = {
                "bin_us": BIN_US,
                "latency": histogram(self.latency_us),
                "pacing": histogram(np.abs(self.pacing_us)),
            }
        return out


def _whole(x: float, bounds: tuple[int, int]) -> int:
    """The whole number x stands for, within ``bounds`` (0 for a non-finite x)."""
    if not math.isfinite(x):
        return 0
    return min(max(round(x), bounds[0]), bounds[1])


def _answered(data: bytes) -> int:
    """The k a (valid-looking) command answers: its header's u64 at offset 8."""
    return int.from_bytes(data[8:16], "little")


def _wait_until(due: float) -> None:
    """Sleeps until shortly before ``due`` (perf_counter [s]), then spins to it."""
    left = due - time.perf_counter() - SPIN_S
    if left > 0:
        time.sleep(left)
    while time.perf_counter() < due:
        pass


def summary(values: Any) -> dict[str, float]:
    """p50, p99 and max of µs values (0 for none), rounded to 0.1 µs."""
    x = np.asarray(values, dtype=float)
    if not x.size:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    p50, p99 = np.percentile(x, [50, 99])
    return {
        "p50": round(float(p50), 1),
        "p99": round(float(p99), 1),
        "max": round(float(x.max()), 1),
    }


def histogram(values: Any) -> dict[str, Any]:
    """Counts per :data:`BIN_US` bin from 0 (cyclictest's layout), and the overflow."""
    x = np.asarray(values, dtype=float)
    idx = np.floor(x / BIN_US).astype(np.int64) if x.size else np.zeros(0, np.int64)
    counts = np.bincount(np.clip(idx, 0, BINS), minlength=BINS + 1)
    return {"counts": counts[:BINS].tolist(), "overflow": int(counts[BINS])}
