"""Draws each shipped arm at its zero pose from its description: docs/figures/arm_<name>.png.

Only the description is read (``twin.plant.arm``, no MuJoCo): links as bars of their
lengths along x, each centre of mass, tip masses, the payload, every joint with its name,
kind and brake, the stops' range, and the plane's gravity.  The figures are in docs/arms.md.

Usage: python scripts/arm_figures.py [OUT_DIR]   (default docs/figures)
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from twin.plant.arm import Arm, arm_names, load_arm

ROOT = Path(__file__).resolve().parents[1]


def _label(arm: Arm, i: int) -> str:
    joint = arm.joints[i]
    if joint.is_motor:
        role = "z" if i in arm.steer_index else "q_act"
        what = f"motor ({role})"
    else:
        what = "passive + brake" if joint.has_brake else "passive, free"
    stops = (
        "no stops"
        if joint.range is None
        else f"[{math.degrees(joint.range[0]):.0f}, {math.degrees(joint.range[1]):.0f}] deg"
    )
    return f"{joint.name}\n{what}\n{stops}"


def draw(arm: Arm, path: Path) -> None:
    """Writes the PNG of one arm at its zero pose (all joints at 0)."""
    fig, ax = plt.subplots(figsize=(8.0, 3.2), dpi=100)
    x = 0.0
    for i, (joint, link) in enumerate(zip(arm.joints, arm.links, strict=True)):
        ax.plot([x, x + link.length], [0, 0], color="0.55", lw=7, solid_capstyle="round")
        ax.plot(x + link.com, 0, "k+", ms=9)
        marker = ("s", "tab:blue") if joint.is_motor else ("o", "tab:red")
        ax.plot(x, 0, marker[0], color=marker[1], ms=13, mec="k", zorder=3)
        ax.annotate(
            _label(arm, i), (x, 0), (x, 0.09 if i % 2 == 0 else -0.09), ha="center",
            va="bottom" if i % 2 == 0 else "top", fontsize=8,
        )  # fmt: skip
        ax.text(x + link.length / 2, 0.025, f"link{i + 1}: {link.mass:g} kg", ha="center",
                fontsize=7)  # fmt: skip
        x += link.length
        if link.tip_mass > 0:
            ax.plot(x, 0, "o", color="0.3", ms=24, alpha=0.35, zorder=2)
            ax.text(x, -0.045, f"tip {link.tip_mass:g} kg", ha="center", va="top", fontsize=7)
        if link.payload:
            ax.plot(x, 0, "o", color="gold", ms=9, mec="k", zorder=3)
            ax.annotate("payload", (x, 0), (x + 0.03, 0.03), fontsize=8)
    gravity = (
        "gravity 9.81 m/s^2 toward -y (in the plane)"
        if arm.plane == "vertical"
        else "horizontal: gravity normal to the plane"
    )
    if arm.plane == "vertical":
        ax.annotate("", (x + 0.08, -0.12), (x + 0.08, 0.0), arrowprops={"arrowstyle": "->"})
        ax.text(x + 0.1, -0.06, "g", fontsize=9)
    ax.set_title(
        f"{arm.name}: n = {arm.n}, r = {arm.r}, {gravity}\n"
        "square: motor, circle: passive, +: centre of mass, grey disc: tip mass",
        fontsize=8,
    )
    ax.set_xlim(-0.15, x + 0.25)
    ax.set_ylim(-0.3, 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (zero pose)")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    """Draws every shipped arm into OUT_DIR (default docs/figures)."""
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "figures"
    for name in arm_names():
        path = out / f"arm_{name}.png"
        draw(load_arm(name), path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
