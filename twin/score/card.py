"""The scorecard's files: ``scorecard.json``, ``scorecard.md``, ``scorecard.png`` and the runs.

``scorecard.md`` is the table a person pastes into a report (controllers as columns,
criteria as rows, score with its 95 % Wilson interval); ``scorecard.png`` one panel per
criterion, the metric against the level per controller with the success threshold drawn;
``variants.csv`` / ``variants.jsonl`` every run, as in a sweep.  Each file is written to a
temporary name in its folder and renamed into place (:func:`twin.fileio.atomic_write`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.fileio import FOLDER_MARKERS, atomic_write, json_safe

#: Distinct colours per controller (built-ins fixed; others from the cycle).
COLORS = {"smc": "#d9541e", "ctc": "#1f6fd1", "pd": "#2e9e4f", "none": "#808080"}
CYCLE = ("#8e44ad", "#c0392b", "#16a085", "#d4ac0d", "#2c3e50")


def markdown(card: Mapping[str, Any]) -> str:
    """The scorecard as a Markdown table: criteria as rows, controllers as columns."""
    names = list(card["controllers"])
    first = card["controllers"][names[0]]["criteria"]
    lines = [
        f"Scorecard: scenario `{card['scenario']}`{' (quick)' if card['quick'] else ''}; "
        f"success: {card['success']}. Score = successes / runs [95 % Wilson interval].",
        "",
        *_plant_lines(card),
        "| criterion | " + " | ".join(names) + " |",
        "| --- | " + " | ".join("---" for _ in names) + " |",
    ]
    for crit in first:
        cells = []
        for n in names:
            c = card["controllers"][n]["criteria"][crit]
            lo, hi = c["ci"]
            cells.append(f"{c['score']:.2f} [{lo:.2f}, {hi:.2f}] ({c['runs']})")
        lines.append(f"| {crit} | " + " | ".join(cells) + " |")
    overall = " | ".join(f"**{card['controllers'][n]['overall']:.2f}**" for n in names)
    lines.append(f"| **overall** (mean) | {overall} |")
    return "\n".join(lines) + "\n"


def _plant_lines(card: Mapping[str, Any]) -> list[str]:
    """The plant file and the ``--set`` values a card's runs started from (none: no lines)."""
    out = []
    block = card.get("plant_file")
    if block:
        values = ", ".join(f"{k} = {v!r}" for k, v in block["values"].items())
        out += [
            f"Plant file `{block['path']}`: {values} (under every run; a criterion's own "
            "values override them).",
            "",
        ]
    base = card.get("base")
    if base:
        values = ", ".join(f"{k} = {v!r}" for k, v in base.items())
        out += [
            f"`--set` values: {values} (under every run, over the plant file's; a "
            "criterion's own values override them).",
            "",
        ]
    return out


def rows_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The runs as CSV (every key of every row a column, but ``trace``: variants.jsonl's)."""
    fields = list(dict.fromkeys(k for r in rows for k in r if k != "trace"))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for r in rows:
        writer.writerow({k: _cell(v) for k, v in r.items() if k != "trace"})
    return buf.getvalue()


def _cell(value: Any) -> Any:
    if isinstance(value, list):
        return " ".join(str(json_safe(v)) for v in value)
    return value


def _panels(card: Mapping[str, Any], model: bool) -> list[dict[str, Any]]:
    """Panels: (title, unit, {controller: (levels, metric, score)}) per criterion or part."""
    names = list(card["controllers"])
    first = card["controllers"][names[0]]["criteria"]
    out = []
    for crit, block in first.items():
        if model and "parts" not in block:
            continue
        keys = list(block["parts"]) if model else [None]
        for part in keys:
            series = {}
            for n in names:
                c = card["controllers"][n]["criteria"][crit]
                src = c if part is None else c["parts"][part]
                series[n] = (c["levels"], src["metric"], src["score"])
            title = crit if part is None else f"{crit}: {part}"
            out.append({"title": title, "unit": block["unit"], "series": series,
                        "log_x": crit == "encoder_counts"})  # fmt: skip
    return out


#: Tick mantissas of the panels' log axes, sparsest first: each panel takes the first set
#: that labels at least :data:`MIN_TICKS` values inside its range; the last (every digit)
#: also rounds the range out to the values around the data.
TICK_SETS = (
    (1.0,),
    (1.0, 2.0, 5.0),
    (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0),
    (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0),
)
MIN_TICKS = 4
#: The log axis's room beyond its rounded range (a marker on the edge is not cut), a factor.
PAD = 1.04


def _grid(subs: Sequence[float], lo: float, hi: float) -> list[float]:
    """Every ``m x 10^k`` (m in ``subs``) from the decade below ``lo`` to the one above ``hi``."""
    decades = range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 2)
    return sorted(float(f"{m * 10.0**k:.6g}") for k in decades for m in subs)


def log_ticks(values: Sequence[float], threshold: float) -> tuple[list[float], tuple[float, float]]:
    """A log axis's labelled ticks and limits for ``values`` and the threshold line.

    The range is that of the positive finite values and the threshold, rounded out to the
    nearest values of the finest :data:`TICK_SETS` (0.6 ... 3 for data from 0.61 to 2.95);
    the ticks are the first set with at least :data:`MIN_TICKS` in it (there: 0.6, 0.8, 1,
    1.5, 2, 3), so no panel shows a lone "1"; the limits leave :data:`PAD` beyond the range.
    """
    finite = [v for v in (*values, threshold) if math.isfinite(v) and v > 0]
    low, high = min(finite), max(finite)
    if low == high:  # only the threshold (every run failed) or one value: a decade around it
        low, high = low / 3.0, high * 3.0
    fine = _grid(TICK_SETS[-1], low, high)
    lo = max(t for t in fine if t <= low)
    hi = min(t for t in fine if t >= high)
    ticks: list[float] = []
    for subs in TICK_SETS:
        ticks = [t for t in _grid(subs, lo, hi) if lo <= t <= hi]
        if len(ticks) >= MIN_TICKS:
            break
    return ticks, (lo / PAD, hi * PAD)


def figure(card: Mapping[str, Any], *, model: bool = False) -> bytes | None:
    """The figure's PNG bytes (:func:`draw`); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig = draw(card, model=model)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def draw(card: Mapping[str, Any], *, model: bool = False) -> Any:
    """The scorecard's matplotlib figure (needs matplotlib; the caller closes it).

    ``scorecard.png``: one panel per criterion; with ``model``, ``scorecard_model.png``: one
    panel per model parameter.  Every panel has labelled ticks on both axes
    (:func:`log_ticks` on its log metric axis) and both axis labels; one legend above them
    names the controllers, the threshold and the failed-run mark.
    """
    import matplotlib.pyplot as plt

    panels = _panels(card, model)
    cols = 3 if len(panels) != 8 else 4
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.2 * rows), squeeze=False)
    for ax, panel in zip(axes.flat, panels, strict=False):
        _panel(ax, card, panel)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    what = "per model parameter" if model else "per criterion"
    fig.suptitle(
        f"twin score {card['scenario']}: {card['metric']} against the level {what}, median "
        "over seeds (log scale; panel titles: each controller's score)",
        fontsize=11,
    )
    handles, labels = _legend(card, axes.flat[0])
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), bbox_to_anchor=(0.5, 0.97),
               frameon=False, fontsize=10)  # fmt: skip
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return fig


def _legend(card: Mapping[str, Any], ax: Any) -> tuple[list[Any], list[str]]:
    """The shared legend: each controller's line, the threshold, the failed-run mark."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], color="k", ls="--", lw=0.8),
        Line2D([], [], color="k", ls="none", marker="x"),
    ]
    labels += [f"success threshold {card['threshold']:g} deg", "a failed run (no metric)"]
    return handles, labels


def _panel(ax: Any, card: Mapping[str, Any], panel: Mapping[str, Any]) -> None:
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

    scores, values = [], []
    for i, (n, (levels, metric, score)) in enumerate(panel["series"].items()):
        x = np.array(levels, dtype=float)
        y = np.array([np.nan if v is None else v for v in metric], dtype=float)
        color = COLORS.get(n, CYCLE[i % len(CYCLE)])
        ax.plot(x, y, "o-", ms=3, lw=1.4, color=color, label=n)
        scores.append(f"{n} {score:.2f}")
        values += y.tolist()
        bad = ~np.isfinite(y)
        if bad.any():  # a failed run has no metric: marked at the top of the panel
            top = np.full(bad.sum(), 0.97)
            ax.plot(x[bad], top, "x", color=color, transform=ax.get_xaxis_transform())
    ax.axhline(card["threshold"], color="k", ls="--", lw=0.8)
    ticks, limits = log_ticks(values, card["threshold"])
    ax.set_yscale("log")
    ax.set_ylim(*limits)
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_locator(NullLocator())
    if panel["log_x"]:
        ax.set_xscale("log")
        ax.set_xticks(levels)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_title(f"{panel['title']}: {', '.join(scores)}", fontsize=9.5)
    ax.set_xlabel(panel["unit"], fontsize=9)
    ax.set_ylabel(f"{card['metric']} [deg]".replace("_deg [deg]", " [deg]"), fontsize=9)
    ax.grid(True, which="major", alpha=0.3)


def write_card(out: Path, card: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Writes the scorecard's files into ``out`` (created); returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    body = json.dumps(json_safe(card), indent=2, allow_nan=False) + "\n"  # as write_json
    for name, data in (
        (FOLDER_MARKERS["scorecard"], body),
        ("scorecard.md", markdown(card)),
        ("variants.csv", rows_csv(rows)),
        ("variants.jsonl", "".join(json.dumps(json_safe(r), allow_nan=False) + "\n" for r in rows)),
        ("scorecard.png", figure(card)),
        ("scorecard_model.png", figure(card, model=True)),
    ):
        if data is None:
            continue
        atomic_write(out / name, data)
        written.append(out / name)
    return written
