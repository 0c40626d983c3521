"""The README's five-minute tour runs as written, in order, from a fresh folder.

The commands are read from README.md, never copied here, so the README cannot drift from
what works.  The convention:

* The tour is every fenced block opened by ```` ```sh ```` between the heading
  ``## A five-minute tour`` and the next ``## `` heading, in order.
* Every line of those blocks is one command, typed as a user types it (no prompt, no
  continuation lines); blank lines and lines starting with ``#`` are skipped.  Everything
  else in the section (prose, ``twin view``, ``twin serve``) is not run.
* Each command runs through ``bash -c`` in one fresh temporary folder (the empty folder
  the README's reader works in) and must exit 0.  Files the tour uses are the repository's
  ``examples/``, which the tour's first command copies into that folder from
  ``$TWIN_REPO``, the clone's folder; the README asks its reader to set ``TWIN_REPO``,
  and the test sets it to this checkout.  Later commands name them as ``examples/...``.
* ``twin`` is the one installed beside the running Python (its folder goes first on
  ``PATH``).

Measured on a 2-core machine shared with other jobs (2026-12-21): the whole tour 113-131 s
wall at a load average of 8-10 (57 s of CPU), 111 s at 5.5-6 (69 s of CPU); ``twin score
--quick`` (48 runs of 4 s, the smallest battery the command has) is about half of it,
``twin reproduce`` a fifth.  Every command's time is printed (``pytest -s``); a failure
shows the command's output.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
HEADING = "## A five-minute tour"


def tour_section(text: str) -> str:
    """The README's text from the tour's heading to the next ``## `` heading."""
    assert HEADING + "\n" in text, f"README.md has no {HEADING!r} heading"
    after = text.split(HEADING + "\n", 1)[1]
    return re.split(r"^## ", after, maxsplit=1, flags=re.MULTILINE)[0]


def tour_commands(text: str) -> list[str]:
    """The tour's commands, in order: every line of its ```sh blocks but blanks and comments."""
    blocks = re.findall(r"^```sh\n(.*?)^```$", tour_section(text), flags=re.S | re.M)
    lines = [line.strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


COMMANDS = tour_commands(README.read_text(encoding="utf-8"))


def words(command: str) -> list[str]:
    return shlex.split(command, comments=True)


def outputs(command: str) -> list[str]:
    """The files and folders a command writes (the values of its output options)."""
    w = words(command)
    return [
        w[i + 1] for i, word in enumerate(w[:-1]) if word in {"--out", "--json", "--rrd", "--npz"}
    ]


# -- what the tour is (no simulation) ------------------------------------------------------


def test_the_tour_has_every_step():
    """Reproduce, a run with a recording, your controller, a sweep, a score, a calibration."""
    joined = "\n".join(COMMANDS)
    assert COMMANDS[0] == 'cp -r "$TWIN_REPO/examples" .'
    assert all(c.startswith("twin ") for c in COMMANDS[1:]), COMMANDS
    for needle in (
        "twin reproduce",
        "twin run step --controller smc --rrd",
        "--controller examples/my_law.py:MyLaw",
        "twin sweep --file examples/sweep.toml",
        "twin score",
        "twin export-log",
        "twin calibrate",
        "--plant plant.toml",
    ):
        assert needle in joined, needle


def test_every_command_writes_its_own_output():
    """No two commands write one file or folder: the second would be refused (not empty)."""
    written = [out for c in COMMANDS for out in outputs(c)]
    assert written, COMMANDS
    assert len(written) == len(set(written)), written


def test_the_tour_uses_only_shipped_files():
    """Every ``examples/...`` file the tour names is in the repository; no path leaves it."""
    named = {m for c in COMMANDS for m in re.findall(r"examples/[\w./-]+?\.\w+", c)}
    assert named, COMMANDS
    for path in named:
        assert (ROOT / path).is_file(), path
    sweep = (ROOT / "examples" / "sweep.toml").read_text(encoding="utf-8")
    for spec in re.findall(r'"(examples/[^":]+):\w+"', sweep):  # relative to the tour's folder
        assert (ROOT / spec).is_file(), spec
    readme = README.read_text(encoding="utf-8")
    assert "../" not in readme  # the paper is not shipped: the README cites it instead


def test_every_link_of_the_readme_is_a_shipped_file():
    targets = re.findall(r"\]\(([^)#]+)\)", README.read_text(encoding="utf-8"))
    assert targets
    assert not [t for t in targets if not (ROOT / t).is_file()], targets


# -- the tour, run ---------------------------------------------------------------------------


def test_the_tour_runs_in_order(tmp_path):
    env = dict(os.environ, TWIN_REPO=str(ROOT))
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    times = []
    for command in COMMANDS:
        start = time.perf_counter()
        done = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=env,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=600,
        )
        times.append((time.perf_counter() - start, command))
        assert done.returncode == 0, (
            f"{command}\nexit {done.returncode}\n--- stdout\n{done.stdout}\n"
            f"--- stderr\n{done.stderr}"
        )
        for out in outputs(command):
            assert (tmp_path / out).exists(), f"{command}: wrote no {out}"
    print("\n".join(f"{t:6.1f} s  {c}" for t, c in times))
    print(f"{sum(t for t, _ in times):6.1f} s  the whole tour")
