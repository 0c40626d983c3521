"""``twin serve`` and ``twin sil-client`` (issue 20): the twin as the rig of a remote controller.

Everything runs as a user runs it: the commands in subprocesses (each in its own process
group, stopped by its pid), real UDP sockets on 127.0.0.1, real output files.

* Lockstep with ``twin sil-client --controller smc`` gives the log of ``twin run`` with
  ``smc`` bit for bit: every channel of the serve's log but ``u_cmd`` (the wire carries D/A
  codes: the serve logs code x torque per code), and the client's own log holds the
  controller's ``u_cmd`` and telemetry, bit for bit (the paper's arm and planar-3r).
* Malformed datagrams, a second client, a silent and a killed controller: one line, no
  traceback, the results written; rejections counted per reason.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from twin.sil import protocol as p

TIMEOUT_S = 120  # a subprocess's limit: far above the runs' few seconds on a loaded machine


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "twin", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: stopped by its pid below
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(TIMEOUT_S)


class Serve:
    """A ``twin serve`` subprocess: its port (from its first line), its exit and output."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.proc = _start(["serve", *args], cwd)
        line = self.proc.stdout.readline()
        assert line.startswith("listening on 127.0.0.1:"), line + self.proc.stderr.read()
        self.port = int(line.rsplit(":", 1)[1])
        self.address = ("127.0.0.1", self.port)

    def finish(self) -> tuple[int, str, str]:
        try:
            out, err = self.proc.communicate(timeout=TIMEOUT_S)
        finally:
            _stop(self.proc)
        return self.proc.returncode, out, err


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    return a.tobytes() == b.tobytes()


def _lockstep_against_run(tmp_path: Path, scenario: str, arm: str, seconds: float) -> None:
    """Serve + client with smc against ``twin run`` with smc: every channel, bit for bit."""
    common = [scenario, "--arm", arm, "--duration", str(seconds)]
    done = subprocess.run([sys.executable, "-m", "twin", "run", *common, "--controller", "smc",
                           "--npz", "run.npz"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=TIMEOUT_S)  # fmt: skip
    assert done.returncode == 0, done.stderr
    serve = Serve([*common, "--npz", "serve.npz", "--json", "serve.json"], tmp_path)
    client = _start(["sil-client", f"127.0.0.1:{serve.port}", "--controller", "smc",
                     "--scenario", scenario, "--arm", arm, "--duration", str(seconds),
                     "--npz", "client.npz"], tmp_path)  # fmt: skip
    try:
        _, client_err = client.communicate(timeout=TIMEOUT_S)
    finally:
        _stop(client)
    code, _, err = serve.finish()
    assert client.returncode == 0, client_err
    assert code == 0, err
    run, served, computer = (_npz(tmp_path / f) for f in ("run.npz", "serve.npz", "client.npz"))
    channels = [k.split("/", 1)[1] for k in run if k.startswith("smc/")]
    telemetry = [c for c in channels if f"smc/{c}" in computer and f"remote/{c}" not in served]
    assert telemetry, "smc declares telemetry: the client's log holds it"
    checked = 0
    for c in channels:
        ours = run[f"smc/{c}"]
        if c.startswith("u_cmd"):  # the wire's D/A code times the torque per code
            assert _same_bits(ours, computer[f"smc/{c}"]), c
            continue
        if c in telemetry:
            assert _same_bits(ours, computer[f"smc/{c}"]), c
            continue
        assert _same_bits(ours, served[f"remote/{c}"]), c
        if f"smc/{c}" in computer:  # the computer's readings and references
            assert _same_bits(ours, computer[f"smc/{c}"]), c
        checked += 1
    assert checked >= 20  # the true state, readings, references, torques, brake, flags
    sil = json.loads((tmp_path / "serve.json").read_text())["sil"]
    n = round(seconds * 2900)
    assert (sil["samples"], sil["misses"], sum(sil["rejected"].values())) == (n, 0, 0)


def test_lockstep_smc_is_twin_run_bit_for_bit_on_the_paper_arm(tmp_path):
    _lockstep_against_run(tmp_path, "tracking", "paper", 2.0)


def test_lockstep_smc_is_twin_run_bit_for_bit_on_planar_3r(tmp_path):
    _lockstep_against_run(tmp_path, "tracking", "planar-3r", 1.0)


def test_serve_u_cmd_is_the_code_the_controller_sent(tmp_path):
    """The serve logs the wire's code x torque per code; the D/A converts it to that code."""
    from twin.plant.arm import paper_arm
    from twin.sim.export import units

    serve = Serve(["tracking", "--duration", "0.5", "--npz", "s.npz"], tmp_path)
    client = _start(["sil-client", f"127.0.0.1:{serve.port}", "--controller", "smc",
                     "--duration", "0.5", "--npz", "c.npz"], tmp_path)  # fmt: skip
    client.communicate(timeout=TIMEOUT_S)
    assert serve.finish()[0] == 0
    lsb = units(paper_arm())["dac_shoulder"][0]  # the rig log format's N m per code
    u = _npz(tmp_path / "c.npz")["smc/u_cmd"]
    assert _same_bits(_npz(tmp_path / "s.npz")["remote/u_cmd"], np.rint(u / lsb) * lsb + 0.0)


class Fake:
    """A controller written against the protocol by hand (zero torque, no brake)."""

    def __init__(self, address: tuple[str, int]) -> None:
        self.address = address
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)

    def hello(self) -> p.SensorFrame:
        self.sock.sendto(p.pack_hello(), self.address)
        return self.frame()

    def frame(self) -> p.SensorFrame:
        return p.unpack_frame(self.sock.recvfrom(2048)[0])

    def answer(self, frame: p.SensorFrame) -> None:
        self.sock.sendto(p.pack_command(p.Command(frame.k, (0,) * frame.n_dac)), self.address)

    def until_last(self, frame: p.SensorFrame) -> int:
        """Answers every frame through the last one; the frames seen."""
        seen = 1
        while True:
            self.answer(frame)
            if frame.flags & p.FLAG_LAST:
                return seen
            frame = self.frame()
            seen += 1

    def close(self) -> None:
        self.sock.close()


def test_malformed_datagrams_and_a_second_client_are_counted_and_ignored(tmp_path):
    serve = Serve(["tracking", "--duration", "0.05", "--json", "s.json", "--log", "s.csv"],
                  tmp_path)  # fmt: skip
    fake, other = Fake(serve.address), Fake(serve.address)
    try:
        frame = fake.hello()
        assert (frame.k, frame.flags, len(frame.enc), len(frame.tach), frame.n_dac) == (
            0, 0, 2, 1, 1)  # fmt: skip
        good = p.pack_command(p.Command(0, (0,)))
        for junk in (
            good[:10],  # short
            b"XXXX" + good[4:],  # magic
            good[:4] + (9).to_bytes(2, "little") + good[6:],  # version
            p.pack_command(p.Command(0, (0, 0))),  # counts: two codes for one motor
            p.pack_command(p.Command(7, (0,))),  # k: not the sample awaited
        ):
            fake.sock.sendto(junk, serve.address)
        other.sock.sendto(p.pack_hello(), serve.address)  # a second client: its address
        other.sock.sendto(good, serve.address)
        time.sleep(0.2)  # all of them wait in the serve's socket before the good one
        seen = fake.until_last(frame)
        other.sock.settimeout(0.3)
        with pytest.raises(TimeoutError):  # the second client is never answered
            other.frame()
    finally:
        fake.close()
        other.close()
    code, _, err = serve.finish()
    assert code == 0, err
    assert "Traceback" not in err
    sil = json.loads((tmp_path / "s.json").read_text())["sil"]
    assert seen == sil["samples"] == 145
    from twin.rig.logs import read_log

    rig = read_log(tmp_path / "s.csv")  # --log: the run as a rig log, as export-log writes it
    assert len(rig.t) == 145 and rig.metadata["controller"] == "sil"
    assert sil["rejected"] == {"short": 1, "magic": 1, "version": 1, "counts": 1, "k": 1,
                               "late": 0, "address": 2}  # fmt: skip


def test_a_silent_controller_ends_the_run_in_one_line_with_its_results(tmp_path):
    serve = Serve(["tracking", "--duration", "2", "--timeout", "0.2", "--json", "s.json",
                   "--npz", "s.npz"], tmp_path)  # fmt: skip
    fake = Fake(serve.address)
    try:
        frame = fake.hello()
        for _ in range(100):  # samples 0 ... 99 answered, then silence
            fake.answer(frame)
            frame = fake.frame()
    finally:
        fake.close()
    code, _, err = serve.finish()
    assert code == 1
    lines = err.strip().splitlines()
    assert lines[-1] == "twin serve: controller silent for 0.2 s at sample 100", err
    assert "Traceback" not in err
    assert json.loads((tmp_path / "s.json").read_text())["sil"]["samples"] == 101
    assert len(_npz(tmp_path / "s.npz")["remote/q"]) == 100  # the periods stepped


def test_a_killed_client_ends_the_run_and_the_results_are_written(tmp_path):
    serve = Serve(["tracking", "--duration", "30", "--timeout", "0.5", "--npz", "s.npz"],
                  tmp_path)  # fmt: skip
    client = _start(["sil-client", f"127.0.0.1:{serve.port}", "--controller", "smc",
                     "--duration", "30"], tmp_path)  # fmt: skip
    try:
        time.sleep(2.0)
        assert client.poll() is None
        os.killpg(client.pid, signal.SIGKILL)
    finally:
        _stop(client)
    code, _, err = serve.finish()
    assert code == 1
    assert err.strip().splitlines()[-1].startswith("twin serve: controller silent for 0.5 s at")
    assert len(_npz(tmp_path / "s.npz")["remote/q"]) > 100


def test_no_hello_is_one_line(tmp_path):
    serve = Serve(["tracking", "--duration", "1", "--connect-timeout", "0.3"], tmp_path)
    code, _, err = serve.finish()
    assert (code, err) == (1, "twin serve: no controller said hello within 0.3 s\n")


def test_realtime_reports_pacing_latency_and_misses(tmp_path):
    """Real time on whatever load the test machine has: the figures exist and agree."""
    serve = Serve(["tracking", "--duration", "0.5", "--mode", "realtime", "--json", "s.json",
                   "--npz", "s.npz"], tmp_path)  # fmt: skip
    client = _start(["sil-client", f"127.0.0.1:{serve.port}", "--controller", "smc",
                     "--duration", "0.5"], tmp_path)  # fmt: skip
    try:
        client.communicate(timeout=TIMEOUT_S)
    finally:
        _stop(client)
    code, _, err = serve.finish()
    assert code == 0, err
    sil = json.loads((tmp_path / "s.json").read_text())["sil"]
    log = _npz(tmp_path / "s.npz")
    assert sil["mode"] == "realtime" and sil["samples"] == 1450
    held = sil["misses"] + sil["late_frames"]  # the controller's, the twin's own
    assert held == int(log["remote/sil_missed"].sum())
    hist = sil["histogram"]
    assert sum(hist["pacing"]["counts"]) + hist["pacing"]["overflow"] == 1450
    got = 1450 - held
    assert sum(hist["latency"]["counts"]) + hist["latency"]["overflow"] == got
    assert 0 < sil["latency_us"]["p50"] <= sil["latency_us"]["p99"] <= sil["latency_us"]["max"]
    assert "realtime: 1450 samples" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["tracking", "--set", "ctrl.lam=3"],
         "twin serve: error: --set ctrl.lam: controller keywords belong to the client"),
        (["payload"], "twin serve: error: payload runs a nominal twin beside each run"),
        (["tracking", "--set", "elbow_rate_noise_std=0.01"],
         "twin serve: error: the plant cannot run over the wire: elbow_rate_noise_std acts"),
    ],
)  # fmt: skip
def test_serve_refuses_what_the_wire_cannot_carry(tmp_path, args, message):
    done = subprocess.run([sys.executable, "-m", "twin", "serve", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.startswith(message), done.stderr
    assert done.stdout == ""


def test_client_without_a_serve_is_one_line(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, never answers
        done = subprocess.run([sys.executable, "-m", "twin", "sil-client", f"127.0.0.1:{port}",
                               "--controller", "smc", "--timeout", "0.3"], cwd=tmp_path,
                              capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
    expected = (
        "twin sil-client: server silent for 0.3 s at sample 0 (is a twin serve listening there?)\n"
    )
    assert (done.returncode, done.stderr) == (1, expected)


def test_client_of_an_unknown_host_is_bad_usage(tmp_path):
    done = subprocess.run([sys.executable, "-m", "twin", "sil-client", "no-such-host.invalid:80",
                           "--controller", "smc"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=TIMEOUT_S)  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.startswith("twin sil-client: error: no-such-host.invalid:80: "), done.stderr
    assert len(done.stderr.splitlines()) == 1


def test_client_of_another_arm_is_one_line(tmp_path):
    serve = Serve(["tracking", "--arm", "planar-3r", "--duration", "0.1", "--timeout", "0.3"],
                  tmp_path)  # fmt: skip
    done = subprocess.run([sys.executable, "-m", "twin", "sil-client", f"127.0.0.1:{serve.port}",
                           "--controller", "smc"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=TIMEOUT_S)  # fmt: skip
    serve.finish()
    assert done.returncode == 1
    assert done.stderr.startswith("twin sil-client: the server's arm has 3 joints"), done.stderr


@pytest.mark.skipif(shutil.which("unshare") is None or shutil.which("ip") is None,
                    reason="no unshare/ip: no network namespace to listen outward in")  # fmt: skip
def test_an_outward_address_only_when_given_with_one_warning(tmp_path):
    """Inside a network namespace of its own (loopback only), so nothing outside can reach it."""
    script = (f"ip link set lo up && exec {sys.executable} -m twin serve tracking "
              "--listen 0.0.0.0:0 --connect-timeout 0.2")  # fmt: skip
    done = subprocess.run(["unshare", "-n", "sh", "-c", script], cwd=tmp_path,
                          capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
    if done.returncode != 1 and "unshare" in done.stderr:
        pytest.skip(f"no network namespace here: {done.stderr.strip()}")
    assert done.stdout.startswith("listening on 0.0.0.0:"), done.stdout + done.stderr
    assert done.stderr.splitlines() == [
        "twin serve: warning: 0.0.0.0 is reachable from other machines",
        "twin serve: no controller said hello within 0.2 s",
    ]


def test_a_controller_that_sends_no_brake_bits_leaves_the_schedule_to_the_twin(tmp_path):
    """brake-catch's schedule engages the brake at 0.1 s; a hand-written controller sends
    zero torque and n_brake = 0 (no brake command) every sample: the served run is
    ``twin run brake-catch --controller none`` bit for bit, its brake engaged as there."""
    done = subprocess.run([sys.executable, "-m", "twin", "run", "brake-catch", "--controller",
                           "none", "--npz", "run.npz"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=TIMEOUT_S)  # fmt: skip
    assert done.returncode == 0, done.stderr
    serve = Serve(["brake-catch", "--npz", "serve.npz"], tmp_path)
    fake = Fake(serve.address)
    try:
        fake.until_last(fake.hello())
    finally:
        fake.close()
    code, _, err = serve.finish()
    assert code == 0, err
    run, served = _npz(tmp_path / "run.npz"), _npz(tmp_path / "serve.npz")
    assert run["none/brake"].sum() > 0  # the schedule engages it in-process
    for c in ("brake", "brake_torque", "q", "qd", "z", "zd"):
        assert _same_bits(run[f"none/{c}"], served[f"remote/{c}"]), c
