"""Where a sweep's chunks run: the engine seam between the sweep driver and the workers.

The driver (``twin.sweeps.run.run_sweep``) decides which chunks are to run, writes every row
itself (in chunk order) and keeps the files, the manifest and the summary; an engine only
runs chunks and hands back their rows.  A chunk is ``(start, stop)``, a range of variant
indices, and its rows are ``twin.sweeps.run.run_chunk(spec, start, stop)`` - a pure
function, so any engine gives the same rows bit for bit.

``LocalEngine`` runs the chunks in this process, one after another (each chunk is a batch on
both cores).  Other engines (e.g. Ray: chunks as tasks on a cluster) implement the same
:class:`Engine` protocol.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

Rows = list[dict[str, Any]]
#: progress(start, fraction of that chunk done) while a chunk runs (local engine only).
ChunkProgress = Callable[[int, float], None]


class Engine(Protocol):
    """Runs sweep chunks and yields ``(start, rows)`` for each, in the order given."""

    name: str

    def map(
        self,
        spec: Any,
        chunks: Sequence[tuple[int, int]],
        progress: ChunkProgress | None = None,
    ) -> Iterator[tuple[int, Rows]]:
        """Yields each chunk's ``(start, rows)`` in the order of ``chunks``."""
        ...

    def close(self) -> None:
        """Releases what the engine started (a local cluster, worker processes)."""
        ...


class LocalEngine:
    """Chunks one after another in this process (``twin sweep``'s default)."""

    name = "local"

    def map(
        self,
        spec: Any,
        chunks: Sequence[tuple[int, int]],
        progress: ChunkProgress | None = None,
    ) -> Iterator[tuple[int, Rows]]:
        """Runs and yields each chunk in turn."""
        from twin.sweeps.run import run_chunk

        for start, stop in chunks:
            tick = None if progress is None else (lambda f, s=start: progress(s, f))
            yield start, run_chunk(spec, start, stop, tick)

    def close(self) -> None:
        """Nothing to release."""
