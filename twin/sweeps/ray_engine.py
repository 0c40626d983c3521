"""Sweep chunks as Ray tasks (``twin sweep --engine ray [--address HOST:PORT]``).

Each chunk ``(start, stop)`` becomes one Ray task that calls
``twin.sweeps.run.run_chunk(spec, start, stop)`` - the same pure function the local engine
calls, with the same batch (``mujoco.batch`` on 2 threads), so the rows are bit-identical.
The driver (``run_sweep``) still writes every row: this engine only hands rows back, in
chunk order (completions that arrive early are buffered).

* Without an address an embedded Ray is started on this machine (all its CPUs, no
  dashboard, a temporary folder and token file of its own) and shut down by :meth:`close`.
* With an address the existing cluster is joined and never shut down.
* A task reserves ``threads`` CPUs (default 2: the two threads of its batch), so a node with
  N CPUs runs N/2 chunks at once without oversubscribing.  At most ``2 x`` the cluster's
  concurrent tasks are in flight, which bounds the rows held by the driver.
* A worker that dies mid-chunk (killed, out of memory, node lost) has its chunk rerun by Ray
  (``max_retries``); an exception raised by the chunk itself (a bad controller, a
  ``ValueError``) is not retried and reaches the caller as that exception.

Ray is optional (the ``[ray]`` extra: ``pip install 'ray[default]>=2.52,<3'``).  See docs/ray.md.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import shutil
import signal
import socket
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from twin.sweeps.engines import ChunkProgress, Rows

#: Test-only hook: ``START:MARKER`` makes the first attempt of the chunk starting at variant
#: START kill its own worker (SIGKILL) half-way through, leaving the file MARKER behind.
KILL_ENV = "TWIN_RAY_TEST_KILL"
#: Seconds to wait for a TCP connection to the head before giving up on ``--address``.
CONNECT_TIMEOUT = 5.0


class RayEngineError(RuntimeError):
    """Ray is missing, the cluster cannot be reached, or a chunk was lost for good."""


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); ValueError with a one-line reason otherwise."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address must be HOST:PORT (port 1-65535), got {text!r}")
    return host.strip("[]"), int(port)


def _reachable(host: str, port: int) -> None:
    """Raises RayEngineError unless a TCP connection to host:port opens within the timeout.

    Ray itself retries an unreachable head for 200 s, printing a warning every 5 s, and
    then exits the process; this check turns that into one line at once.
    """
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as err:
        reason = err.strerror or str(err) or type(err).__name__
        raise RayEngineError(f"cannot reach a Ray head at {host}:{port}: {reason}") from None


def _run_chunk_task(spec: Any, start: int, stop: int) -> Rows:
    """The body of a chunk's Ray task: ``run_chunk`` (plus the test-only kill hook)."""
    from twin.sweeps.run import run_chunk

    tick = None
    hook = os.environ.get(KILL_ENV, "")
    first, _, marker = hook.partition(":")
    if first.isdigit() and int(first) == start and marker and not os.path.exists(marker):

        def tick(fraction: float) -> None:
            if fraction >= 0.5:  # half the chunk simulated: die without a word
                Path(marker).touch()
                os.kill(os.getpid(), signal.SIGKILL)

    import numpy as np

    with np.errstate(all="ignore"):  # as the command line: no numpy warning in the logs
        return run_chunk(spec, start, stop, tick)


class RayEngine:
    """Chunks as Ray tasks on an embedded Ray or an existing cluster.

    Args:
        address: ``HOST:PORT`` of a running cluster's head (the GCS port of ``ray start
            --head --port``), or None for an embedded Ray stopped at :meth:`close` (or the
            Ray this process already initialised, e.g. with a ``runtime_env``: kept).
        threads: CPUs reserved per task (the batch's threads; 2).
        max_retries: Reruns of a chunk whose worker died.

    Raises:
        RayEngineError: Ray is not installed, or the cluster cannot be reached or joined.
    """

    name = "ray"

    def __init__(self, address: str | None = None, *, threads: int = 2, max_retries: int = 3):
        try:
            import ray
        except ImportError:
            raise RayEngineError(
                "--engine ray needs Ray: pip install 'ray[default]>=2.52,<3' (the [ray] extra)"
            ) from None
        self._ray = ray
        #: Ray already initialised by the caller (e.g. with a runtime_env): used, not closed.
        self._external = ray.is_initialized()
        self._tmp: str | None = None
        self._env: dict[str, str | None] = {}
        try:
            if address is not None:
                self._connect(address)
            elif not self._external:
                self._start()
        except BaseException:
            self.close()
            raise
        alive = [n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n["Alive"]]
        most = int(max(alive, default=0))  # CPUs of the largest node (0: none up yet)
        #: CPUs reserved per task: the batch's threads, or a whole node if nodes are smaller.
        self.cpus = min(threads, most) if most else threads
        self._task = ray.remote(_run_chunk_task).options(
            num_cpus=self.cpus, max_retries=max_retries, retry_exceptions=False
        )

    def _start(self) -> None:
        """An embedded Ray: its own temporary folder and token, every CPU, no dashboard."""
        self._tmp = tempfile.mkdtemp(prefix="twin-ray-")
        if not os.environ.get("RAY_AUTH_TOKEN"):  # a token of its own, not ~/.ray/auth_token
            token = Path(self._tmp) / "auth_token"
            token.write_text(secrets.token_hex(32))
            token.chmod(0o600)
            self._setenv("RAY_AUTH_TOKEN_PATH", str(token))
        self._init(num_cpus=os.cpu_count() or 1, include_dashboard=False, _temp_dir=self._tmp)

    def _connect(self, address: str) -> None:
        """Joins the cluster whose head is at ``address`` (checked with a TCP connect first)."""
        host, port = parse_address(address)
        if self._external:
            raise RayEngineError("Ray is already initialised here: give no address")
        _reachable(host, port)
        self._init(address=f"{host}:{port}")

    def _init(self, **kwargs: Any) -> None:
        """``ray.init`` with Ray's own logging quiet; its failures as one line."""
        try:
            self._ray.init(logging_level=logging.ERROR, log_to_driver=False, **kwargs)
        except (Exception, SystemExit) as err:  # Ray exits the process when a head vanishes
            text = " ".join(str(err).split()) or type(err).__name__
            where = kwargs.get("address", "an embedded Ray")
            raise RayEngineError(f"cannot start or join Ray ({where}): {text}") from None

    def _setenv(self, key: str, value: str) -> None:
        self._env.setdefault(key, os.environ.get(key))
        os.environ[key] = value

    def window(self) -> int:
        """Tasks kept in flight: twice the chunks the cluster runs at once (at least 2)."""
        cpus = self._ray.cluster_resources().get("CPU", 0.0)
        return max(2, 2 * int(cpus // self.cpus))

    def map(
        self,
        spec: Any,
        chunks: Sequence[tuple[int, int]],
        progress: ChunkProgress | None = None,
    ) -> Iterator[tuple[int, Rows]]:
        """Runs the chunks as tasks and yields ``(start, rows)`` in the order of ``chunks``.

        ``progress`` is not called (a task reports only when it ends; the driver reports
        each chunk it writes).  Closing the iterator early cancels the tasks in flight.

        Raises:
            RayEngineError: A chunk's worker died more than ``max_retries`` times, or the
                cluster went away.
            Exception: Whatever the chunk itself raised (e.g. ValueError), unwrapped.
        """
        del progress
        ray = self._ray
        ref_spec = ray.put(spec)
        todo = iter(chunks)
        pending: dict[Any, int] = {}  # object ref -> chunk start
        done: dict[int, Rows] = {}
        window = self.window()
        try:
            for start, _stop in chunks:
                while start not in done:
                    while len(pending) + len(done) < window:
                        nxt = next(todo, None)
                        if nxt is None:
                            break
                        pending[self._task.remote(ref_spec, *nxt)] = nxt[0]
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    for ref in ready:
                        done[pending.pop(ref)] = self._get(ref)
                yield start, done.pop(start)
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)

    def _get(self, ref: Any) -> Rows:
        """The rows of a finished task; its own exception unwrapped, Ray's as RayEngineError."""
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as err:  # raised inside run_chunk: not retried
            cause = err.cause
            if isinstance(cause, Exception):
                raise cause from None
            raise RayEngineError(" ".join(str(err).split())) from None
        except ray.exceptions.RayError as err:  # worker or node died past the retries
            text = " ".join(str(err).split())[:300]
            raise RayEngineError(f"a sweep chunk was lost on Ray: {text}") from None

    def close(self) -> None:
        """Shuts the embedded Ray down (a joined cluster is only disconnected from).

        A Ray the caller had initialised before is left as it is.
        """
        if not self._external:
            with contextlib.suppress(Exception):
                self._ray.shutdown()
        for key, old in self._env.items():
            if old is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = old
        self._env.clear()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
