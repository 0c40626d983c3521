"""``twin arm NAME|FILE``: an arm description, checked, summarised and generated (docs/arms.md)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from twin.cli.exits import fail_usage


def arm_command(args: argparse.Namespace) -> int:
    """``twin arm``: prints the arm, writes ``--mjcf`` and ``--json``; 2 on a refused file."""
    from twin.cli.output import print_wrote
    from twin.fileio import atomic_write, write_json
    from twin.plant.arm import load_arm
    from twin.plant.generate import arm_model, arm_xml

    try:
        arm = load_arm(args.arm)
        model = arm_model(arm)
    except ValueError as err:
        return fail_usage("arm", str(err))
    body = arm_body(arm, model)
    print("\n".join(arm_lines(body)))
    if args.mjcf is not None:
        atomic_write(args.mjcf, arm_xml(arm, str(args.mjcf)))
        print_wrote([str(args.mjcf)])
    if args.json is not None:
        write_json(args.json, body | {"mjcf": None if args.mjcf is None else str(args.mjcf)})
    return 0


def _joint(arm: Any, i: int) -> dict[str, Any]:
    joint = arm.joints[i]
    out: dict[str, Any] = {
        "name": joint.name,
        "kind": joint.kind,
        "range_deg": None if joint.range is None else [math.degrees(x) for x in joint.range],
        "encoder_counts": joint.encoder_counts,
    }
    if joint.is_motor:
        out |= {
            "motor": joint.motor_name,
            "gear": joint.gear,
            "rated_torque": joint.rated_torque,
            "dac_bits": joint.dac_bits,
            "tach_resolution": joint.tach_resolution,
            "friction_coulomb": joint.friction_coulomb,
            "friction_viscous": joint.friction_viscous,
        }
    else:
        out["brake"] = None
        if joint.has_brake:
            out["brake"] = {
                "name": joint.brake_name,
                "holding_torque": joint.brake_holding_torque,
                "kinetic_ratio": joint.brake_kinetic_ratio,
                "engage_latency": joint.brake_engage_latency,
                "release_latency": joint.brake_release_latency,
            }
    return out


def arm_body(arm: Any, model: Any) -> dict[str, Any]:
    """The JSON document of ``twin arm``: the arm, its partition and H21's scan.

    Args:
        arm: The description (``twin.plant.arm.Arm``).
        model: Its compiled model (``twin.plant.generate.arm_model``).
    """
    import numpy as np

    from twin.plant.generate import H21_SINGULAR, h21_scan, h21_sigma, scan_axes

    start, norm = (float(x) for x in h21_sigma(arm, np.zeros(arm.n)))
    sigma, where = h21_scan(arm)
    names = arm.names
    return {
        "arm": arm.name,
        "file": None if arm.source is None else str(arm.source),
        "sha256": arm.sha256,
        "plane": arm.plane,
        "n": arm.n,
        "r": arm.r,
        "partition": {
            "z": [names[i] for i in arm.steer_index],
            "q_act": [names[i] for i in arm.act_index],
            "q_pas": [names[i] for i in arm.passive_index],
        },
        "joints": [_joint(arm, i) for i in range(arm.n)],
        "links": [
            {
                "body": f"link{i + 1}",
                "mass": link.mass,
                "length": link.length,
                "com": link.com,
                "inertia": link.inertia,
                "tip_mass": link.tip_mass,
                "payload": link.payload,
            }
            for i, link in enumerate(arm.links)
        ],
        "total_mass": float(sum(model.body_mass)),
        "h21": {
            "start": start,
            "mass_matrix_norm": norm,
            "threshold": H21_SINGULAR * norm,
            "min": sigma,
            "at_deg": {  # None: the minimum does not depend on that joint
                n: None if np.isnan(q) else float(np.degrees(q))
                for n, q in zip(names[1:], where[1:], strict=True)
            },
            "grid": [len(axis) for axis in scan_axes(arm)],
            "singular_in_ranges": sigma < H21_SINGULAR * norm,
        },
    }


def _range(joint: dict[str, Any]) -> str:
    low_high = joint["range_deg"]
    return "no stops" if low_high is None else f"range [{low_high[0]:g}, {low_high[1]:g}] deg"


def _joint_line(joint: dict[str, Any]) -> str:
    if joint["kind"] == "motor":
        what = (
            f"motor {joint['motor']!r}: gear {joint['gear']:g}, rated {joint['rated_torque']:g} "
            f"N m, friction {joint['friction_coulomb']:g} N m + {joint['friction_viscous']:g} "
            "N m s/rad"
        )
    elif joint["brake"] is None:
        what = "passive, no brake"
    else:
        brake = joint["brake"]
        what = (
            f"passive, brake {brake['name']!r}: holds {brake['holding_torque']:g} N m "
            f"(kinetic x{brake['kinetic_ratio']:g})"
        )
    return f"  {joint['name']}: {what}; {_range(joint)}; {joint['encoder_counts']} counts/rev"


def arm_lines(body: dict[str, Any]) -> list[str]:
    """The text ``twin arm`` prints, from its JSON document (:func:`arm_body`)."""
    part = body["partition"]
    h21 = body["h21"]
    at = ", ".join(
        f"{n} = any" if q is None else f"{n} = {q:.1f} deg" for n, q in h21["at_deg"].items()
    )
    lines = [
        f"arm {body['arm']} ({body['file']}, sha256 {body['sha256'][:12]})",
        f"n = {body['n']} joints, r = {body['r']} motors, {body['plane']} plane",
        "partition (eq. 2): z = {}; q_act = {}; q_pas = {}".format(
            *(", ".join(part[k]) or "-" for k in ("z", "q_act", "q_pas"))
        ),
        "joints (base outwards):",
        *(_joint_line(j) for j in body["joints"]),
        "links:",
    ]
    for link in body["links"]:
        tip = f", tip mass {link['tip_mass']:g} kg" if link["tip_mass"] else ""
        lines.append(
            f"  {link['body']}: {link['mass']:g} kg, length {link['length']:g} m, com "
            f"{link['com']:g} m, inertia {link['inertia']:g} kg m^2{tip}"
            + (", payload at its tip" if link["payload"] else "")
        )
    grid = " x ".join(str(k) for k in h21["grid"])
    lines += [
        f"total mass {body['total_mass']:g} kg",
        f"H21 smallest singular value: {h21['start']:.4g} kg m^2 at the start state; "
        f"minimum over the ranges {h21['min']:.4g} kg m^2 at {at} (grid {grid}; "
        f"singular below {h21['threshold']:.3g})"
        + (
            ": singular inside the ranges, the passive joints cannot be steered there"
            if h21["singular_in_ranges"]
            else ""
        ),
    ]
    return lines
