"""The C example of the SIL protocol (examples/sil; issue 20) against the in-process twin.

* ``twin_sil.h`` packs and unpacks the same bytes as ``twin.sil.protocol`` (a small C
  program built here reads and writes datagrams both ways).
* ``smc_client`` derives the same constants as the Python source, to the bit.
* Open loop, without a server: ``smc_client`` is fed, over UDP on 127.0.0.1, the sensor
  frames of an in-process ``twin run tracking --controller smc`` (4 s, the paper's arm) and
  answers each with the D/A code the in-process ``smc`` commanded, rint(u_cmd /
  torque_per_code), on every one of the 11600 samples.
* A last frame with n_dac = 0 (a run that ended early) ends the client, unanswered, exit 0.
* Closed loop: ``twin serve tracking`` (lockstep, 4 s) with ``smc_client`` tracks as the
  in-process ``smc`` does: the same RMS error (the issue asks within 1 %), the same log.

Skipped, with the reason, where there is no C compiler ``cc`` (or no ``make``).
"""

from __future__ import annotations

import json
import os
import re
import selectors
import shutil
import signal
import socket
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.sil import protocol as p

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sil"
SECONDS = 4.0  # the tracking run

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None or shutil.which("make") is None,
    reason="no C compiler `cc` (or no `make`) on PATH: the C example cannot be built",
)


@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Path:
    """smc_client built by the example's Makefile in a copy of examples/sil."""
    build = tmp_path_factory.mktemp("sil") / "sil"
    shutil.copytree(EXAMPLE, build, ignore=shutil.ignore_patterns("smc_client"))
    done = subprocess.run(["make", "-C", str(build)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "warning" not in done.stderr, done.stderr  # -Wall -Wextra clean
    return build / "smc_client"


@pytest.fixture(scope="module")
def tracking():
    """The in-process run: ``twin run tracking --controller smc --duration 4`` (its Run)."""
    from twin.scenarios.runs import run_scenario

    runs = run_scenario("tracking", ["smc"], duration=SECONDS)
    assert runs.failure is None
    return runs.runs["smc"]


def units() -> dict[str, float]:
    from twin.plant.arm import paper_arm
    from twin.sim.export import units as of

    unit = of(paper_arm())
    return {k: unit[k][0] for k in ("enc_elbow", "tach_shoulder", "dac_shoulder")}


# ---- the header against twin.sil.protocol ----

CODEC = r"""
#include <stdio.h>
#include <stdlib.h>
#include "twin_sil.h"

static void hex(const uint8_t *b, long n) {
    long i;
    for (i = 0; i < n; i++) printf("%02x", b[i]);
    printf("\n");
}

static size_t unhex(const char *s, uint8_t *b) {
    size_t n = 0;
    unsigned v;
    while (s[0] && s[1] && sscanf(s, "%2x", &v) == 1) {
        b[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

int main(int argc, char **argv) {
    static twin_sil_frame f;
    static twin_sil_command c;
    static uint8_t buf[4096];
    unsigned i;
    uint64_t bits;
    int a, rc;
    size_t n;
    f.flags = 3; f.k = 0x0102030405060708ull; f.t = 1.5;
    f.n_enc = 2; f.n_tach = 1; f.n_brake = 1; f.n_dac = 1;
    f.enc[0] = -123; f.enc[1] = 4567; f.tach[0] = -2048; f.brake[0] = 1;
    hex(buf, twin_sil_pack_frame(&f, buf, sizeof buf));
    c.k = 5; c.n_dac = 1; c.n_brake = 1; c.dac[0] = -3; c.brake[0] = 1;
    hex(buf, twin_sil_pack_command(&c, buf, sizeof buf));
    hex(buf, twin_sil_pack_hello(buf, sizeof buf));
    printf("%ld\n", twin_sil_pack_frame(&f, buf, 38));
    for (a = 1; a < argc; a++) { /* "f" or "c", then a datagram in hex */
        n = unhex(argv[a] + 1, buf);
        if (argv[a][0] == 'f') {
            rc = twin_sil_unpack_frame(buf, n, &f);
            if (rc) { printf("%s\n", twin_sil_reason(rc)); continue; }
            memcpy(&bits, &f.t, sizeof bits);
            printf("%llu %016llx %u", (unsigned long long)f.k, (unsigned long long)bits, f.flags);
            for (i = 0; i < f.n_enc; i++) printf(" e%ld", (long)f.enc[i]);
            for (i = 0; i < f.n_tach; i++) printf(" t%d", f.tach[i]);
            for (i = 0; i < f.n_brake; i++) printf(" b%u", f.brake[i]);
            printf(" d%u\n", f.n_dac);
        } else {
            rc = twin_sil_unpack_command(buf, n, &c);
            if (rc) { printf("%s\n", twin_sil_reason(rc)); continue; }
            printf("%llu", (unsigned long long)c.k);
            for (i = 0; i < c.n_dac; i++) printf(" d%d", c.dac[i]);
            for (i = 0; i < c.n_brake; i++) printf(" b%u", c.brake[i]);
            printf("\n");
        }
    }
    return 0;
}
"""


def frame_text(f: p.SensorFrame) -> str:
    (bits,) = struct.unpack("<Q", struct.pack("<d", f.t))
    parts = [str(f.k), f"{bits:016x}", str(f.flags)]
    parts += [f"e{x}" for x in f.enc] + [f"t{x}" for x in f.tach] + [f"b{x}" for x in f.brake]
    return " ".join([*parts, f"d{f.n_dac}"])


def command_text(c: p.Command) -> str:
    return " ".join([str(c.k), *(f"d{x}" for x in c.dac), *(f"b{x}" for x in c.brake)])


def test_header_is_the_python_contract(tmp_path):
    source = tmp_path / "codec.c"
    source.write_text(CODEC)
    flags = ["-O2", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
    build = subprocess.run(
        ["cc", *flags, f"-I{EXAMPLE}", "-o", str(tmp_path / "codec"), str(source)],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    frames = [
        p.SensorFrame(0, 0.0, 0, (0, 0), (0,), (0,), 1),
        p.SensorFrame(2**64 - 2, -0.1, p.FLAG_LAST, (-(2**31), 2**31 - 1), (-32768,), (1,), 1),
        p.SensorFrame(7, 7 / 2900, p.FLAG_MISSED, (1, -2, 3), (5, -6), (0, 1), 2),
        p.SensorFrame(9, 1.0, 0, (), (), (), 0),
    ]
    commands = [
        p.Command(0, (0,)),
        p.Command(3, (-32768, 32767), (1, 0)),
        p.Command(p.HELLO_K, (), ()),
    ]
    good = p.pack_frame(frames[0])
    bad_frames = [good[:27], good[:-1], b"TWC1" + good[4:], good[:4] + b"\x02\x00" + good[6:]]
    bad_frames.append(good + b"\x00")
    cmd = p.pack_command(commands[1])
    bad_commands = [cmd[:19], cmd[:-1], b"TWS1" + cmd[4:], cmd[:4] + b"\x00\x00" + cmd[6:]]
    bad_commands.append(cmd + b"\x00")
    args = [f"f{p.pack_frame(f).hex()}" for f in frames]
    args += [f"f{d.hex()}" for d in bad_frames]
    args += [f"c{p.pack_command(c).hex()}" for c in commands]
    args += [f"c{d.hex()}" for d in bad_commands]
    out = subprocess.run([tmp_path / "codec", *args], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    # what C packs is what Python packs
    want = p.SensorFrame(0x0102030405060708, 1.5, 3, (-123, 4567), (-2048,), (1,), 1)
    assert bytes.fromhex(lines[0]) == p.pack_frame(want)
    assert bytes.fromhex(lines[1]) == p.pack_command(p.Command(5, (-3,), (1,)))
    assert bytes.fromhex(lines[2]) == p.pack_hello()
    assert lines[3] == "-6"  # a 38-byte buffer is too small for the paper's 39-byte frame
    # what Python packs, C reads; what Python refuses, C refuses for the same reason
    expect = [frame_text(f) for f in frames]
    for data in bad_frames:
        with pytest.raises(p.FrameError) as err:
            p.unpack_frame(data)
        expect.append(err.value.reason)
    expect += [command_text(c) for c in commands]
    for data in bad_commands:
        with pytest.raises(p.CommandError) as err:
            p.unpack_command(data)
        expect.append(err.value.reason)
    assert lines[4:] == expect


# ---- smc_client ----


def test_constants_are_the_python_sources(client):
    """Every number the C client derives at start-up, to the bit."""
    from twin.controllers.passive import SlidingMode
    from twin.plant.arm import paper_arm
    from twin.plant.config import PlantConfig
    from twin.plant.nominal import NOMINAL
    from twin.rig.computer import butterworth2
    from twin.scenarios.registry import tracking_reference

    out = subprocess.run([client, "--constants"], capture_output=True, text=True, check=True)
    got = {k: float.fromhex(v) for k, v in (line.split() for line in out.stdout.splitlines())}
    law, config, arm = SlidingMode(), PlantConfig(), paper_arm()
    b0, _, _, a1, a2 = butterworth2(config.velocity_filter_hz, config.sample_rate_hz)
    ref = tracking_reference(arm, arm.passive_index[0])
    unit = units()
    want = {
        "enc_res": unit["enc_elbow"],
        "tach_res": unit["tach_shoulder"],
        "torque_per_code": unit["dac_shoulder"],
        "a": NOMINAL.coupling,
        "h22": NOMINAL.h22,
        "h11c": NOMINAL.h11_const,
        "b_floor": law.b_floor,
        "kf": float(law._kf),
        "kn": float(law._kn),
        "k0": float(law._k0),
        "inv_phi": float(law._inv_phi),
        "b0": b0,
        "a1": a1,
        "a2": a2,
        "b0_rate": b0 * config.sample_rate_hz,
        "ref_a": ref.a,
        "ref_w": ref.w,
        "rate_gain": ref._rate_gain,
        "acc_gain": ref._acc_gain,
    }
    assert got == want


def sensor_frames(result) -> tuple[list[bytes], np.ndarray]:
    """The run's sensor frames as the rig's hardware produced them, and its D/A codes.

    Encoders: floor(theta / res) of the true angles (the twin's encoder; the start pose is
    0, so these are also the rig log's counts from the start angle); tachometer codes:
    rint(zd_meas / res); the expected codes: rint(u_cmd / torque_per_code) (int16).
    """
    log, unit = result.log, units()
    n, res, tach_res = log.length, unit["enc_elbow"], unit["tach_shoulder"]
    a = {k: np.asarray(log.arrays[k][:n]) for k in ("t", "z", "q", "z_meas", "q_meas")}
    a |= {k: np.asarray(log.arrays[k][:n]) for k in ("zd_meas", "u_cmd", "brake")}
    assert a["z"][0] == a["q"][0] == 0.0
    enc = np.floor(np.stack([a["z"], a["q"]]) / res)
    # the counts are the ones the twin's encoders read, the codes its A/D's
    assert np.array_equal(enc * res, np.stack([a["z_meas"], a["q_meas"]]))
    tach = np.rint(a["zd_meas"] / tach_res)
    assert np.array_equal(tach * tach_res, a["zd_meas"])
    assert np.array_equal(a["t"], np.arange(n) / 2900.0)
    frames = []
    for k in range(n):
        flags = p.FLAG_LAST if k == n - 1 else 0
        e, b = (int(enc[0, k]), int(enc[1, k])), (int(a["brake"][k]),)
        frame = p.SensorFrame(k, float(a["t"][k]), flags, e, (int(tach[k]),), b, n_dac=1)
        frames.append(p.pack_frame(frame))
    codes = np.clip(np.rint(a["u_cmd"] / unit["dac_shoulder"]), -32768, 32767).astype(np.int64)
    return frames, codes


def drive(client: Path, frames: list[bytes]) -> tuple[list[int], int]:
    """Runs smc_client against a tiny UDP loop on 127.0.0.1: its codes and exit status."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        proc = subprocess.Popen(
            [client, "127.0.0.1", str(sock.getsockname()[1])],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        try:
            hello, peer = sock.recvfrom(64)
            assert p.is_hello(hello)
            for junk in (b"", b"junk", b"TWC1" + frames[0][4:], frames[0][:30]):
                sock.sendto(junk, peer)  # ignored by the client, as by the twin
            codes = []
            for k, frame in enumerate(frames):
                sock.sendto(frame, peer)
                command = p.parse_command(sock.recv(64), k, 1, 1)
                assert isinstance(command, p.Command), (k, command)
                assert command.brake == ()  # no brake command: tracking commands none
                codes.append(command.dac[0])
            out, err = proc.communicate(timeout=5.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert out == b"", out  # nothing per sample
    assert err == b"", err
    return codes, proc.returncode


def test_smc_client_commands_the_in_process_codes(client, tracking):
    frames, expect = sensor_frames(tracking.result)
    assert len(frames) == round(SECONDS * 2900) == 11600
    codes, status = drive(client, frames)
    assert status == 0  # exits 0 after answering the last frame
    got = np.array(codes)
    diff = np.abs(got - expect)
    same = int((diff == 0).sum())
    report = f"{same} of {len(expect)} codes equal, max difference {int(diff.max())}"
    print(report)
    assert same == len(expect), report


def test_smc_client_exits_1_on_a_silent_twin(client):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        done = subprocess.run(
            [client, "127.0.0.1", str(sock.getsockname()[1])], capture_output=True, timeout=10
        )
        assert p.is_hello(sock.recv(64))
    assert done.returncode == 1
    assert done.stderr.decode().splitlines() == ["smc_client: no frame for 1.0 s after the hello"]


def test_smc_client_repeats_its_answer_to_a_repeated_frame(client):
    frame = [p.SensorFrame(k, k / 2900, 0, (0, 0), (0,), (0,), 1) for k in range(3)]
    last = p.SensorFrame(3, 3 / 2900, p.FLAG_LAST, (0, 0), (0,), (0,), 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        proc = subprocess.Popen([client, "127.0.0.1", str(sock.getsockname()[1])])
        try:
            _, peer = sock.recvfrom(64)
            answers = []
            for f in (frame[0], frame[1], frame[1], frame[0], frame[2], last):
                sock.sendto(p.pack_frame(f), peer)
                if f is not frame[0] or not answers:  # an older frame gets no answer
                    answers.append(sock.recv(64))
            assert proc.wait(timeout=5.0) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert [p.unpack_command(a).k for a in answers] == [0, 1, 1, 2, 3]
    assert answers[1] == answers[2]


def test_smc_client_refuses_another_arm(client):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        proc = subprocess.Popen(
            [client, "127.0.0.1", str(sock.getsockname()[1])], stderr=subprocess.PIPE
        )
        try:
            _, peer = sock.recvfrom(64)
            three = p.SensorFrame(0, 0.0, 0, (0, 0, 0), (0, 0), (0,), 2)
            sock.sendto(p.pack_frame(three), peer)
            _, err = proc.communicate(timeout=5.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 1
    assert err.decode().splitlines() == [
        "smc_client: frame 0 has 3 encoders, 2 tachometers, 2 D/As; the paper's arm has 2, 1, 1"
    ]


def test_smc_client_ends_without_answer_on_an_early_last_frame(client):
    """A last frame with n_dac = 0 (the run ended early) wants no command: exit 0, silent.

    A last frame with the arm's n_dac is answered, then the client exits 0 (the tests
    above); this one is not, even when it repeats the sample last answered.
    """
    frame = p.SensorFrame(0, 0.0, 0, (0, 0), (0,), (0,), 1)
    for k in (0, 1):  # the failure at the sample answered, or at the next one
        early = p.SensorFrame(k, k / 2900, p.FLAG_LAST, (0, 0), (0,), (0,), 0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            sock.settimeout(5.0)
            proc = subprocess.Popen(
                [client, "127.0.0.1", str(sock.getsockname()[1])],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
            try:
                _, peer = sock.recvfrom(64)
                sock.sendto(p.pack_frame(frame), peer)
                assert p.unpack_command(sock.recv(64)).k == 0
                sock.sendto(p.pack_frame(early), peer)
                out, err = proc.communicate(timeout=5.0)
                sock.settimeout(0.2)
                with pytest.raises(TimeoutError):
                    sock.recv(64)  # no answer to the early last frame
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
        assert proc.returncode == 0, k
        assert out == err == b"", (out, err)


# ---- closed loop against `twin serve` ----


def serve_with(client: Path, tmp_path: Path, *extra: str) -> tuple[dict, Path, str]:
    """``twin serve tracking --duration 4`` with smc_client: its JSON, npz and stderr.

    The server runs in its own process group; whatever is left of it at the end (a failed
    assertion, a timeout) is killed by its group id, the client by its pid.
    """
    out_json, out_npz = tmp_path / "serve.json", tmp_path / "serve.npz"
    command = [sys.executable, "-m", "twin", "serve", "tracking", "--duration", str(SECONDS)]
    command += ["--json", str(out_json), "--npz", str(out_npz), *extra]
    server = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    smc = None
    try:
        with selectors.DefaultSelector() as sel:
            sel.register(server.stdout, selectors.EVENT_READ)
            ready = sel.select(timeout=120.0)  # the twin's imports on a loaded machine
        assert ready, "twin serve printed no first line within 120 s"
        first = server.stdout.readline()
        host, port = re.fullmatch(r"listening on (127\.0\.0\.1):(\d+)\n", first).groups()
        smc = subprocess.Popen(
            [client, host, port], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        smc_out, smc_err = smc.communicate(timeout=120.0)
        rest, serve_err = server.communicate(timeout=120.0)
    finally:
        if smc is not None and smc.poll() is None:
            os.kill(smc.pid, signal.SIGKILL)
            smc.wait()
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
    assert smc.returncode == 0, smc_err
    assert smc_out == smc_err == "", (smc_out, smc_err)
    assert server.returncode == 0, serve_err
    assert "remote" in rest  # the metrics table, as `twin run` prints it
    return json.loads(out_json.read_text()), out_npz, serve_err


def test_smc_client_tracks_against_twin_serve(client, tracking, tmp_path):
    """Closed loop: ``twin serve tracking`` (lockstep, 4 s) with the C smc_client.

    Measured (x86_64, GCC, 2 cores): bit-identical to the in-process ``smc``: the RMS error
    is the same double (0.6148 deg), and every channel the serve's npz shares with
    ``twin run --npz`` (``remote/q`` = ``smc/q``, the D/A's ``u_applied``, the sensors, the
    brake, ...) is equal bit for bit, except ``u_cmd``: over the wire the command is a D/A
    code, so the serve logs code x torque per code where the in-process law logs its
    unrounded torque.  No sample missed, no datagram rejected.
    """
    report, npz, err = serve_with(client, tmp_path)
    want = tracking.metrics["rms_error_deg"]
    got = report["results"]["remote"]["rms_error_deg"]
    assert got == pytest.approx(want, rel=0.01)  # the bound
    sil = report["sil"]
    assert sil["mode"] == "lockstep"
    assert sil["samples"] == round(SECONDS * 2900) and sil["misses"] == 0
    assert sum(sil["rejected"].values()) == 0, sil["rejected"]
    assert "lockstep: 11600 samples, 0 missed, 0 rejected" in err
    # bit for bit: the C client reproduces the in-process codes (see above)
    assert got == want
    local = {k: np.asarray(v) for k, v in tracking.result.log.as_dict().items()}
    with np.load(npz) as served:
        assert bits(served["remote/q"]) == bits(local["q"])
        shared = sorted(k for k in local if f"remote/{k}" in served.files and k != "u_cmd")
        assert {"q", "z", "qd", "zd", "u_applied", "q_meas", "zd_meas"} <= set(shared)
        differ = [k for k in shared if bits(served[f"remote/{k}"]) != bits(local[k])]
    assert differ == [], differ


def bits(a: np.ndarray) -> tuple:
    """An array's dtype, shape and bytes: equal only when bit for bit (NaN, -0 too)."""
    return a.dtype.str, a.shape, a.tobytes()
