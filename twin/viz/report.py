"""``twin report``: PNG figures of the twin's results in the paper's layout (Figs. 3-5, 9-16).

Needs the optional ``[report]`` extra (matplotlib); plotting only receives the runs of
:func:`twin.scenarios.reproduce.reproduce`.  Each figure is titled with the paper's figure
number and shows the twin's curves, not the paper's (which are not available as data).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.controllers.passive import LAMBDA, PHI
from twin.fileio import atomic_path
from twin.scenarios.runs import Run
from twin.viz.sweep_png import HINT

DEG = 180.0 / math.pi
STYLE = {
    "smc": dict(color="tab:red", label="sliding mode"),
    "ctc": dict(color="tab:blue", label="computed torque"),
}


def require_matplotlib() -> None:
    """Checks that matplotlib can be imported (before any work is done for a report).

    Raises:
        ImportError: One line: matplotlib is missing, and how to install it.
    """
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"twin report needs matplotlib: {HINT}") from exc


def _plt() -> Any:
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _error(run: Run) -> tuple[np.ndarray, np.ndarray]:
    log = run.result.log
    return log.t, (log.q - log.q_ref) * DEG


def _save(
    fig: Any, ax: Any, out: Path, name: str, legend: dict[str, Any] | None = None, **labels: Any
) -> Path:
    """Sets the axes' title/labels/limits, adds the legend, writes ``name``.png.

    ``legend`` holds the legend's placement (matplotlib ``legend`` keywords); by default
    matplotlib's best spot inside the axes.
    """
    ax.set(**labels)
    ax.legend(**(legend or {}))
    path = out / f"{name}.png"
    fig.tight_layout()
    with atomic_path(path) as tmp:  # a temporary name: the format is given
        fig.savefig(tmp, dpi=110, format="png")
    fig.clf()
    return path


#: The error (``e``) and torque (``u``) figures: name, title, scenario, controllers.
SERIES = (
    ("e", "fig03_sim_error_smc", "Fig. 3 (twin): tracking error, sliding mode, Sec IV",
     "paper-sim", ("smc",)),
    ("e", "fig04_sim_error_comparison", "Fig. 4 (twin): tracking error comparison, Sec IV",
     "paper-sim", ("smc", "ctc")),
    ("u", "fig05_sim_torque_comparison", "Fig. 5 (twin): control torque, Sec IV",
     "paper-sim", ("smc", "ctc")),
    ("e", "fig11_exp_error_smc", "Fig. 11 (twin): tracking error, sliding mode, Sec V.C",
     "tracking", ("smc",)),
    ("u", "fig12_exp_torque_smc", "Fig. 12 (twin): control signal, sliding mode, Sec V.C",
     "tracking", ("smc",)),
    ("e", "fig13_exp_error_comparison", "Fig. 13 (twin): tracking error comparison, Sec V.C",
     "tracking", ("smc", "ctc")),
    ("u", "fig14_exp_torque_comparison", "Fig. 14 (twin): control signal comparison",
     "tracking", ("smc", "ctc")),
)  # fmt: skip


def _figure(plt: Any) -> tuple[Any, Any]:
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.grid(alpha=0.3)
    return fig, ax


def _series(plt: Any, runs: dict[str, dict[str, Run]], out: Path, spec: tuple) -> Path:
    """One error or torque figure of :data:`SERIES`."""
    what, name, title, scenario, ctrls = spec
    fig, ax = _figure(plt)
    for c in ctrls:
        if what == "e":
            ax.plot(*_error(runs[scenario][c]), lw=1.2, **STYLE[c])
        else:
            log = runs[scenario][c].result.log
            ax.plot(log.t, log.u_applied, lw=0.8, **STYLE[c])
    ylabel = "tracking error q - q_d [deg]" if what == "e" else "shoulder torque [N m]"
    return _save(fig, ax, out, name, title=title, xlabel="time [s]", ylabel=ylabel)


def _step_figures(plt: Any, runs: dict[str, dict[str, Run]], out: Path) -> list[Path]:
    """Fig. 9 (step response) and Fig. 10 (its phase portrait with s = +-Phi)."""
    step = runs["step"]["smc"].result.log
    fig, ax = _figure(plt)
    ax.plot(step.t, step.q * DEG, color="tab:red", label="q (true)")
    ax.plot(step.t, step.q_ref * DEG, color="k", lw=0.8, ls="--", label="q_d = 60 deg")
    paths = [
        _save(fig, ax, out, "fig09_step_response",
              title="Fig. 9 (twin): 60 deg step, sliding mode, realistic sensors",
              xlabel="time [s]", ylabel="elbow angle [deg]")
    ]  # fmt: skip
    fig, ax = _figure(plt)
    q_star = float(step.q_ref[0])
    ax.plot(step.q, step.qd, color="tab:red", lw=1.0, label="trajectory")
    xs = np.linspace(step.q.min() - 0.05, q_star + 0.3, 2)
    for sign in (1, -1):
        ax.plot(xs, -LAMBDA * (xs - q_star) + sign * PHI, "k--", lw=0.8)
    ax.plot([q_star], [0.0], "go", label="target (pi/3, 0)")
    reach = runs["step"]["smc"].metrics["reach_time_s"]
    if reach is not None:
        k = int(np.searchsorted(step.t, reach))  # reach is one of the log's sample times
        ax.plot(step.q[k], step.qd[k], "ks", ms=4, label=f"enters layer at {reach:.3f} s")
    ylim = (min(step.qd.min(), -PHI) - 0.5, max(step.qd.max(), PHI) + 0.5)
    paths.append(
        _save(fig, ax, out, "fig10_phase_portrait",
              title="Fig. 10 (twin): phase portrait of the step, s = +-Phi dashed",
              xlabel="q [rad]", ylabel="q' [rad/s]", ylim=ylim)
    )  # fmt: skip
    return paths


def _payload_figures(plt: Any, runs: dict[str, dict[str, Run]], out: Path) -> list[Path]:
    """Fig. 15 (error with payload) and Fig. 16 (error change, SMC vs CTC)."""
    fig, ax = _figure(plt)
    smc = runs["payload"]["smc"]
    ax.plot(*_error(smc), color="tab:red", label="+108 % payload")
    t, e = smc.nominal.log.t, (smc.nominal.log.q - smc.nominal.log.q_ref) * DEG
    ax.plot(t, e, color="tab:red", lw=0.8, ls="--", label="nominal")
    paths = [
        _save(fig, ax, out, "fig15_payload_error_smc",
              title="Fig. 15 (twin): tracking error with increased payload, sliding mode",
              xlabel="time [s]", ylabel="tracking error q - q_d [deg]")
    ]  # fmt: skip
    fig, ax = _figure(plt)
    for c in ("smc", "ctc"):
        run = runs["payload"][c]
        n = min(run.result.log.length, run.nominal.log.length)
        change = _error(run)[1][:n] - (run.nominal.log.q - run.nominal.log.q_ref)[:n] * DEG
        label = f"{STYLE[c]['label']} (RMS {run.metrics['error_change_deg']:.3f} deg)"
        ax.plot(run.result.log.t[:n], change, lw=1.0, **{**STYLE[c], "label": label})
    below = dict(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    y_label = r"$(q - q_d)_{\rm payload} - (q - q_d)_{\rm nominal}$ [deg]"
    paths.append(  # the curves fill the axes: the legend goes below them
        _save(fig, ax, out, "fig16_payload_error_change", legend=below,
              title="Fig. 16 (twin): error change with increased payload",
              xlabel="time [s]", ylabel=y_label)
    )  # fmt: skip
    return paths


def write_report(runs: dict[str, dict[str, Run]], out: Path) -> list[Path]:
    """Writes the figures into ``out`` (created if missing) and returns their paths."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    paths = [_series(plt, runs, out, spec) for spec in SERIES]
    paths += _step_figures(plt, runs, out) + _payload_figures(plt, runs, out)
    plt.close("all")
    return sorted(paths)
