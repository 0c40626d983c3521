"""The SIL wire protocol v1: UDP datagrams between ``twin serve`` and a controller (issue 20).

Every datagram is little-endian with no padding (``struct`` formats starting with ``<``);
the C header ``examples/sil/twin_sil.h`` is the same contract.

Sensor frame, twin -> controller (:class:`SensorFrame`, :func:`pack_frame`), 28 bytes of
header then the arrays:

========  ==================  ===================================================
offset    field               meaning
========  ==================  ===================================================
0         magic ``4s``        ``b"TWS1"`` (:data:`MAGIC_FRAME`)
4         version ``u16``     1 (:data:`VERSION`)
6         flags ``u16``       bit 0 :data:`FLAG_LAST`, bit 1 :data:`FLAG_MISSED`
8         k ``u64``           sample index; t = k / rate
16        t ``f64``           sample time [s]
24        n_enc ``u8``        encoder counts below
25        n_tach ``u8``       tachometer codes below
26        n_brake ``u8``      brake states below
27        n_dac ``u8``        the number of D/A codes the command must carry
28        enc ``i32 x n``     encoder counts per joint (arm order), 0 at the start angle
..        tach ``i16 x n``    tachometer A/D codes per motor (clipped as the A/D clips)
..        brake ``u8 x n``    brake state per passive joint as the computer sees it (1 engaged)
========  ==================  ===================================================

Command, controller -> twin (:class:`Command`, :func:`pack_command`), 20 bytes of header
then the arrays:

========  ==================  ===================================================
offset    field               meaning
========  ==================  ===================================================
0         magic ``4s``        ``b"TWC1"`` (:data:`MAGIC_COMMAND`)
4         version ``u16``     1
6         flags ``u16``       0 (receivers ignore it)
8         k ``u64``           the sample answered; :data:`HELLO_K` = hello
16        n_dac ``u8``        D/A codes below
17        n_brake ``u8``      brake commands below: 0 (none this sample) or the arm's count
18        reserved ``u16``    0 (receivers ignore it)
20        dac ``i16 x n``     D/A code per motor (the twin clips to the converter's range)
..        brake ``u8 x n``    brake command per passive joint (1 engage)
========  ==================  ===================================================

The last frame of a run carries :data:`FLAG_LAST`; the controller answers it, then stops.
A run that ends early (the simulation failed) ends with a last frame whose n_dac is 0: it
wants no command, and the controller stops without answering it (its arrays carry no
readings).

A hello (:func:`pack_hello`) is a command header with k = :data:`HELLO_K`, no arrays.  The
server checks each command with :func:`parse_command`, which returns the command or one of
:data:`REASONS`, the keys of the ``rejected`` counts (the server adds its own, such as a
datagram from another address).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache

#: The sensor frame's magic (twin -> controller).
MAGIC_FRAME = b"TWS1"
#: The command's magic (controller -> twin).
MAGIC_COMMAND = b"TWC1"
#: The protocol version carried by every datagram.
VERSION = 1
#: The k of a hello: the largest u64, 2^64 - 1.
HELLO_K = 2**64 - 1
#: Frame flag bit 0: the last frame of the run (the controller answers it, then stops; with
#: n_dac = 0 the run ended early and the frame wants no answer).
FLAG_LAST = 1
#: Frame flag bit 1: the previous command missed its deadline (real time; the D/A held).
FLAG_MISSED = 2

#: The frame's header: magic, version, flags, k, t, n_enc, n_tach, n_brake, n_dac.
FRAME_HEADER = struct.Struct("<4sHHQd4B")
#: The command's header: magic, version, flags, k, n_dac, n_brake, reserved.
COMMAND_HEADER = struct.Struct("<4sHHQBBH")

#: Why :func:`parse_command` rejects a datagram, in the order it checks:
#: ``short`` (fewer bytes than the header or than its counts say), ``magic`` (not TWC1),
#: ``version`` (not 1), ``counts`` (n_dac is not the frame's, n_brake neither 0 nor the
#: arm's, or bytes beyond the arrays; a hello during the run too), ``k`` (answers another
#: sample than the one awaited).
REASONS = ("short", "magic", "version", "counts", "k")

_U8 = 255
#: The ranges of the wire's i16 (tachometer and D/A codes) and i32 (encoder counts).
I16 = (-(2**15), 2**15 - 1)
I32 = (-(2**31), 2**31 - 1)


class ProtocolError(ValueError):
    """A datagram that is not a valid v1 frame or command.

    Attributes:
        reason: One of :data:`REASONS` (``k`` only from :func:`parse_command`).
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


class FrameError(ProtocolError):
    """A datagram that is not a valid v1 sensor frame (raised by :func:`unpack_frame`)."""


class CommandError(ProtocolError):
    """A datagram that is not a valid v1 command (raised by :func:`unpack_command`)."""


def _ints(values: tuple[int, ...], bounds: tuple[int, int], name: str) -> tuple[int, ...]:
    """``values`` as a tuple of Python ints, each checked within ``bounds`` (inclusive)."""
    out = tuple(int(v) for v in values)
    if len(out) > _U8:
        raise ValueError(f"{name}: {len(out)} values, at most {_U8}")
    lo, hi = bounds
    for v in out:
        if not lo <= v <= hi:
            raise ValueError(f"{name}: {v} outside [{lo}, {hi}]")
    return out


@dataclass(frozen=True)
class SensorFrame:
    """One sample's readings as the rig's computer sees them (twin -> controller).

    Sequences given are stored as tuples of ints (numpy integers are accepted).

    Attributes:
        k: Sample index (u64); the sample time is k / rate.
        t: Sample time [s].
        flags: :data:`FLAG_LAST` | :data:`FLAG_MISSED` (u16).
        enc: Encoder counts per joint in arm order (i32), 0 at the start angle: each
            counter's floor(theta / res) - floor(theta0 / res) (docs/sil.md).
        tach: Tachometer A/D codes per motor (i16), clipped as the A/D clips.
        brake: Brake state per passive joint (u8; 1 engaged).
        n_dac: The number of D/A codes the command must carry (u8).
    """

    k: int
    t: float
    flags: int
    enc: tuple[int, ...]
    tach: tuple[int, ...]
    brake: tuple[int, ...]
    n_dac: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "enc", _ints(self.enc, I32, "enc"))
        object.__setattr__(self, "tach", _ints(self.tach, I16, "tach"))
        object.__setattr__(self, "brake", _ints(self.brake, (0, _U8), "brake"))
        if not 0 <= self.k < 2**64:
            raise ValueError(f"k: {self.k} outside u64")
        if not 0 <= self.flags < 2**16:
            raise ValueError(f"flags: {self.flags} outside u16")
        if not 0 <= self.n_dac <= _U8:
            raise ValueError(f"n_dac: {self.n_dac} outside u8")


@dataclass(frozen=True)
class Command:
    """One sample's outputs from the controller (controller -> twin).

    Attributes:
        k: The sample this command answers (u64); :data:`HELLO_K` for a hello.
        dac: D/A code per motor (i16); the twin clips to the converter's range.
        brake: Brake command per passive joint (u8; 1 engage), or empty: no brake command
            this sample.
    """

    k: int
    dac: tuple[int, ...]
    brake: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "dac", _ints(self.dac, I16, "dac"))
        object.__setattr__(self, "brake", _ints(self.brake, (0, _U8), "brake"))
        if not 0 <= self.k < 2**64:
            raise ValueError(f"k: {self.k} outside u64")


@lru_cache(maxsize=64)
def frame_struct(n_enc: int, n_tach: int, n_brake: int) -> struct.Struct:
    """The whole sensor frame's format for these counts (header and arrays, no padding).

    Args:
        n_enc: Encoder counts.
        n_tach: Tachometer codes.
        n_brake: Brake states.

    Returns:
        The compiled ``struct.Struct``; its ``size`` is the datagram's length [bytes].
    """
    return struct.Struct(f"<4sHHQd4B{n_enc}i{n_tach}h{n_brake}B")


@lru_cache(maxsize=64)
def command_struct(n_dac: int, n_brake: int) -> struct.Struct:
    """The whole command's format for these counts (header and arrays, no padding).

    Args:
        n_dac: D/A codes.
        n_brake: Brake commands.

    Returns:
        The compiled ``struct.Struct``; its ``size`` is the datagram's length [bytes].
    """
    return struct.Struct(f"<4sHHQBBH{n_dac}h{n_brake}B")


def pack_frame(frame: SensorFrame) -> bytes:
    """The datagram of a sensor frame.

    Args:
        frame: The frame.

    Returns:
        ``FRAME_HEADER.size`` + 4 n_enc + 2 n_tach + n_brake bytes.
    """
    ne, nt, nb = len(frame.enc), len(frame.tach), len(frame.brake)
    return frame_struct(ne, nt, nb).pack(
        MAGIC_FRAME,
        VERSION,
        frame.flags,
        frame.k,
        frame.t,
        ne,
        nt,
        nb,
        frame.n_dac,
        *frame.enc,
        *frame.tach,
        *frame.brake,
    )


def unpack_frame(data: bytes) -> SensorFrame:
    """The sensor frame in a datagram.

    Args:
        data: The datagram.

    Returns:
        The frame.

    Raises:
        FrameError: With reason ``short``, ``magic``, ``version`` or ``counts`` (bytes
            beyond the arrays).
    """
    if len(data) < FRAME_HEADER.size:
        raise FrameError("short", f"{len(data)} bytes, the header is {FRAME_HEADER.size}")
    magic, version, flags, k, t, ne, nt, nb, n_dac = FRAME_HEADER.unpack_from(data)
    if magic != MAGIC_FRAME:
        raise FrameError("magic", f"{magic!r}, not {MAGIC_FRAME!r}")
    if version != VERSION:
        raise FrameError("version", f"{version}, not {VERSION}")
    full = frame_struct(ne, nt, nb)
    if len(data) != full.size:
        reason = "short" if len(data) < full.size else "counts"
        raise FrameError(reason, f"{len(data)} bytes, the counts say {full.size}")
    values = full.unpack(data)[9:]
    return SensorFrame(
        k=k,
        t=t,
        flags=flags,
        enc=values[:ne],
        tach=values[ne : ne + nt],
        brake=values[ne + nt :],
        n_dac=n_dac,
    )


def pack_command(command: Command) -> bytes:
    """The datagram of a command (flags and reserved 0).

    Args:
        command: The command.

    Returns:
        ``COMMAND_HEADER.size`` + 2 n_dac + n_brake bytes.
    """
    nd, nb = len(command.dac), len(command.brake)
    return command_struct(nd, nb).pack(
        MAGIC_COMMAND, VERSION, 0, command.k, nd, nb, 0, *command.dac, *command.brake
    )


def pack_hello() -> bytes:
    """The hello datagram: a command with k = :data:`HELLO_K` and no arrays (20 bytes)."""
    return COMMAND_HEADER.pack(MAGIC_COMMAND, VERSION, 0, HELLO_K, 0, 0, 0)


def unpack_command(data: bytes) -> Command:
    """The command in a datagram (a hello too: k = :data:`HELLO_K`, no arrays).

    Flags and reserved are ignored (v1 senders set them 0).

    Args:
        data: The datagram.

    Returns:
        The command.

    Raises:
        CommandError: With reason ``short``, ``magic``, ``version`` or ``counts`` (bytes
            beyond the arrays).
    """
    if len(data) < COMMAND_HEADER.size:
        raise CommandError("short", f"{len(data)} bytes, the header is {COMMAND_HEADER.size}")
    magic, version, _flags, k, nd, nb, _reserved = COMMAND_HEADER.unpack_from(data)
    if magic != MAGIC_COMMAND:
        raise CommandError("magic", f"{magic!r}, not {MAGIC_COMMAND!r}")
    if version != VERSION:
        raise CommandError("version", f"{version}, not {VERSION}")
    full = command_struct(nd, nb)
    if len(data) != full.size:
        reason = "short" if len(data) < full.size else "counts"
        raise CommandError(reason, f"{len(data)} bytes, the counts say {full.size}")
    values = full.unpack(data)[7:]
    return Command(k=k, dac=values[:nd], brake=values[nd:])


def is_hello(data: bytes) -> bool:
    """Whether a datagram is a hello: a valid command with k = :data:`HELLO_K`, no arrays.

    Args:
        data: The datagram.

    Returns:
        True for a hello (flags and reserved are ignored).
    """
    try:
        command = unpack_command(data)
    except CommandError:
        return False
    return command.k == HELLO_K and not command.dac and not command.brake


def parse_command(data: bytes, expect_k: int, n_dac: int, n_brake: int) -> Command | str:
    """The command answering sample ``expect_k``, or why the datagram is rejected.

    Args:
        data: The datagram.
        expect_k: The sample awaited.
        n_dac: The D/A codes the command must carry (the frame's n_dac).
        n_brake: The arm's passive joints: the command carries 0 or this many brake
            commands.

    Returns:
        The command, or one of :data:`REASONS` (checked in that order): ``short``,
        ``magic``, ``version``, ``counts`` (a hello included), ``k``.
    """
    try:
        command = unpack_command(data)
    except CommandError as error:
        return error.reason
    if len(command.dac) != n_dac or len(command.brake) not in (0, n_brake):
        return "counts"
    if command.k != expect_k:
        return "k"
    return command
