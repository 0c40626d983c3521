"""The scorecard's files: ``scorecard.json``, ``scorecard.md``, ``scorecard.png`` and the runs.

``scorecard.md`` is the table a person pastes into a report (controllers as columns,
criteria as rows, score with its 95 % Wilson interval); ``scorecard.png`` one panel per
criterion, the metric against the level per controller with the success threshold drawn;
``variants.csv`` / ``variants.jsonl`` every run, as in a sweep.  Each file is written to a
temporary name in its folder and renamed into place.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Distinct colours per controller (built-ins fixed; others from the cycle).
COLORS = {"smc": "#d9541e", "ctc": "#1f6fd1", "pd": "#2e9e4f", "none": "#808080"}
CYCLE = ("#8e44ad", "#c0392b", "#16a085", "#d4ac0d", "#2c3e50")


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_atomic(path: Path, data: str | bytes) -> None:
    """Writes ``data`` to ``path`` through a temporary file in the same folder."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    mode = "wb" if isinstance(data, bytes) else "w"
    try:
        with open(tmp, mode) as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def markdown(card: Mapping[str, Any]) -> str:
    """The scorecard as a Markdown table: criteria as rows, controllers as columns."""
    names = list(card["controllers"])
    first = card["controllers"][names[0]]["criteria"]
    lines = [
        f"Scorecard: scenario `{card['scenario']}`{' (quick)' if card['quick'] else ''}; "
        f"success: {card['success']}. Score = successes / runs [95 % Wilson interval].",
        "",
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


def rows_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The runs as CSV (every key of every row a column)."""
    fields = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for r in rows:
        writer.writerow({k: _cell(v) for k, v in r.items()})
    return buf.getvalue()


def _cell(value: Any) -> Any:
    if isinstance(value, list):
        return " ".join(str(_clean(v)) for v in value)
    return value


def figure(card: Mapping[str, Any]) -> bytes | None:
    """``scorecard.png``: one panel per criterion; None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    names = list(card["controllers"])
    crits = list(card["controllers"][names[0]]["criteria"])
    cols = 3
    rows = math.ceil(len(crits) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.1 * rows), squeeze=False)
    for ax, crit in zip(axes.flat, crits, strict=False):
        _panel(ax, card, names, crit)
    for ax in list(axes.flat)[len(crits) :]:
        ax.set_visible(False)
    fig.suptitle(
        f"twin score {card['scenario']}: {card['metric']} vs perturbation level "
        f"(dashed: success threshold {card['threshold']:g} deg; x: failed run)",
        fontsize=11,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _panel(ax: Any, card: Mapping[str, Any], names: Sequence[str], crit: str) -> None:
    block0 = card["controllers"][names[0]]["criteria"][crit]
    for i, n in enumerate(names):
        c = card["controllers"][n]["criteria"][crit]
        x = np.array(c["levels"], dtype=float)
        y = np.array([np.nan if v is None else v for v in c["metric"]], dtype=float)
        color = COLORS.get(n, CYCLE[i % len(CYCLE)])
        ax.plot(x, y, "o-", ms=3, lw=1.4, color=color, label=f"{n} {c['score']:.2f}")
        bad = ~np.isfinite(y)
        if bad.any():  # a failed run has no metric: marked at the top of the panel
            ax.plot(
                x[bad],
                np.full(bad.sum(), 1.0),
                "x",
                color=color,
                transform=ax.get_xaxis_transform(),
            )
    ax.axhline(card["threshold"], color="k", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_title(f"{crit}", fontsize=10)
    ax.set_xlabel(f"{block0['unit']}", fontsize=9)
    ax.set_ylabel(f"{card['metric']}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, title="score", title_fontsize=8, loc="best")


def write_card(out: Path, card: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Writes the scorecard's files into ``out`` (created); returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    body = json.dumps(_clean(card), indent=2, allow_nan=False) + "\n"
    for name, data in (
        ("scorecard.json", body),
        ("scorecard.md", markdown(card)),
        ("variants.csv", rows_csv(rows)),
        ("variants.jsonl", "".join(json.dumps(_clean(r), allow_nan=False) + "\n" for r in rows)),
        ("scorecard.png", figure(card)),
    ):
        if data is None:
            continue
        write_atomic(out / name, data)
        written.append(out / name)
    return written
