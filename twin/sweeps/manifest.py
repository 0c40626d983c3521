"""A durable sweep folder: its lock, its ``manifest.json`` and whole-chunk appends.

A sweep folder holds ``variants.jsonl`` and ``variants.csv`` (rows appended a whole chunk at a
time), ``manifest.json`` (what the sweep is and how far it got), ``summary.json`` /
``summary.csv`` and the PNGs.  While a sweep writes into a folder it holds an exclusive
``fcntl.flock`` on ``DIR/.lock`` (the file names its process id); a second sweep into the
same folder is refused.

Durability: a chunk's rows are written, flushed and ``fsync``-ed, then the manifest (written
atomically: temporary file, fsync, rename) records the chunk and both files' sizes after it.
The manifest is the journal: rows past its recorded sizes (a torn last line, a chunk whose
manifest update did not land) are cut off when the sweep resumes, and cut off at once when a
write fails.  So the row files hold whole chunks only, in variant order.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from twin.fileio import FOLDER_MARKERS, OutputError, atomic_write, describe, folder_contents
from twin.sweeps.spec import DRAW_SCHEME, SweepSpec, canonical, count

MANIFEST, LOCK = FOLDER_MARKERS["sweep"], ".lock"
ROW_FILES = ("variants.jsonl", "variants.csv")
#: What ``--overwrite`` removes (besides ``sweep_*.png`` and left-over temporary files).
SWEEP_FILES = (*ROW_FILES, "summary.json", "summary.csv", MANIFEST)
FORMAT = 1


class SweepError(ValueError):
    """The folder cannot take this sweep (bad usage: the CLI exits 2, one line)."""


def spec_hash(spec: SweepSpec) -> str:
    """SHA-256 of the spec's canonical JSON (:func:`twin.sweeps.spec.canonical`)."""
    text = json.dumps(canonical(spec), separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def model_hash() -> str:
    """SHA-256 of the model's files: ``models/paper.toml`` then ``models/passive_arm.xml``.

    The description and the MJCF generated from it, as shipped; what a run changes
    (``PlantConfig``) is in the spec.
    """
    from twin.models import MODELS_DIR, PAPER_XML

    digest = hashlib.sha256()
    for path in (MODELS_DIR / "paper.toml", PAPER_XML):
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()


def versions() -> dict[str, str]:
    """Versions of the twin, mujoco, numpy and Python."""
    from importlib.metadata import PackageNotFoundError, version

    import mujoco
    import numpy

    try:
        mine = version("passive-arm-twin")
    except PackageNotFoundError:  # run from a source tree that is not installed
        mine = "unknown"
    return {
        "twin": mine,
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "python": sys.version.split()[0],
    }


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def chunks_of(spec: SweepSpec) -> int:
    """Number of chunks of the sweep."""
    return -(-count(spec) // spec.chunk)


class ChunkList(Sequence[tuple[int, int]]):
    """Chunks ``first`` to the last as ``(start, stop)`` variant ranges, made on demand."""

    def __init__(self, total: int, size: int, first: int = 0) -> None:
        self.total, self.size, self.first = total, size, first
        self._n = max(0, -(-total // size) - first)

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k: Any) -> Any:
        if isinstance(k, slice):
            return [self[j] for j in range(*k.indices(self._n))]
        if k < 0:
            k += self._n
        if not 0 <= k < self._n:
            raise IndexError(k)
        start = (self.first + k) * self.size
        return start, min(start + self.size, self.total)


class Lock:
    """An exclusive ``flock`` on ``DIR/.lock`` for the sweep's life (the file holds the pid)."""

    def __init__(self, folder: Path) -> None:
        self.path, self.fd = folder / LOCK, -1

    def acquire(self) -> None:
        """Takes the lock or raises :class:`SweepError` naming the holder's pid."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise SweepError(
                    f"{str(self.path.parent)!r} is being written by another sweep (pid {pid})"
                ) from None
            try:  # the holder before us may have removed the file: then lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.fd = fd
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        """Removes the lock file and lets the lock go."""
        if self.fd >= 0:
            with contextlib.suppress(OSError):
                self.path.unlink()
            os.close(self.fd)
            self.fd = -1


class SweepFolder:
    """The folder of one sweep while it runs: lock, manifest, whole-chunk appends."""

    def __init__(self, out: Path, spec: SweepSpec, argv: Sequence[str] | None = None) -> None:
        self.out, self.spec = out, spec
        self.argv = list(sys.argv if argv is None else argv)
        self.lock = Lock(out)
        self.manifest: dict[str, Any] = {}

    @property
    def chunks_done(self) -> int:
        """Chunks recorded as written (a prefix of the sweep's chunks)."""
        return int(self.manifest["chunks_finished"])

    @property
    def variants_done(self) -> int:
        """Variants whose rows (every controller's) are written."""
        return int(self.manifest["variants_finished"])

    def open(self, *, resume: bool = False, overwrite: bool = False) -> None:
        """Locks the folder and starts (or, with ``resume``, continues) its manifest.

        Raises:
            SweepError: The folder is locked, not empty (without resume/overwrite), or holds
                a different sweep (resume).
            OutputError: The folder cannot be written.
        """
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.lock.acquire()
        except OSError as err:
            raise describe(self.out, err, "write into") from None
        try:
            self._start(resume, overwrite)
        except BaseException:
            self.lock.release()
            raise

    def _start(self, resume: bool, overwrite: bool) -> None:
        found = folder_contents(self.out, skip=(LOCK,))
        path = self.out / MANIFEST
        if overwrite:
            self._clear()
        elif resume and path.is_file():
            self._resume(path)
            return
        elif resume and found:
            raise SweepError(f"--resume: {str(self.out)!r} holds no sweep (no {MANIFEST})")
        elif found:
            raise SweepError(
                f"--out {str(self.out)!r} is not empty ({found}): give --resume to continue "
                "its sweep or --overwrite to replace it"
            )
        self.manifest = self._fresh()
        self.write_manifest()

    def _clear(self) -> None:
        """Removes the sweep files of an earlier sweep (``--overwrite``)."""
        names = set(SWEEP_FILES)
        for p in self.out.iterdir():
            stale = p.name.startswith(".") and p.name.endswith(".tmp")
            png = p.name.startswith("sweep_") and p.name.endswith(".png")
            if p.is_file() and (p.name in names or stale or png):
                try:
                    p.unlink()
                except OSError as err:
                    raise describe(p, err, "remove") from None

    def _fresh(self) -> dict[str, Any]:
        spec = self.spec
        return {
            "format": FORMAT,
            "status": "running",
            "versions": versions(),
            "model_sha256": model_hash(),
            "model_hashed": "text of models/paper.toml + models/passive_arm.xml",
            "spec_sha256": spec_hash(spec),
            "spec": canonical(spec),
            "draw_scheme": DRAW_SCHEME,
            "seeds": {"monte_carlo": spec.seed, "variant": "seed + variant index"},
            "command": self.argv,
            "started": _now(),
            "resumed": [],
            "finished": None,
            "chunk": spec.chunk,
            "chunks_total": chunks_of(spec),
            "chunks_finished": 0,
            "variants_total": count(spec),
            "variants_finished": 0,
            "controllers": list(spec.names),
            "bytes": dict.fromkeys(ROW_FILES, 0),
            "signal": None,
        }

    def _resume(self, path: Path) -> None:
        """Checks that the folder's sweep is this one and cuts rows past the manifest."""
        try:
            old = json.loads(path.read_text())
            recorded = old["spec"], old["bytes"], old["chunks_finished"]
        except (OSError, ValueError, KeyError, TypeError):
            raise SweepError(f"--resume: {str(path)!r} is not a sweep manifest") from None
        new = canonical(self.spec)
        keys = [*new, *(k for k in recorded[0] if k not in new)]  # e.g. a plant then, none now
        differ = [k for k in keys if recorded[0].get(k) != new.get(k)]
        if differ:
            k = differ[0]
            raise SweepError(
                f"--resume: the sweep in {str(self.out)!r} has a different spec: {k} was "
                f"{_short(recorded[0].get(k))}, now {_short(new.get(k))}"
                + (f" (also {', '.join(differ[1:])})" if differ[1:] else "")
            )
        mine = versions()
        for what, was, now in (
            ("model (MJCF)", old.get("model_sha256"), model_hash()),
            ("mujoco", old.get("versions", {}).get("mujoco"), mine["mujoco"]),
            ("numpy", old.get("versions", {}).get("numpy"), mine["numpy"]),
        ):
            if was != now:
                raise SweepError(
                    f"--resume: the {what} differs from the sweep's ({was} -> {now}): its rows "
                    "would not match; use --overwrite"
                )
        for name, size in recorded[1].items():
            self._cut(self.out / name, int(size))
        old.update(status="running", finished=None, signal=None, command=self.argv)
        old["resumed"] = [*old.get("resumed", []), _now()]
        self.manifest = old
        self.write_manifest()

    def _cut(self, path: Path, size: int) -> None:
        """Truncates a row file to its recorded size (torn or unrecorded rows go)."""
        have = path.stat().st_size if path.exists() else 0
        if have < size:
            raise SweepError(
                f"--resume: {str(path)!r} is shorter than its manifest says ({have} < {size} "
                "bytes): the folder was changed; use --overwrite"
            )
        if have > size:
            try:
                os.truncate(path, size)
            except OSError as err:
                raise describe(path, err) from None

    def write_manifest(self) -> None:
        """Writes ``manifest.json`` atomically."""
        text = json.dumps(self.manifest, indent=2, allow_nan=False) + "\n"
        atomic_write(self.out / MANIFEST, text)

    def append(self, texts: dict[str, str], stop: int) -> None:
        """Appends one chunk's rows to the row files, fsyncs, records it in the manifest.

        Args:
            texts: Row file name -> the chunk's lines (the CSV header with the first chunk).
            stop: One past the chunk's last variant.

        Raises:
            OutputError: A write failed; the row files are cut back to the last chunk.
        """
        sizes = dict(self.manifest["bytes"])
        for name, text in texts.items():
            path = self.out / name
            try:
                with open(path, "ab") as fh:
                    data = text.encode()
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
                sizes[name] = int(sizes[name]) + len(data)
            except OSError as err:
                self.rollback()
                raise describe(path, err) from None
        before = dict(self.manifest)
        self.manifest.update(
            bytes=sizes, chunks_finished=self.chunks_done + 1, variants_finished=stop
        )
        try:
            self.write_manifest()
        except OutputError:
            self.manifest = before
            self.rollback()
            raise

    def rollback(self) -> None:
        """Cuts the row files back to the sizes the manifest records (best effort)."""
        for name, size in self.manifest["bytes"].items():
            with contextlib.suppress(OSError):
                os.truncate(self.out / name, int(size))

    def close(self, status: str, signal: str | None = None) -> None:
        """Records the final status (complete, interrupted, failed) and releases the lock.

        A failed sweep's manifest is written if the disk lets it (best effort).
        """
        try:
            self.manifest.update(status=status, finished=_now(), signal=signal)
            if status == "failed":
                with contextlib.suppress(OutputError):
                    self.write_manifest()
            else:
                self.write_manifest()
        finally:
            self.lock.release()


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


@contextlib.contextmanager
def opened(
    out: Path,
    spec: SweepSpec,
    *,
    resume: bool = False,
    overwrite: bool = False,
    argv: Sequence[str] | None = None,
) -> Iterator[SweepFolder]:
    """:class:`SweepFolder` opened; on an error it is closed as failed."""
    folder = SweepFolder(out, spec, argv)
    folder.open(resume=resume, overwrite=overwrite)
    try:
        yield folder
    except KeyboardInterrupt:  # raised, not signalled (a signal stops at a chunk boundary)
        if folder.lock.fd >= 0:
            folder.close("interrupted", "SIGINT")
        raise
    except BaseException:
        if folder.lock.fd >= 0:
            folder.close("failed")
        raise
