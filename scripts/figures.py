"""Regenerates the figures in docs/figures from the current code, and checks that they are current.

Usage (from the repository, with the ``[report]`` extra)::

    python scripts/figures.py              # every figure this script draws (minutes)
    python scripts/figures.py sweeps arms  # only these recipes (names: --list)
    python scripts/figures.py --check      # exit 1, naming each figure that is not current
    python scripts/figures.py --list       # the recipes, their figures and commands

Exit status: 0 done (or every figure current); 1 a figure is not current (``--check``), or
a recipe's command failed (one line; that recipe's figures are left as they were); 2 bad
usage (an unknown recipe, a screenshot recipe named without a tool).

Each recipe runs the command the docs give for its figures (``twin report``, the sweeps of
docs/sweeps.md, ``twin score``, ``scripts/arm_figures.py``, ``examples/learn/plot.py``)
into a temporary folder, copies the PNGs into docs/figures and records in
``docs/figures/manifest.json``, per figure: the PNG's SHA-256, the digest of the code that
draws it (its drawing modules and scripts) and the digest of the data it is drawn from:
the simulation's results as pinned to the bit (``tests/pins/digests.json``: a change to
any simulated result changes it, ``tests/test_pinned.py``), or the input files it reads
(the arm descriptions, the training curves).

A figure is current when its PNG, its code's digest and its data's digest all equal the
manifest's: ``--check`` (and ``tests/test_figures.py``) recompute the three in well under
a second, without drawing anything.  So a change to a drawing module, to a simulated
result or to a PNG by hand is caught, and the fix is to run this script.

The screenshots of the Rerun viewer (``recording_*.png``, ``replay_recording.png``) are
made the same way: the recipe writes the recording with the command the docs give
(``twin run ... --rrd``, ``twin replay ... --rrd``), then a screenshot tool opens it in
the viewer and saves what a person sees at 1600 x 900.  The tool is any command
``TOOL FILE.rrd OUT.png`` (``--screenshot TOOL`` or the environment's
``TWIN_SCREENSHOT``; this project's machines have ``../shared/tools/rrd-screenshot.sh``,
Rerun's web viewer in headless Chromium).  Without one, those recipes are skipped with a
line saying so.  A screenshot's PNG is not reproducible to the bit (the viewer draws in
software, its fonts and timing), so its check is the same three digests: the PNG is the
one recorded, its recording code and its data unchanged.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from twin.fileio import atomic_write
from twin.plant.arm import arm_names

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
MANIFEST = FIGURES / "manifest.json"
PINS = ROOT / "tests" / "pins" / "digests.json"
TWIN = [sys.executable, "-m", "twin"]

#: The sweeps of docs/sweeps.md "Pictures" and the PNG each figure is.
SWEEPS = {
    "sweep_line.png": (
        ["payload", "--grid", "payload_mass=0,0.5,0.9,1.3,1.8"],
        "sweep_error_change_deg.png",
    ),
    "sweep_heatmap.png": (
        ["tracking", "--grid", "friction_coulomb=0,2,4", "--grid", "ctrl.kd=10,20,40"],
        "sweep_rms_error_deg.png",
    ),
    "sweep_mc.png": (
        ["payload", "--samples", "30", "--range", "payload_mass=0:1.5"],
        "sweep_error_change_deg.png",
    ),
}
#: The recordings the docs show: figure -> (the ``twin`` command that writes it, less its
#: ``--rrd FILE``; the tab it opens on, None for the first).  A tab other than the first
#: is the Python API's (``twin.cli.output.write_rrd(..., tab=...)``): a person clicks it.
RECORDINGS = {
    "recording_tracking.png": (["run", "tracking"], None),
    "recording_step.png": (["run", "step"], None),
    "recording_step_phase.png": (["run", "step"], "sliding mode"),
    "recording_position.png": (["run", "position"], None),
    "recording_planar-3r.png": (
        ["run", "tracking", "--arm", "planar-3r", "--controller", "smc"],
        None,
    ),
    "recording_planar-4r.png": (["run", "brake-catch", "--arm", "planar-4r"], None),
}
#: The shipped arms (``models/*.toml``): each has its picture.
ARMS = tuple(arm_names())
#: The screenshot tool's environment variable (a command ``TOOL FILE.rrd OUT.png``).
SCREENSHOT_ENV = "TWIN_SCREENSHOT"
#: Writes the recording of a ``twin run`` opened on another tab: argv scenario, tab, path.
TAB_RECORDING = (
    "import sys; from pathlib import Path; from twin.cli.output import write_rrd; "
    "from twin.scenarios.runs import run_scenario; "
    "write_rrd(Path(sys.argv[3]), run_scenario(sys.argv[1]), tab=sys.argv[2])"
)
#: Writes the locked-elbow rig log of docs/calibration.md (tests/calibration_logs.py).
BRAKE_LOG = (
    "import sys; sys.path.insert(0, 'tests'); from calibration_logs import brake_log; "
    "from twin.rig.logs import write_log; write_log(sys.argv[1], brake_log())"
)
REPORT = [
    "fig03_sim_error_smc.png",
    "fig04_sim_error_comparison.png",
    "fig05_sim_torque_comparison.png",
    "fig09_step_response.png",
    "fig10_phase_portrait.png",
    "fig11_exp_error_smc.png",
    "fig12_exp_torque_smc.png",
    "fig13_exp_error_comparison.png",
    "fig14_exp_torque_comparison.png",
    "fig15_payload_error_smc.png",
    "fig16_payload_error_change.png",
]
SIM = "simulation"  # the data of a figure drawn from simulated runs: the pinned results
#: The pinned simulation outputs (tests/pins/digests.json) a figure's runs stand on, as
#: name prefixes: the paper's scenarios' logs for every figure drawn from runs (the same
#: engine, rig and controllers make them), and the figure's own kind where one is pinned.
#: A re-pin of another file (a rig log's metadata, say) leaves the figure current.
PAPER_RUNS = ("reproduce/",)


@dataclasses.dataclass(frozen=True)
class Recipe:
    """How figures are made.

    Attributes:
        name: The recipe's name (``--list``).
        figures: The PNGs in docs/figures it makes.
        how: The command(s), as the docs give them.
        code: The files that draw them (repository paths; folders: every ``.py`` in them).
        data: ``simulation`` (the pinned results) and/or input files (repository paths).
        screenshot: A screenshot of the Rerun viewer: needs the screenshot tool.
        pins: With ``simulation``: the prefixes of the pinned files it stands on.
    """

    name: str
    figures: tuple[str, ...]
    how: str
    code: tuple[str, ...]
    data: tuple[str, ...] = (SIM,)
    screenshot: bool = False
    pins: tuple[str, ...] = PAPER_RUNS


RECIPES = (
    Recipe(
        "report",
        tuple(REPORT),
        "twin report --out DIR",
        ("twin/viz/report.py",),
    ),
    Recipe(
        "sweeps",
        tuple(SWEEPS),
        "; ".join(f"twin sweep {' '.join(a)} --out DIR ({png})" for a, png in SWEEPS.values()),
        ("twin/viz/sweep_png.py", "twin/viz/sweep_data.py", "twin/viz/colors.py"),
        pins=(*PAPER_RUNS, "sweep/"),
    ),
    Recipe(
        "scorecard",
        ("scorecard_tracking.png", "scorecard_tracking_model.png"),
        "twin score --out DIR (scorecard.png, scorecard_model.png)",
        ("twin/score/card.py",),
        pins=(*PAPER_RUNS, "score/"),
    ),
    Recipe(
        "arms",
        tuple(f"arm_{name}.png" for name in ARMS),  # scripts/arm_figures.py draws each
        "python scripts/arm_figures.py DIR",
        ("scripts/arm_figures.py", "twin/plant/arm.py"),
        tuple(f"models/{name}.toml" for name in ARMS),
    ),
    Recipe(
        "learning",
        ("learning_curve.png",),
        "python examples/learn/plot.py examples/learn/randomized.npz "
        "examples/learn/nominal.npz --out DIR/learning_curve.png",
        ("examples/learn/plot.py",),
        ("examples/learn/randomized.npz", "examples/learn/nominal.npz"),
    ),
    Recipe(
        "recordings",
        tuple(RECORDINGS),
        "; ".join(
            f"twin {' '.join(a)} --rrd FILE" + (f" (tab {tab!r})" if tab else "")
            for a, tab in RECORDINGS.values()
        )
        + "; then TOOL FILE OUT.png (1600 x 900)",
        (
            "twin/viz/recording.py",
            "twin/viz/arm_recording.py",
            "twin/viz/streams.py",
            "twin/viz/colors.py",
            "twin/cli/output.py",
        ),
        (SIM, "models/planar-3r.toml", "models/planar-4r.toml"),
        screenshot=True,
    ),
    Recipe(
        "replay",
        ("replay_recording.png",),
        "brake.csv of tests/calibration_logs.py; twin replay brake.csv --rrd FILE; "
        "then TOOL FILE OUT.png (1600 x 900)",
        ("twin/viz/replay_recording.py", "twin/viz/streams.py", "twin/viz/colors.py"),
        (SIM, "tests/calibration_logs.py"),
        screenshot=True,
    ),
)


def sha256(data: bytes) -> str:
    """The hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _files(paths: Sequence[str]) -> list[Path]:
    out = []
    for p in paths:
        path = ROOT / p
        out += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return out


def code_digest(recipe: Recipe) -> str:
    """The digest of the files that draw the recipe's figures (names and bytes)."""
    h = hashlib.sha256()
    for path in _files(recipe.code):
        name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name
        h.update(str(name).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def data_digest(recipe: Recipe) -> str:
    """The digest of the data the figures are drawn from (the pinned results, input files)."""
    h = hashlib.sha256()
    for item in recipe.data:
        if item == SIM:  # the pinned outputs it stands on, not when or where they were checked
            files = json.loads(PINS.read_text())["files"]
            mine = {k: v for k, v in files.items() if k.startswith(recipe.pins)}
            h.update(json.dumps(mine, sort_keys=True).encode())
        else:
            h.update(item.encode() + b"\0" + (ROOT / item).read_bytes() + b"\0")
    return h.hexdigest()


def entry(recipe: Recipe, name: str) -> dict[str, object]:
    """The manifest's entry of figure ``name`` as it is now."""
    return {
        "recipe": recipe.name,
        "png_sha256": sha256((FIGURES / name).read_bytes()),
        "code": code_digest(recipe),
        "data": data_digest(recipe),
        "how": recipe.how,
        "screenshot": recipe.screenshot,
    }


def read_manifest() -> dict[str, dict[str, object]]:
    """The manifest's figures (empty if there is none)."""
    if not MANIFEST.exists():
        return {}
    return json.loads(MANIFEST.read_text())["figures"]


def write_manifest(figures: dict[str, dict[str, object]]) -> None:
    """Writes the manifest, figures in name order."""
    body = {
        "about": "python scripts/figures.py regenerates these; --check tests them",
        "figures": dict(sorted(figures.items())),
    }
    atomic_write(MANIFEST, json.dumps(body, indent=1) + "\n")


def stale() -> list[str]:
    """Each figure that is not current, with why (empty: all are current)."""
    manifest = read_manifest()
    known = {name: r for r in RECIPES for name in r.figures}
    problems = []
    for path in sorted(FIGURES.glob("*.png")):
        if path.name not in known:
            problems.append(f"{path.name}: made by no recipe of scripts/figures.py")
    for name, recipe in known.items():
        if not (FIGURES / name).exists():
            problems.append(f"{name}: missing (python scripts/figures.py {recipe.name})")
            continue
        old, now = manifest.get(name), entry(recipe, name)
        tool = " --screenshot TOOL" if recipe.screenshot else ""
        fix = f"python scripts/figures.py {recipe.name}{tool}"
        if old is None:
            problems.append(f"{name}: not in docs/figures/manifest.json ({fix})")
            continue
        for key, what in (
            ("png_sha256", "the PNG is not the one drawn"),
            ("code", "its drawing code changed"),
            ("data", "the data it is drawn from changed"),
        ):
            if old.get(key) != now[key]:
                problems.append(f"{name}: {what} ({fix})")
    return problems


def _run(argv: Sequence[str]) -> None:
    print("$", " ".join(str(a) for a in argv), flush=True)
    subprocess.run([str(a) for a in argv], check=True, cwd=ROOT)


def shoot(tool: Sequence[str], rrd: Path, png: Path) -> Path:
    """The screenshot of recording ``rrd`` (``TOOL FILE.rrd OUT.png``): ``png``."""
    _run([*tool, rrd, png])
    return png


def recordings(tool: Sequence[str], tmp: Path) -> dict[str, Path]:
    """The ``recordings`` recipe: each recording of :data:`RECORDINGS`, then its screenshot."""
    out = {}
    for name, (argv, tab) in RECORDINGS.items():
        rrd = tmp / name.replace(".png", ".rrd")
        if tab is None:
            _run([*TWIN, *argv, "--rrd", rrd])
        elif len(argv) == 2 and argv[0] == "run":  # run_scenario(SCENARIO), the tab asked for
            _run([sys.executable, "-c", TAB_RECORDING, argv[1], tab, rrd])
        else:
            raise ValueError(f"{name}: a tab other than the first takes `run SCENARIO` only")
        out[name] = shoot(tool, rrd, tmp / name)
    return out


def make(recipe: Recipe, tmp: Path, tool: Sequence[str] = ()) -> dict[str, Path]:
    """Runs the recipe into ``tmp``: its figures' names -> the PNGs drawn.

    ``tool``: the screenshot command (a recipe with ``screenshot``).
    """
    if recipe.name == "recordings":
        return recordings(tool, tmp)
    if recipe.name == "replay":
        _run([sys.executable, "-c", BRAKE_LOG, tmp / "brake.csv"])
        _run([*TWIN, "replay", tmp / "brake.csv", "--rrd", tmp / "replay.rrd"])
        return {"replay_recording.png": shoot(tool, tmp / "replay.rrd", tmp / "replay.png")}
    if recipe.name == "report":
        _run([*TWIN, "report", "--out", tmp / "report"])
        return {name: tmp / "report" / name for name in recipe.figures}
    if recipe.name == "sweeps":
        out = {}
        for name, (args, png) in SWEEPS.items():
            folder = tmp / name.removesuffix(".png")
            _run([*TWIN, "sweep", *args, "--out", folder])
            out[name] = folder / png
        return out
    if recipe.name == "scorecard":
        _run([*TWIN, "score", "--out", tmp / "card"])
        return {
            "scorecard_tracking.png": tmp / "card" / "scorecard.png",
            "scorecard_tracking_model.png": tmp / "card" / "scorecard_model.png",
        }
    if recipe.name == "arms":
        _run([sys.executable, ROOT / "scripts" / "arm_figures.py", tmp])
        return {name: tmp / name for name in recipe.figures}
    if recipe.name == "learning":
        npz = [ROOT / p for p in recipe.data]
        _run([sys.executable, ROOT / "examples/learn/plot.py", *npz, "--out", tmp / "lc.png"])
        return {"learning_curve.png": tmp / "lc.png"}
    raise ValueError(f"no recipe {recipe.name!r}")


def main(argv: Sequence[str] | None = None) -> int:
    """Regenerates the named recipes (default: every one), or checks, lists, records."""
    import os
    import shlex

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recipes", nargs="*", help="recipes to run (default: every one)")
    p.add_argument("--check", action="store_true", help="exit 1 if a figure is not current")
    p.add_argument("--list", action="store_true", help="the recipes and their figures")
    p.add_argument(
        "--screenshot",
        metavar="TOOL",
        default=os.environ.get(SCREENSHOT_ENV, ""),
        help=f"a command TOOL FILE.rrd OUT.png for the viewer's screenshots (${SCREENSHOT_ENV})",
    )
    p.add_argument("--record", nargs="+", metavar="NAME.png", help="record figures as they are")
    p.add_argument("--note", help="with --record: what was recorded (kept in the manifest)")
    args = p.parse_args(argv)
    by_name = {r.name: r for r in RECIPES}
    if args.list:
        for r in RECIPES:
            kind = "screenshot" if r.screenshot else "drawn"
            print(f"{r.name} ({kind}): {', '.join(r.figures)}\n    {r.how}")
        return 0
    if args.check:
        problems = stale()
        for line in problems:
            print(line)
        print("every figure is current" if not problems else f"{len(problems)} problems")
        return 1 if problems else 0
    manifest = read_manifest()
    if args.record:
        known = {name: r for r in RECIPES for name in r.figures}
        for name in args.record:
            manifest[name] = entry(known[name], name)
            if args.note:
                manifest[name]["note"] = args.note
        write_manifest(manifest)
        return 0
    unknown = [n for n in args.recipes if n not in by_name]
    if unknown:
        p.error(f"unknown recipe {unknown[0]!r}; known: {', '.join(by_name)}")
    tool = shlex.split(args.screenshot)
    chosen = [by_name[n] for n in args.recipes] or list(RECIPES)
    if not tool and any(r.screenshot for r in chosen):
        skipped = [r.name for r in chosen if r.screenshot]
        if args.recipes:
            need = f"--screenshot TOOL or ${SCREENSHOT_ENV}"
            p.error(f"{', '.join(skipped)} need a screenshot tool: {need}")
        print(f"skipped {', '.join(skipped)}: no screenshot tool (--screenshot TOOL)", flush=True)
        chosen = [r for r in chosen if not r.screenshot]
    for recipe in chosen:
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            try:  # the recipe's figures are copied only once all of them are drawn
                made = make(recipe, Path(tmp), tool)
            except (subprocess.CalledProcessError, OSError, ValueError) as err:
                what = f"exit {err.returncode}" if hasattr(err, "returncode") else str(err)
                line = f"figures.py: {recipe.name}: a command failed ({what}); nothing copied"
                print(line, file=sys.stderr)
                return 1
            for name, drawn in made.items():
                atomic_write(FIGURES / name, drawn.read_bytes())
                manifest[name] = entry(recipe, name)
                print(f"wrote docs/figures/{name}")
        write_manifest(manifest)
        print(f"{recipe.name}: {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
