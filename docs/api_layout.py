"""A Griffe extension of the API pages (mkdocs.yml): ``twin.controllers`` where it lives.

The package installs the folder ``controllers/`` as ``twin.controllers`` (``LAYOUT`` in
setup.py), so a static reading of ``twin/`` does not find it.  When Griffe has read the
package ``twin``, this reads ``controllers/`` and hangs it under ``twin`` by its import
name, so the pages name ``twin.controllers.base.Observation`` as users import it, without
importing anything.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import griffe

ROOT = Path(__file__).resolve().parents[1]
#: Subpackage of ``twin`` -> the repository folder it is installed from (setup.py's LAYOUT).
FOLDERS = {"controllers": "controllers"}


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
