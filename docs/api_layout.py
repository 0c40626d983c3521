"""A Griffe extension of the API pages (mkdocs.yml): the package as users import it.

- ``twin.controllers`` where it lives: the package installs the folder ``controllers/`` as
  ``twin.controllers`` (``LAYOUT`` in setup.py), so a static reading of ``twin/`` does not
  find it.  When Griffe has read the package ``twin``, this reads ``controllers/`` and hangs
  it under ``twin`` by its import name, so the pages name
  ``twin.controllers.base.Observation`` as users import it, without importing anything.
- The docstrings' Sphinx roles (``:func:`run_sweep```, ``:class:`twin.sim.log.SimResult```),
  which the Google-style Markdown of the pages does not know, become code that links to the
  object's entry where the site has one (an optional cross-reference: no link, no warning,
  where it has none).
"""

from __future__ import annotations

import re
from functools import partial
from pathlib import Path
from typing import Any

import griffe

ROOT = Path(__file__).resolve().parents[1]
#: Subpackage of ``twin`` -> the repository folder it is installed from (setup.py's LAYOUT).
FOLDERS = {"controllers": "controllers"}
#: A Sphinx role: ``:kind:`target```, ``:kind:`~a.b.target```.
ROLE = re.compile(r":(?:class|func|data|meth|mod|attr|exc|obj):`(~?)([\w.]+)(\(\))?`")


class TwinLayout(griffe.Extension):
    """Hangs each folder of :data:`FOLDERS` under the package ``twin``."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        """Runs when Griffe has read a package: adds the folders to ``twin``."""
        if pkg.name != "twin":
            return
        for name, folder in FOLDERS.items():
            module = griffe.load(
                folder, search_paths=[ROOT], docstring_parser=loader.docstring_parser
            )
            pkg.set_member(name, module)
        for obj in objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = ROLE.sub(partial(reference, obj), obj.docstring.value)


def objects(obj: griffe.Object) -> list[griffe.Object]:
    """``obj`` and every object under it, aliases (imported names) left out."""
    found = [obj]
    for member in obj.members.values():
        if not member.is_alias:
            found += objects(member)
    return found


def reference(obj: griffe.Object, role: re.Match) -> str:
    """The role ``role`` of ``obj``'s docstring as code linked to its target's entry."""
    short, target, call = role.group(1), role.group(2), role.group(3) or ""
    try:
        identifier = target if "." in target else obj.resolve(target)
    except (griffe.NameResolutionError, AttributeError):
        identifier = target
    title = (target.rsplit(".", 1)[-1] if short else target) + call
    return f'<autoref identifier="{identifier}" optional><code>{title}</code></autoref>'
