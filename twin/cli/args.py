"""Argument types of the ``twin`` command: each rejects bad input with one clear line.

``Parser`` prints ``prog: error: message`` and exits 2 instead of argparse's usage block.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Prints ``prog: error: message`` and exits 2."""
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        """argparse's, with arguments nobody knows refused by the subcommand that ran.

        argparse reports them from the top parser (``twin: error: unrecognized
        arguments``); here the subcommand's parser does, so the line names it
        (``twin score: error: ...``).
        """
        found, extras = self.parse_known_args(args, namespace)
        if extras:
            self.command_parser(found).error(f"unrecognized arguments: {' '.join(extras)}")
        return found

    def command_parser(self, found: argparse.Namespace) -> argparse.ArgumentParser:
        """The parser of the subcommand ``found`` names (this parser if none)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                name = getattr(found, action.dest, None)
                if name in action.choices:
                    return action.choices[name]
        return self


def number(text: str, *, positive: bool, what: str) -> float:
    """A finite number >= 0 (> 0 if ``positive``); ``what`` words the error."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def duration(text: str) -> float:
    """Seconds, finite and > 0."""
    return number(text, positive=True, what="a finite number of seconds > 0")


def mass(text: str) -> float:
    """Kilograms, finite and >= 0."""
    return number(text, positive=False, what="a finite mass in kg >= 0")


def tolerance(text: str) -> float:
    """Degrees, finite and > 0 (kept in degrees)."""
    return number(text, positive=True, what="a finite angle in degrees > 0")


def angle(text: str) -> float:
    """Degrees in, radians out; finite."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an angle in degrees, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite angle in degrees, got {text!r}")
    return math.radians(value)


def target(text: str) -> tuple[str, float]:
    """``JOINT=DEG`` in, (joint name, radians) out; the name is checked against the arm later."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected JOINT=DEG (e.g. elbow=30), got {text!r}")
    return name, angle(value)


def seed(text: str) -> int:
    """A non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def out_file(text: str) -> Path:
    """A file to write, in a folder that exists.

    A name the file system cannot even look up (too long, ...) is passed on: the check of
    the outputs before any work (``twin.fileio.check_file``) reports it, exit status 3.
    """
    path = Path(text)
    try:
        parent, folder = path.parent.is_dir(), path.is_dir()
    except OSError:
        return path
    if not parent:
        raise argparse.ArgumentTypeError(f"folder {str(path.parent)!r} does not exist")
    if folder:
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file path")
    return path


def out_file_named(suffix: str) -> Callable[[str], Path]:
    """An argument type: :func:`out_file` whose name ends in ``suffix`` (any case).

    ``--npz out.json`` is refused instead of writing ``out.json.npz`` or a zip named .json.
    """

    def check(text: str) -> Path:
        if not text.lower().endswith(suffix) or len(Path(text).name) <= len(suffix):
            raise argparse.ArgumentTypeError(f"needs a {suffix} file name, got {text!r}")
        return out_file(text)

    return check


def out_dir(text: str) -> Path:
    """A folder to write into (created if its parent exists; checked before the work)."""
    path = Path(text)
    try:
        exists, folder, parent = path.exists(), path.is_dir(), path.parent.is_dir()
    except OSError:
        return path  # e.g. a name too long: the check before the work reports it
    if exists and not folder:
        raise argparse.ArgumentTypeError(f"{text!r} exists and is not a folder")
    if not exists and not parent:
        raise argparse.ArgumentTypeError(f"parent folder {str(path.parent)!r} does not exist")
    return path


def existing(kind: str) -> Callable[[str], Path]:
    """An argument type: the path of an existing file, else 'no such KIND file'."""

    def check(text: str) -> Path:
        path = Path(text)
        try:
            found = path.is_file()
        except OSError as err:  # a name too long, ...
            raise argparse.ArgumentTypeError(f"cannot read {text!r}: {err.strerror}") from None
        if not found:
            raise argparse.ArgumentTypeError(f"no such {kind} file {text!r}")
        return path

    return check


toml_file, rrd_file, plant_file = existing("sweep"), existing("recording"), existing("plant")
log_file = existing("log")
json_out, npz_out, rrd_out = (out_file_named(s) for s in (".json", ".npz", ".rrd"))
plant_out = out_file_named(".toml")
xml_out = out_file_named(".xml")


def fraction(text: str) -> float:
    """A fraction in [0, 1): ``twin calibrate --holdout``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}")
    return value


def log_out(text: str) -> Path:
    """A rig log to write: :func:`out_file` named ``.csv`` or ``.npz`` (docs/rig-logs.md)."""
    if Path(text).suffix.lower() not in (".csv", ".npz") or len(Path(text).stem) == 0:
        raise argparse.ArgumentTypeError(f"needs a .csv or .npz file name, got {text!r}")
    return out_file(text)


count = seed  # a non-negative integer
