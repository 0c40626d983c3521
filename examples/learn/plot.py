"""The training curves of ``train.py``'s weight files as one PNG (matplotlib, ``[report]``).

Usage (from the repository)::

    python examples/learn/plot.py examples/learn/randomized.npz examples/learn/nominal.npz
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> None:
    """Reads the curves, draws the mean policy's return per iteration against wall time."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", type=Path, help="weight files of train.py")
    p.add_argument("--out", type=Path, default=Path("docs/figures/learning_curve.png"))
    args = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")  # files only
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for path in args.files:
        with np.load(path) as f:
            curve, settings = f["curve"], json.loads(str(f["settings"]))
        if curve.shape[1] == 4:  # one phase: every episode of the settings' length
            curve = np.column_stack([curve, np.full(len(curve), settings["duration"])])
        length = curve[:, 4]  # each iteration's episode length [s]
        rms = np.sqrt(np.maximum(-curve[:, 1], 1e-9) / (0.01 * length * 2900))
        lengths = " then ".join(f"{x:g}" for x in dict.fromkeys(length))
        (line,) = ax.semilogy(
            curve[:, 2] / 60, rms, "o-", label=f"{path.stem} ({lengths} s episodes)"
        )
        for k in np.flatnonzero(np.diff(length)) + 1:  # a phase with longer episodes starts
            ax.axvline(curve[k, 2] / 60, color=line.get_color(), linestyle=":", alpha=0.7)
    ax.set_xlabel("wall time [min] (2 cores, shared)")
    ax.set_ylabel("mean policy's RMS error [deg] (from its return)")
    ax.set_title("CEM of a linear policy on twin/Tracking-v0 (a population per iteration)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
