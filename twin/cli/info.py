"""``twin list`` and ``twin view``: what the twin has (arms too), and opening what it wrote."""

from __future__ import annotations

import argparse
import math
import os
import sys

from twin.cli.exits import fail_usage


def list_command(_: argparse.Namespace) -> int:
    """``twin list``: scenarios, controllers, faults and arms, one line each."""
    from twin.rig.faults import SYNTAX, catalogue
    from twin.scenarios.controllers import BUILTINS
    from twin.scenarios.registry import SCENARIOS

    width = max(len(name) for name in (*SCENARIOS, *BUILTINS))
    print("scenarios:")
    for s in SCENARIOS.values():
        valid = "any length" if s.validated_s == math.inf else f"up to {s.validated_s:g} s"
        print(
            f"  {s.name:{width}s} {s.summary} ({s.paper}; default: {', '.join(s.controllers)}; "
            f"{s.duration:g} s, validated {valid})"
        )
    print(
        "controllers (or your own: --controller module:Class / file.py:Class), "
        "[the scenarios each runs]:"
    )
    for name, b in BUILTINS.items():
        runs = [s.name for s in SCENARIOS.values() if s.kind in b.factories]
        print(f"  {name:{width}s} {b.summary} [{', '.join(runs)}]")
    print(
        f"faults (--fault {SYNTAX}, times in seconds, on for START <= t < START + DURATION, "
        "no DURATION: to the end; JOINT: a joint of the run's arm, e.g. shoulder or elbow; "
        "repeatable):"
    )
    for line in catalogue():
        print(f"  {line}")
    print(
        "arms (--arm NAME|FILE on run, export-log, replay, calibrate, sweep, score; "
        "twin arm NAME|FILE describes one, docs/arms.md):"
    )
    for line in arm_lines():
        print(f"  {line}")
    return 0


def arm_lines() -> list[str]:
    """One line per shipped arm: name, n, r, plane, its closed-loop scenarios' validated length.

    The paper's arm: the scenarios' own (above); another: its description's
    ``[validated.NAME]`` tables, "not measured" for a scenario without one.
    """
    from twin.plant.arm import arm_names, load_arm, paper_arm
    from twin.scenarios.registry import SCENARIOS

    arms = [load_arm(name) for name in arm_names()]
    width = max(len(a.name) for a in arms)
    out = []
    for a in arms:
        line = f"{a.name:{width}s} n = {a.n}, r = {a.r}, {a.plane}"
        if a != paper_arm():
            parts = []
            for s in SCENARIOS.values():
                if s.kind in ("tracking", "step"):
                    seconds, _ = s.validated_for(a)
                    valid = "not measured" if seconds == math.inf else f"up to {seconds:g} s"
                    parts.append(f"{s.name} {valid}")
            line += "; validated: " + ", ".join(parts)
        out.append(line)
    return out


def view_command(args: argparse.Namespace) -> int:
    """``twin view FILE``: the native viewer, or how to serve the web viewer."""
    import shutil
    import subprocess

    from twin.viz.recording import recording_problem

    problem = recording_problem(args.file)
    if problem is not None:
        return fail_usage("view", f"{str(args.file)!r} {problem}")
    display = sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    viewer = shutil.which("rerun")
    if display and viewer:
        return subprocess.call([viewer, str(args.file)])
    print(
        f"no display here; serve the web viewer and open the URL it prints:\n"
        f"  rerun --serve-web {args.file}"
    )
    return 0
