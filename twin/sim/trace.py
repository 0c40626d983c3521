"""Where a user's controller failed: the frames of its author's own code, carried with the failure.

A controller that raises (or breaks its contract) fails its run with one line
(``twin.sim.control.ControllerFailed``).  That line names the exception, not the line of
code; so the failure also carries a :class:`Trace`: the frames of the traceback that are
inside the user's own files (file, line, function, source line, as Python's traceback
prints them) and the whole traceback.  The ``twin`` command prints the first under the
one line, the second with ``--debug`` (``twin.cli.exits.print_trace``); JSON outputs
keep the one line only.

The user's own files (:func:`user_files`) are the file defining the controller's class,
or its factory, unless it is the twin's: a file given as
``path/to/file.py:Class`` and the files beside it (helpers imported from its folder), a
module of a package and the rest of that package, a top-level module alone.  The twin's
own frames, the standard library's and other packages' are left out.  A contract break
found by the twin itself (a torque of the wrong shape) has no frame in the user's code:
then nothing is printed without ``--debug``.

A trace is plain strings and numbers: it pickles (sweeps on Ray) and costs nothing until
a controller fails.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import os
import sys
import traceback
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

#: The twin package's folder: its frames are never the user's.
TWIN_DIR = os.path.realpath(Path(__file__).resolve().parents[1])


@functools.cache
def twin_dirs() -> tuple[str, ...]:
    """The twin's folders: ``twin`` and its ``twin.controllers`` and ``twin.models``.

    The two are folders of their own in a source tree (``controllers/``, ``models/``,
    installed under ``twin``), so they are looked up, not derived from ``twin``'s.
    """
    import importlib.util

    out = [TWIN_DIR]
    for name in ("twin.controllers", "twin.models"):
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        out += [os.path.realpath(d) for d in (spec and spec.submodule_search_locations) or ()]
    return tuple(dict.fromkeys(out))


def _in_twin(path: str) -> bool:
    return any(path.startswith(d + os.sep) for d in twin_dirs())


#: The private module-name prefix of controller files (``twin.scenarios.controllers``).
FILE_MODULE_PREFIX = "_twin_user_"

#: The line above the user's frames.
HEADER = "your code (most recent call last; --debug shows the whole traceback):\n"
#: The line above a sweep's or a scorecard's failed run's frames (its rows keep them, not
#: the whole traceback: ``twin run`` of that run with ``--debug`` shows it).
ROW_HEADER = "your code (most recent call last; twin run of this run with --debug shows all):\n"


@dataclasses.dataclass(frozen=True)
class Trace:
    """A controller failure's frames in the user's code, and the whole traceback.

    Attributes:
        frames: The frames in the user's own files, outermost first, as (file, line,
            function, source line); empty when the failure is not in the user's code.
        full: The whole traceback as Python prints it (the twin's frames too), ending with
            the exception's line.
    """

    frames: tuple[tuple[str, int, str, str], ...]
    full: str

    def user_text(self) -> str:
        """The user's frames in Python's traceback format under :data:`HEADER`, or ``""``."""
        return frames_text(self.frames)

    def text(self, debug: bool = False) -> str:
        """What the command line prints under the failure's line: the whole with ``debug``."""
        return self.full if debug else self.user_text()


def frames_text(frames: Iterable[Sequence[Any]], header: str = HEADER) -> str:
    """Frames (file, line, function, source line) in Python's traceback format, or ``""``.

    Args:
        frames: :attr:`Trace.frames`, or their JSON form (lists) from a sweep's rows.
        header: The line above them.
    """
    lines = [
        f'  File "{file}", line {line}, in {function}\n' + (f"    {source}\n" if source else "")
        for file, line, function, source in frames
    ]
    return header + "".join(lines) if lines else ""


def _real(path: str) -> str:
    return os.path.realpath(path)


def _file_of(obj: Any) -> str | None:
    try:
        path = inspect.getsourcefile(obj) or inspect.getfile(obj)
    except (TypeError, OSError):
        return None
    return None if path is None or path.startswith("<") else _real(path)


def _roots(obj: Any) -> list[tuple[str, str]]:
    """(file, module name) of what defines ``obj``: its class, or its function.

    Not its base classes: a base from another package (a framework's) is not the user's.
    """
    while isinstance(obj, functools.partial):
        obj = obj.func
    if not (inspect.isclass(obj) or inspect.isfunction(obj) or inspect.ismethod(obj)):
        obj = type(obj)
    path = _file_of(obj)
    return [] if path is None else [(path, getattr(obj, "__module__", "") or "")]


def user_files(
    owner: Any = None, files: Iterable[str | os.PathLike] = ()
) -> tuple[tuple[str, str], ...]:
    """The user's own code of a controller (instance, class or factory) and ``files``.

    Returns:
        (real path, kind) pairs: kind ``file`` (that file), ``folder`` (the files in that
        folder, a controller file's helpers) or ``tree`` (everything under it, a package);
        none in the twin package.
    """
    out: list[tuple[str, str]] = []
    for path in files:
        real = _real(os.fspath(path))
        out += [(real, "file"), (os.path.dirname(real), "folder")]
    for path, module in _roots(owner) if owner is not None else ():
        if _in_twin(path):
            continue
        out.append((path, "file"))
        if module.startswith(FILE_MODULE_PREFIX):  # a controller file: its folder too
            out.append((os.path.dirname(path), "folder"))
        elif "." in module or Path(path).name == "__init__.py":  # a package: all of it
            package = sys.modules.get(module.split(".")[0])
            init = _file_of(package) if package is not None else None
            if init is not None:
                out.append((os.path.dirname(init), "tree"))
    return tuple(dict.fromkeys(out))


def _is_user(path: str, roots: tuple[tuple[str, str], ...]) -> bool:
    if not path or path.startswith("<"):  # <frozen runpy>, <string>: no file of anyone's
        return False
    real = _real(path)
    if _in_twin(real):
        return False
    for root, kind in roots:
        if kind == "file" and real == root:
            return True
        if kind == "folder" and os.path.dirname(real) == root:
            return True
        if kind == "tree" and real.startswith(root + os.sep):
            return True
    return False


def capture(
    err: BaseException,
    owner: Any = None,
    files: Iterable[str | os.PathLike] = (),
    outer: bool = True,
) -> Trace:
    """The :class:`Trace` of ``err``, caught by the caller of this function.

    Args:
        err: The exception (its ``__traceback__`` runs from the catching frame down).
        owner: The controller (instance, class or factory) whose files are the user's.
        files: More files of the user's (a controller file that failed to import).
        outer: Put the frames above the catching function (the twin's call stack) in the
            whole traceback.
    """
    exc = traceback.TracebackException.from_exception(err)
    if outer:
        above = traceback.extract_stack(sys._getframe(2))  # the catcher's caller and up
        exc.stack = traceback.StackSummary.from_list([*above, *exc.stack])
    roots = user_files(owner, files)
    frames = tuple(
        (f.filename, int(f.lineno or 0), f.name, (f.line or "").strip())
        for f in exc.stack
        if _is_user(f.filename, roots)
    )
    return Trace(frames, "".join(exc.format()))


def trace_of(err: BaseException) -> Trace | None:
    """The :class:`Trace` an exception carries (its ``trace`` attribute), or None."""
    trace = getattr(err, "trace", None)
    return trace if isinstance(trace, Trace) else None


def with_trace(err: BaseException, trace: Trace | None) -> BaseException:
    """``err`` carrying ``trace`` as its ``trace`` attribute (returned for ``raise``)."""
    err.trace = trace  # type: ignore[attr-defined]
    return err
