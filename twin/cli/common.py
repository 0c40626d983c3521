"""What several ``twin`` commands share: the run's values from ``--plant`` and ``--set``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any


def plant_values(args: argparse.Namespace) -> dict[str, float | int] | None:
    """The ``--plant`` file's values (read once, then kept on ``args``); None without one.

    Raises:
        ValueError: The file is not a plant file (one line naming it and the key).
    """
    path = getattr(args, "plant", None)
    if path is None:
        return None
    if getattr(args, "plant_values", None) is None:
        from twin.scenarios.plant_file import read_plant

        args.plant_values = read_plant(path)
    return args.plant_values


def plant_record(args: argparse.Namespace) -> dict[str, object] | None:
    """``{"path", "values"}`` of the ``--plant`` file for a JSON output; None without one."""
    values = plant_values(args)
    return None if values is None else {"path": str(args.plant), "values": dict(values)}


def set_values(args: argparse.Namespace) -> dict[str, object]:
    """The ``--set NAME=VALUE`` values (and ``twin run --payload-mass``), parsed and checked.

    The one parser of ``--set`` for every command (``twin.cli.parser.set_option``): each
    value is read as ``twin.scenarios.parameters.parse_param`` reads it and judged by
    ``check``; a name given twice is refused.

    Raises:
        ValueError: A bad ``--set`` (one line naming it).
    """
    from twin.scenarios.parameters import check, parse_param

    values: dict[str, object] = {}
    for item in args.set:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        if name in values:
            raise ValueError(f"--set {name} is given twice")
        try:
            values[name] = parse_param(name, text)
        except ValueError as err:
            raise ValueError(f"--set {name}: {err}") from None
        check(name, values[name])
    if getattr(args, "payload_mass", None) is not None:
        if "payload_mass" in values:
            raise ValueError("give the payload mass once (--payload-mass or --set payload_mass)")
        values["payload_mass"] = args.payload_mass
    return values


def run_values(args: argparse.Namespace) -> dict[str, object]:
    """The run's parameter values: the ``--plant`` file's under :func:`set_values`.

    ``--set`` (and ``twin run --payload-mass``) override a value of the plant file, silently.

    Raises:
        ValueError: A bad ``--set`` or plant file (one line).
    """
    values = set_values(args)
    plant = plant_values(args)
    return {**plant, **values} if plant else values


def run_targets(args: argparse.Namespace, arm: Any = None) -> dict[str, float]:
    """The final targets [rad] by joint name of ``--target JOINT=DEG`` and its aliases.

    ``--target-elbow`` / ``--target-shoulder`` are ``--target elbow=`` / ``--target
    shoulder=``.  Joints not given keep the scenario's defaults.

    Raises:
        ValueError: An unknown joint, or one joint given twice (one line).
    """
    from twin.plant.arm import paper_arm

    arm = arm or paper_arm()  # the run's arm: its joints' names
    aliases = [("elbow", args.target_elbow), ("shoulder", args.target_shoulder)]
    given = [*args.target, *((n, v) for n, v in aliases if v is not None)]
    found: dict[str, float] = {}
    for name, value in given:
        if name not in arm.names:
            raise ValueError(
                f"--target {name}: unknown joint; the arm {arm.name!r} has {', '.join(arm.names)}"
            )
        if name in found:
            raise ValueError(f"--target {name} is given twice (--target-{name} is the same)")
        found[name] = value
    return found


def warn_idle_faults(
    command: str,
    scenario: str,
    faults: Sequence[object],
    values: Mapping[str, object],
    duration: float | None,
) -> None:
    """One warning line on stderr per fault that can never act in the run's window.

    Bad faults are left to the run, which refuses them with its own line.
    """
    from twin.rig.faults import never_acting
    from twin.scenarios.parameters import run_faults
    from twin.scenarios.registry import get_scenario

    known = get_scenario(scenario)
    try:
        mine = run_faults(faults, values)  # type: ignore[arg-type]
    except ValueError:
        return
    span = known.duration if duration is None else duration
    for line in never_acting(mine, span, known.plant_config().sample_rate_hz):
        print(f"twin {command}: warning: {line}", file=sys.stderr)
