"""Every figure in docs/figures is current: drawn by scripts/figures.py from the current
code and data (its manifest's digests of the PNG, of the drawing code and of the data,
recomputed here without drawing anything)."""

from __future__ import annotations

import sys

from tests.repo_files import ROOT, load_module

figures = load_module("scripts/figures.py")


def test_every_figure_is_current():
    assert figures.stale() == []


def test_every_png_has_a_recipe_and_every_recipe_its_command():
    names = {p.name for p in figures.FIGURES.glob("*.png")}
    made = {name for r in figures.RECIPES for name in r.figures}
    assert names == made
    for recipe in figures.RECIPES:
        assert recipe.how and recipe.code
        for path in figures._files(recipe.code):
            assert path.is_file(), path


def test_a_change_is_caught(tmp_path, monkeypatch):
    """A drawing module or a PNG that changed makes its figures stale, with the fix."""
    recipe = next(r for r in figures.RECIPES if r.name == "sweeps")
    code = tmp_path / "sweep_png.py"
    code.write_text((ROOT / recipe.code[0]).read_text() + "\n# another colour scheme\n")
    changed = figures.dataclasses.replace(recipe, code=(str(code), *recipe.code[1:]))
    monkeypatch.setattr(
        figures, "RECIPES", tuple(changed if r is recipe else r for r in figures.RECIPES)
    )
    problems = figures.stale()
    assert "sweep_line.png: its drawing code changed (python scripts/figures.py sweeps)" in problems
    assert all(p.startswith(("sweep_line", "sweep_heatmap", "sweep_mc")) for p in problems)


def test_a_screenshot_recipe_needs_a_tool_and_runs_its_commands(tmp_path, monkeypatch):
    """The viewer's screenshots are one command too: without a tool, naming their recipe is
    refused in one line; with one (here a stand-in that checks the recording and saves a
    PNG), the replay recipe makes its rig log and recording as the docs give them and
    hands the tool a whole .rrd."""
    import pytest

    with pytest.raises(SystemExit) as refused:
        figures.main(["replay", "--screenshot", ""])
    assert refused.value.code == 2
    tool = tmp_path / "shot.py"
    png = figures.FIGURES / "replay_recording.png"
    tool.write_text(
        "import shutil, sys\n"
        "from twin.viz.recording import recording_problem\n"
        "assert recording_problem(sys.argv[1]) is None, sys.argv[1]\n"
        f"shutil.copyfile({str(png)!r}, sys.argv[2])\n"
    )
    recipe = next(r for r in figures.RECIPES if r.name == "replay")
    drawn = figures.make(recipe, tmp_path, [sys.executable, str(tool)])
    assert list(drawn) == ["replay_recording.png"]
    assert drawn["replay_recording.png"].read_bytes() == png.read_bytes()
    assert (tmp_path / "brake.csv").stat().st_size > 0 and (tmp_path / "replay.rrd").exists()
