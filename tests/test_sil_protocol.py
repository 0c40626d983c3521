"""The SIL wire protocol v1 (twin/sil/protocol.py; issue 20): layout, round trips, rejections."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from twin.sil import protocol as p

# The paper's arm: two encoders (shoulder, elbow), one tachometer and one D/A (the shoulder
# motor), one brake (the passive elbow).
PAPER = {"n_enc": 2, "n_tach": 1, "n_brake": 1, "n_dac": 1}


def paper_frame(**kw) -> p.SensorFrame:
    args = {
        "k": 7,
        "t": 7 / 2900,
        "flags": 0,
        "enc": (-123, 4567),
        "tach": (-2048,),
        "brake": (1,),
        "n_dac": 1,
    }
    return p.SensorFrame(**{**args, **kw})


def test_constants():
    assert p.MAGIC_FRAME == b"TWS1" and p.MAGIC_COMMAND == b"TWC1"
    assert p.VERSION == 1 and p.HELLO_K == 2**64 - 1
    assert (p.FLAG_LAST, p.FLAG_MISSED) == (1, 2)
    assert p.FRAME_HEADER.size == 28 and p.COMMAND_HEADER.size == 20
    assert p.REASONS == ("short", "magic", "version", "counts", "k")


def test_paper_arm_datagram_sizes():
    frame = p.pack_frame(paper_frame())
    assert len(frame) == 28 + 2 * 4 + 1 * 2 + 1 == 39
    assert len(p.pack_command(p.Command(k=7, dac=(100,), brake=(0,)))) == 20 + 2 + 1 == 23
    assert len(p.pack_command(p.Command(k=7, dac=(100,)))) == 20 + 2 == 22
    assert len(p.pack_hello()) == 20
    assert p.frame_struct(2, 1, 1).size == 39 and p.command_struct(1, 1).size == 23


def test_frame_layout_byte_by_byte():
    """The issue's table, field by field at its offset (no padding, little-endian)."""
    data = p.pack_frame(paper_frame(k=0x0102030405060708, t=1.5, flags=3))
    assert data[0:4] == b"TWS1"
    assert data[4:6] == b"\x01\x00"  # version u16
    assert data[6:8] == b"\x03\x00"  # flags u16
    assert data[8:16] == bytes([8, 7, 6, 5, 4, 3, 2, 1])  # k u64
    assert data[16:24] == struct.pack("<d", 1.5)  # t f64
    assert data[24:28] == bytes([2, 1, 1, 1])  # n_enc, n_tach, n_brake, n_dac
    assert data[28:36] == (-123).to_bytes(4, "little", signed=True) + (4567).to_bytes(4, "little")
    assert data[36:38] == (-2048).to_bytes(2, "little", signed=True)
    assert data[38:39] == b"\x01"


def test_command_layout_byte_by_byte():
    data = p.pack_command(p.Command(k=5, dac=(-3,), brake=(1,)))
    assert data[0:4] == b"TWC1"
    assert data[4:8] == b"\x01\x00\x00\x00"  # version 1, flags 0
    assert data[8:16] == (5).to_bytes(8, "little")
    assert data[16:20] == b"\x01\x01\x00\x00"  # n_dac, n_brake, reserved
    assert data[20:22] == (-3).to_bytes(2, "little", signed=True)
    assert data[22:23] == b"\x01"
    assert p.pack_hello() == b"TWC1\x01\x00\x00\x00" + b"\xff" * 8 + b"\x00" * 4


def test_round_trips():
    frame = paper_frame(flags=p.FLAG_LAST | p.FLAG_MISSED)
    assert p.unpack_frame(p.pack_frame(frame)) == frame
    for command in (p.Command(k=7, dac=(-32768,), brake=(1,)), p.Command(k=0, dac=(32767,))):
        assert p.unpack_command(p.pack_command(command)) == command
    hello = p.unpack_command(p.pack_hello())
    assert hello == p.Command(k=p.HELLO_K, dac=(), brake=())
    assert p.is_hello(p.pack_hello())
    assert not p.is_hello(p.pack_command(p.Command(k=0, dac=(1,))))
    assert not p.is_hello(b"TWC1")


def test_numpy_values_become_python_ints():
    frame = paper_frame(enc=np.array([1, -2], dtype=np.int64), tach=np.array([3], np.int16))
    assert frame.enc == (1, -2) and type(frame.enc[0]) is int and frame.tach == (3,)
    assert p.unpack_frame(p.pack_frame(frame)) == frame


@given(
    k=st.integers(0, 2**64 - 1),
    t=st.floats(allow_nan=False),
    flags=st.integers(0, 2**16 - 1),
    enc=st.lists(st.integers(-(2**31), 2**31 - 1), max_size=6),
    tach=st.lists(st.integers(-(2**15), 2**15 - 1), max_size=6),
    brake=st.lists(st.integers(0, 255), max_size=6),
    n_dac=st.integers(0, 255),
)
def test_frame_round_trip_any(k, t, flags, enc, tach, brake, n_dac):
    frame = p.SensorFrame(k, t, flags, tuple(enc), tuple(tach), tuple(brake), n_dac)
    data = p.pack_frame(frame)
    assert len(data) == 28 + 4 * len(enc) + 2 * len(tach) + len(brake)
    assert p.unpack_frame(data) == frame


@given(
    k=st.integers(0, 2**64 - 1),
    dac=st.lists(st.integers(-(2**15), 2**15 - 1), max_size=6),
    brake=st.lists(st.integers(0, 255), max_size=6),
)
def test_command_round_trip_any(k, dac, brake):
    command = p.Command(k, tuple(dac), tuple(brake))
    assert p.unpack_command(p.pack_command(command)) == command


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("enc", (2**31, 0)),
        ("tach", (2**15,)),
        ("brake", (256,)),
        ("k", -1),
        ("k", 2**64),
        ("flags", 2**16),
        ("n_dac", 256),
        ("enc", tuple(range(256))),
    ],
)
def test_frame_values_out_of_range(field, value):
    with pytest.raises(ValueError, match=field):
        paper_frame(**{field: value})


def test_command_values_out_of_range():
    with pytest.raises(ValueError, match="dac"):
        p.Command(k=0, dac=(-32769,))
    with pytest.raises(ValueError, match="brake"):
        p.Command(k=0, dac=(0,), brake=(-1,))


def good_command(k=7, dac=(100,), brake=(1,)) -> bytes:
    return p.pack_command(p.Command(k=k, dac=dac, brake=brake))


def test_parse_command_accepts():
    assert p.parse_command(good_command(), 7, 1, 1) == p.Command(7, (100,), (1,))
    # n_brake = 0: no brake command this sample
    assert p.parse_command(good_command(brake=()), 7, 1, 1) == p.Command(7, (100,), ())
    # flags and reserved are ignored
    data = bytearray(good_command())
    data[6:8] = b"\xff\xff"
    data[18:20] = b"\x01\x02"
    assert p.parse_command(bytes(data), 7, 1, 1) == p.Command(7, (100,), (1,))


def replace(data: bytes, offset: int, new: bytes) -> bytes:
    return data[:offset] + new + data[offset + len(new) :]


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "short"),
        (good_command()[:19], "short"),  # less than the header
        (good_command()[:22], "short"),  # the header, not all of its arrays
        (replace(good_command(), 0, b"TWS1"), "magic"),
        (b"XXXX" + good_command()[4:], "magic"),
        (replace(good_command(), 4, b"\x02\x00"), "version"),
        (good_command() + b"\x00", "counts"),  # bytes beyond the arrays
        (good_command(dac=(1, 2)), "counts"),  # n_dac other than the frame's
        (good_command(dac=()), "counts"),
        (good_command(brake=(1, 1)), "counts"),  # n_brake neither 0 nor the arm's
        (p.pack_hello(), "counts"),  # a hello during the run
        (good_command(k=6), "k"),  # a late answer to the previous sample
        (good_command(k=8), "k"),
        (good_command(k=p.HELLO_K), "k"),
    ],
)
def test_parse_command_rejects(data, reason):
    assert reason in p.REASONS
    assert p.parse_command(data, 7, 1, 1) == reason
    if reason in ("short", "magic", "version"):
        with pytest.raises(p.CommandError) as error:
            p.unpack_command(data)
        assert error.value.reason == reason


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (p.pack_frame(paper_frame())[:27], "short"),
        (p.pack_frame(paper_frame())[:38], "short"),
        (b"TWC1" + p.pack_frame(paper_frame())[4:], "magic"),
        (replace(p.pack_frame(paper_frame()), 4, b"\x00\x00"), "version"),
        (p.pack_frame(paper_frame()) + b"\x00", "counts"),
    ],
)
def test_unpack_frame_rejects(data, reason):
    with pytest.raises(p.FrameError) as error:
        p.unpack_frame(data)
    assert error.value.reason == reason
    assert isinstance(error.value, ValueError)
