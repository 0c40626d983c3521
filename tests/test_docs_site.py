"""The docs site builds with warnings as errors and holds both references (mkdocs.yml).

One ``mkdocs build --strict`` into a temporary folder (the module's fixture): a broken
link, a missing anchor, a page out of the nav, a docstring reference that does not resolve
or an option without an example (docs/hooks.py) fails it.  The tutorials' commands are
checked against the parser as the reference's examples are.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

for tool in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
    pytest.importorskip(tool, reason="the docs tools come with the [test] extra ([docs])")

from mkdocs.exceptions import PluginError  # noqa: E402 (mkdocs may be missing: skipped above)

from tests.repo_files import ROOT, load_module  # noqa: E402

TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))


HOOKS = load_module("docs/hooks.py", "docs_hooks")  # MkDocs' hook file, not a package


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    return out


def test_site_builds_with_warnings_as_errors(site):
    assert (site / "index.html").is_file()
    for page in ("first-controller", "robustness", "calibrate", "ray"):
        assert (site / "tutorials" / page / "index.html").is_file(), page


def test_cli_reference_lists_every_subcommand_and_option(site):
    from twin.cli.parser import build_parser

    page = (site / "reference" / "cli" / "index.html").read_text()
    from twin.cli.main import HANDLERS

    commands = HOOKS.subcommands(build_parser())
    assert set(commands) == set(HANDLERS)  # every command the twin runs, none left out
    for name, (parser, _) in commands.items():
        assert f'id="{name}"' in page, name
        for action in HOOKS.arguments(parser):
            for option in action.option_strings:
                assert option in page, (name, option)


def test_api_reference_is_rendered_from_the_docstrings(site):
    api = site / "reference" / "api"
    root = (api / "twin" / "index.html").read_text()
    assert "twin.sim.simulate.simulate" in root
    assert "Runs the closed loop" in root  # simulate's docstring
    assert "Observation" in (api / "controllers" / "index.html").read_text()


def tutorial_commands() -> list[tuple[str, str]]:
    """Every ``twin ...`` line of the tutorials' command blocks, with its page."""
    found = []
    for path in TUTORIALS:
        for line in re.findall(r"^ {4,}(twin .*)$", path.read_text(), re.M):
            found.append((path.name, line.split("  #")[0].strip()))
    return found


def test_tutorials_commands_parse():
    commands = tutorial_commands()
    assert len(commands) >= 15
    bad = []
    for page, line in commands:
        try:
            HOOKS.check(line)
        except PluginError as err:  # the parser's error line
            bad.append(f"{page}: {err}")
    assert not bad, "\n".join(bad)
