"""Durable output files: every file is written to a temporary name in its folder and renamed.

An interrupted or failed write leaves either the previous file or none, never a file that
looks complete but is not.  Operating-system errors become :class:`OutputError`, one line
naming the file and the reason (``cannot write 'x.npz': No space left on device``), which
the command line reports with its own exit status (``twin.cli.main.EXIT_OUTPUT``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def json_safe(value: Any) -> Any:
    """A strict-JSON copy: numpy scalars as Python numbers, non-finite floats as None."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class OutputError(Exception):
    """An output file cannot be written (the message is one line)."""


def describe(path: Path | str, err: OSError, verb: str = "write") -> OutputError:
    """``cannot write 'PATH': REASON`` from an operating-system error."""
    reason = err.strerror or type(err).__name__
    return OutputError(f"cannot {verb} {str(path)!r}: {reason}")


#: The file that marks a results folder as one command's own kind: each command writes it
#: first or always (``twin sweep``, ``score``, ``reproduce``, ``report --out DIR``).
FOLDER_MARKERS: dict[str, str] = {
    "sweep": "manifest.json",
    "scorecard": "scorecard.json",
    "reproduction": "reproduce.json",
    "report": "fig03_sim_error_smc.png",
}


def folder_contents(
    out: Path | str, kind: str | None = None, skip: tuple[str, ...] = ()
) -> str | None:
    """What a results folder holds, in a phrase, unless it is missing, empty or of ``kind``.

    The one check of every command that writes a folder: ``twin sweep`` refuses any
    non-empty folder (``kind`` None: its own needs ``--resume`` or ``--overwrite``),
    ``score``, ``reproduce`` and ``report`` a folder of another kind (``--overwrite``).

    Args:
        out: The folder.
        kind: A key of :data:`FOLDER_MARKERS`: a folder holding its marker is accepted.
        skip: Names not counted (the sweep's lock).

    Returns:
        None, or ``a sweep: manifest.json, summary.csv, ...`` (a kind found: its marker
        first) or ``notes.txt, ...`` (up to three names).

    Raises:
        OutputError: The folder cannot be listed.
    """
    out = Path(out)
    try:
        names = sorted(p.name for p in out.iterdir() if p.name not in skip)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as err:
        raise describe(out, err, "read") from None
    found = [k for k, marker in FOLDER_MARKERS.items() if marker in names]
    if not names or kind in found:
        return None
    if found:
        marker = FOLDER_MARKERS[found[0]]
        names = [marker, *(n for n in names if n != marker)]
    listed = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
    return f"a {found[0]}: {listed}" if found else listed


def output_target(path: Path | str) -> Path:
    """Where an output named ``path`` is written: a symbolic link's target (resolved).

    Writing through a link keeps the link (its target gets the new content); a target
    that exists and is no regular file or folder (a device, a pipe) is refused.

    Raises:
        OutputError: The target is a device, a pipe or a socket.
    """
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    if target.exists() and not (target.is_file() or target.is_dir()):
        shown = str(path) if target == path else f"{path}' -> '{target}"
        raise OutputError(f"cannot write '{shown}': not a regular file (a device or a pipe)")
    return target


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path beside ``path``; renamed onto it when the block ends without error.

    The caller writes the temporary file (by name: e.g. ``numpy.savez`` or a Rerun
    recording); it is flushed to disk and renamed into place.  On any error, or an
    interruption, the temporary file is removed and ``path`` keeps its previous content.

    Raises:
        OutputError: The write, flush or rename failed (one line).
    """
    path = output_target(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as err:
        raise describe(path, err) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write(path: Path | str, data: str | bytes) -> None:
    """Writes ``data`` (text as UTF-8) to ``path`` atomically.

    Raises:
        OutputError: The file cannot be written (one line).
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
        fh.flush()


def write_json(path: Path | str, body: Any) -> None:
    """Writes ``body`` as strict JSON (no NaN: :func:`json_safe`), indented, atomically.

    Raises:
        OutputError: The file cannot be written (one line).
    """
    atomic_write(path, json.dumps(json_safe(body), indent=2, allow_nan=False) + "\n")


def check_writable(folder: Path | str) -> None:
    """Checks before any work that a file can be created in ``folder``.

    A missing folder is not created here (a command refused later leaves nothing behind):
    its nearest existing ancestor, where it would be made, is probed instead.

    Raises:
        OutputError: The folder cannot be created or written (read-only, no space, ...).
    """
    folder = Path(folder)
    target = folder
    while not target.exists() and target != target.parent:
        target = target.parent
    probe = target / f".twin-write-check.{os.getpid()}"
    try:
        if not target.is_dir():
            raise NotADirectoryError(20, "Not a directory", str(target))
        with open(probe, "wb") as fh:
            fh.write(b"0")
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        raise describe(folder, err, "write into") from None
    finally:  # a full disk lets the probe be created, then refuses its byte
        with contextlib.suppress(OSError):
            probe.unlink()


def check_file(path: Path | str) -> None:
    """Checks before any work that ``path`` can be written atomically.

    Its folder must be writable (:func:`check_writable`) and the temporary name beside it
    creatable: a name too long for the file system is refused here, not after the work.

    Raises:
        OutputError: The file cannot be written (one line naming it and the reason).
    """
    path = output_target(path)
    check_writable(path.parent)
    tmp = _tmp_name(path)
    try:
        if path.parent.is_dir():
            with open(tmp, "wb"):
                pass
            tmp.unlink()
            return
        ancestor = path.parent  # the folder is made later: judge the name by its length
        while not ancestor.exists():
            ancestor = ancestor.parent
        if len(tmp.name.encode()) > os.pathconf(ancestor, "PC_NAME_MAX"):
            raise OSError(36, "File name too long", str(path))
    except OSError as err:
        raise describe(path, err) from None
