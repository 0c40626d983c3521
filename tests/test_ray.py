"""``twin sweep --engine ray``: rows equal the local engine's, on an embedded Ray, on a real
``ray start --head`` cluster, and after a worker is killed mid-chunk.

Every Ray run is real and happens inside a network namespace made by the test
(``unshare -n``, then ``ip link set lo up``): Ray replaces a 127.0.0.1 node address with the
machine's outward address and listens on every interface, but inside the namespace only
loopback exists, so the node address is 127.0.0.1 and nothing is reachable from outside.
The head is stopped by its process group id (TERM, then KILL) - never ``ray stop``, which
ends every Ray process on the machine.
"""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="Ray is not installed (pip install -e '.[ray]'; the [test] extra includes it)",
)

# A small sweep: 3 chunks of 1 variant, 2 controllers (smc, ctc), 0.3 s each.
SWEEP = ["sweep", "tracking", "--grid", "payload_mass=0,0.5,1", "--duration", "0.3"]
SWEEP += ["--chunk", "1"]
OUTPUTS = ("variants.jsonl", "variants.csv", "summary.json", "summary.csv")


def twin(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m twin ARGV`` in this network namespace."""
    return subprocess.run(
        [sys.executable, "-m", "twin", *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def in_netns(script: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Runs the Python ``script`` in a new network namespace with only loopback up."""
    code = "ip link set lo up && exec " + " ".join([sys.executable, "-c", '"$TWIN_NETNS_BODY"'])
    full = {**(env or os.environ), "TWIN_NETNS_BODY": textwrap.dedent(script)}
    return subprocess.run(
        ["unshare", "-n", "sh", "-c", code],
        capture_output=True,
        text=True,
        env=full,
        timeout=600,
    )


def twin_in_netns(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m twin ARGV`` inside a fresh network namespace."""
    body = f"import sys; from twin.cli.main import main; sys.exit(main({list(argv)!r}))"
    return in_netns(body, env)


@pytest.fixture(scope="module")
def local(tmp_path_factory) -> Path:
    """The reference: the same sweep on the local engine."""
    out = tmp_path_factory.mktemp("local")
    proc = twin(*SWEEP, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def assert_same_rows(out: Path, local: Path) -> None:
    """Byte-for-byte equal rows and summaries (no tolerance: the engines must agree)."""
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (local / name).read_bytes(), name
    rows = [json.loads(line) for line in (out / "variants.jsonl").read_text().splitlines()]
    assert [(r["variant"], r["controller"]) for r in rows] == [
        (v, c) for v in range(3) for c in ("smc", "ctc")
    ]


def test_embedded_ray_rows_equal_local(tmp_path, local):
    out = tmp_path / "ray"
    t0 = time.perf_counter()
    proc = twin_in_netns(*SWEEP, "--out", str(out), "--engine", "ray")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert_same_rows(out, local)
    print(f"embedded Ray sweep: {time.perf_counter() - t0:.1f} s")


def test_killed_worker_chunk_is_retried_without_missing_or_duplicate_rows(tmp_path, local):
    out, marker = tmp_path / "ray", tmp_path / "killed"
    env = {**os.environ, "TWIN_RAY_TEST_KILL": f"1:{marker}"}  # chunk 1's first attempt dies
    proc = twin_in_netns(*SWEEP, "--out", str(out), "--engine", "ray", env=env)
    assert proc.returncode == 0, proc.stderr
    # The marker is made just before the SIGKILL, and only when it was missing: its presence
    # proves an attempt died half-way; the complete rows prove the retry ran chunk 1.
    assert marker.exists(), "the first attempt of chunk 1 did not kill its worker"
    assert_same_rows(out, local)


def test_chunk_error_is_not_retried(tmp_path):
    """A ValueError raised inside a chunk (a user's controller refusing its gains) is the
    sweep's error: exit 2, one line, and the chunk ran exactly once (no retry)."""
    calls = tmp_path / "calls.txt"
    law = tmp_path / "refuses.py"  # a file.py:Class SPEC: the same path on every node
    law.write_text(
        "import os\n"
        "from twin.controllers.passive import SlidingMode\n"
        "class Refuses(SlidingMode):\n"
        "    def __call__(self, obs):  # only a run calls it (the driver's checks only build)\n"
        f"        with open({str(calls)!r}, 'a') as fh:\n"
        "            fh.write(f'{os.getpid()}\\n')\n"
        "        raise ValueError('gains refused')\n"
    )
    argv = ["sweep", "tracking", "--controller", f"{law}:Refuses", "--grid", "payload_mass=0"]
    argv += ["--duration", "0.3", "--out", str(tmp_path / "o"), "--engine", "ray"]
    proc = twin_in_netns(*argv)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("twin sweep:")]
    assert len(errors) == 1 and "gains refused" in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr
    pids = calls.read_text().split()
    assert len(pids) == 1, pids  # built once, on a Ray worker, never retried


CLUSTER = """
import os, signal, socket, subprocess, sys, time

env = {**os.environ, "RAY_AUTH_TOKEN_PATH": os.environ["TOKEN"]}
head = subprocess.Popen(
    [os.environ["RAY_CLI"], "start", "--head", "--block", "--port", "6380",
     "--node-ip-address", "127.0.0.1", "--num-cpus", "2", "--include-dashboard", "false",
     "--temp-dir", os.environ["RAYTMP"],
     "--disable-usage-stats"],
    env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
)
try:
    for _ in range(120):  # the GCS port opens within a few seconds
        try:
            socket.create_connection(("127.0.0.1", 6380), timeout=1).close()
            break
        except OSError:
            time.sleep(0.5)
    sweep = subprocess.run(
        [sys.executable, "-m", "twin", *os.environ["SWEEP"].split("|")],
        env=env, capture_output=True, text=True, timeout=300,
    )
    sys.stderr.write(sweep.stderr)
    sys.stdout.write(f"sweep exit {sweep.returncode}\\n")
finally:
    pgid = head.pid  # start_new_session: the head leads its own process group
    os.killpg(pgid, signal.SIGTERM)
    try:
        head.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(pgid, signal.SIGKILL)
        head.wait()
    end = time.monotonic() + 120  # a hang guard: a loaded machine may take its time
    while time.monotonic() < end:  # the raylet, GCS and workers leave with their group
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            print("head group gone")
            break
        time.sleep(0.5)
    else:
        os.killpg(pgid, signal.SIGKILL)
"""


def test_cluster_sweep_with_token_auth_rows_equal_local(tmp_path, local):
    """A real head (``ray start --head --block``) with a token file of its own."""
    beside = Path(sys.executable).with_name("ray")  # the venv's, even when not on PATH
    ray_cli = str(beside) if beside.exists() else shutil.which("ray")
    assert ray_cli, "the ray command comes with ray[default]"
    raytmp = tempfile.mkdtemp(prefix="twr")  # short: Ray's socket paths must fit 107 bytes
    token = tmp_path / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    out = tmp_path / "ray"
    argv = [*SWEEP, "--out", str(out), "--engine", "ray", "--address", "127.0.0.1:6380"]
    env = {**os.environ, "TOKEN": str(token), "RAYTMP": raytmp, "SWEEP": "|".join(argv)}
    env["RAY_CLI"] = ray_cli
    try:
        proc = in_netns(CLUSTER, env)
    finally:
        shutil.rmtree(raytmp, ignore_errors=True)
    assert "sweep exit 0" in proc.stdout, proc.stderr
    assert "head group gone" in proc.stdout, proc.stdout  # stopped by TERM, nothing left
    assert "Traceback" not in proc.stderr
    assert_same_rows(out, local)


def test_unreachable_address_is_one_line_exit_2(tmp_path):
    """Nothing listens on port 1: refused at once (Ray alone would retry for 200 s)."""
    out = tmp_path / "o"
    proc = twin(*SWEEP, "--out", str(out), "--engine", "ray", "--address", "127.0.0.1:1")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == [
        "twin sweep: error: cannot reach a Ray head at 127.0.0.1:1: Connection refused"
    ]
    # the twin's own reachability check said it (Ray alone retries for 200 s and then words
    # its error otherwise): shown by the message, not by a wall-time bound


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--address", "127.0.0.1:6379"], "--address needs --engine ray"),
        (["--engine", "ray", "--address", "nohost"], "--address must be HOST:PORT"),
        (["--engine", "ray", "--address", "h:99999"], "--address must be HOST:PORT"),
        (["--engine", "dask"], "invalid choice: 'dask'"),
    ],
)
def test_bad_engine_options_exit_2(tmp_path, extra, needle):
    proc = twin(*SWEEP, "--out", str(tmp_path / "o"), *extra)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
