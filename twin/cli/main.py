"""The ``twin`` command line: the entry point, the dispatch to the commands, the exit status.

The parser is ``twin.cli.parser``; each command's handler is in its module (``info``: list,
view; ``run``: run, export-log; ``reproduce``: reproduce, report; ``sweep``; ``score``;
``rig``: replay, calibrate; ``arm``); what several share is in ``common``.  Exit statuses and
the one line that reports a failure are ``twin.cli.exits``'s (0 done, 1 the simulation failed
or an internal error, 2 bad usage, 3 an output could not be written, 130 interrupted, 143
terminated).  No exception ends in a traceback, but with ``--debug`` (``twin --debug CMD`` or
``CMD --debug``): then the whole traceback follows the one line (``twin.cli.exits.print_trace``
for a controller's failure, which without it shows the frames in the user's files only).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from twin.cli import arm, info, reproduce, rig, run, score, sil, sweep
from twin.cli.exits import NamedStdout, fail_usage, failed, on_sigterm
from twin.cli.parser import build_parser
from twin.fileio import check_file, check_writable, folder_contents
from twin.sim.contract import on_sigint

#: Each subcommand's handler: parsed arguments -> exit status.
HANDLERS: dict[str, Callable[[argparse.Namespace], int]] = {
    "list": info.list_command,
    "run": run.run_command,
    "reproduce": reproduce.reproduce_command,
    "report": reproduce.report_command,
    "sweep": sweep.sweep_command,
    "score": score.score_command,
    "view": info.view_command,
    "export-log": run.export_log_command,
    "replay": rig.replay_command,
    "calibrate": rig.calibrate_command,
    "arm": arm.arm_command,
    "serve": sil.serve_command,
    "sil-client": sil.sil_client_command,
}


def outputs(args: argparse.Namespace) -> tuple[list[tuple[str, Path]], list[Path]]:
    """The files a command writes, as (option, path), and the folders it writes into."""
    from twin.cli.output import reproduce_files

    files = [
        (f"--{o}", getattr(args, o))
        for o in ("json", "npz", "rrd", "mjcf")
        if getattr(args, o, None)
    ]
    for dest in ("log_out", "plant_out"):
        if getattr(args, dest, None):
            files.append(("--out", getattr(args, dest)))
    out = getattr(args, "out", None)
    folders = [] if out is None else [out]
    if out is not None and args.command == "reproduce":
        files += [("--out", p) for p in reproduce_files(out)]
    return files, folders


#: The kind of results folder (``twin.fileio.FOLDER_MARKERS``) each command's ``--out`` is.
FOLDER_KINDS = {"score": "scorecard", "reproduce": "reproduction", "report": "report"}


def check_folder_kind(args: argparse.Namespace) -> None:
    """A non-empty ``--out`` of another kind is refused unless ``--overwrite``.

    ``twin sweep`` makes the same check (``twin.fileio.folder_contents``) under its lock.

    Raises:
        ValueError: The folder holds something else (bad usage, exit 2).
        twin.fileio.OutputError: The folder cannot be listed.
    """
    kind = FOLDER_KINDS.get(args.command)
    if kind is None or args.out is None or args.overwrite:
        return
    found = folder_contents(args.out, kind)
    if found is not None:
        raise ValueError(
            f"--out {str(args.out)!r} is not empty and holds no {kind} ({found}): give "
            f"--overwrite to write the {kind} into it anyway (its other files are kept)"
        )


def check_outputs(args: argparse.Namespace) -> None:
    """Before any work: no two outputs on one path, every output location writable.

    Raises:
        ValueError: Two options name the same file (bad usage, exit 2).
        twin.fileio.OutputError: A location cannot be written (exit 3).
    """
    files, folders = outputs(args)
    seen: dict[str, str] = {}
    for option, path in files:
        key = os.path.realpath(path)
        if key in seen:
            raise ValueError(f"{seen[key]} and {option} would both write {str(path)!r}")
        seen[key] = option
    check_folder_kind(args)
    for folder in folders:
        check_writable(folder)
    for _, path in files:
        check_file(path)


def prog(argv: Sequence[str] | None) -> str:
    """``twin CMD`` for the subcommand named in ``argv`` (known before the parser runs)."""
    words = sys.argv[1:] if argv is None else argv
    command = next((w for w in words if w in HANDLERS), None)
    return "twin" if command is None else f"twin {command}"


def dispatch(argv: Sequence[str] | None) -> int:
    """Parses ``argv``, checks the outputs, runs the command; its exit status.

    No numpy warning reaches the user: floating-point errors are ignored for the whole
    command (one ``errstate``, no per-sample cost) and what they mean is reported by the
    checks after them (a non-finite torque or state fails the run; an absurd torque is a
    warning line, ``twin.cli.output.torque_lines``).
    """
    import numpy as np

    args = build_parser().parse_args(argv)
    try:
        check_outputs(args)
    except ValueError as err:
        return fail_usage(args.command, str(err))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's own (empty slices, ...)
        try:
            return HANDLERS[args.command](args)
        except Exception as err:  # --debug: main prints its whole traceback under its line
            if args.debug and not isinstance(err, BrokenPipeError):  # a closed pipe: quiet
                err.debug_traceback = "".join(traceback.format_exception(err))  # type: ignore[attr-defined]
            raise


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``twin`` console script; its exit status (see the module).

    Every exception ends as one line on stderr (``twin.cli.exits.failed``), and stdout is
    flushed here, so a full device or a closed pipe is reported before Python's exit.
    """
    name, stdout = prog(argv), sys.stdout
    sys.stdout = NamedStdout(stdout)  # type: ignore[assignment]
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    interrupt = signal.signal(signal.SIGINT, on_sigint)  # a real Ctrl-C, not a controller's
    try:
        try:
            status = dispatch(argv)
        except SystemExit as stop:  # the parser: usage errors, --help
            status = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        sys.stdout.flush()
    except BaseException as err:  # the command line shows no traceback (but with --debug)
        status = failed(name, err)
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.write(getattr(err, "debug_traceback", ""))
        return status
    finally:
        sys.stdout = stdout
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, interrupt)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
