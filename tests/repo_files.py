"""Files of the repository that are not in the package: scripts and the docs' hook file."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

#: The repository's root folder.
ROOT = Path(__file__).resolve().parents[1]


def load_module(relative: str, name: str | None = None) -> ModuleType:
    """The repository file ``relative`` (e.g. ``scripts/pin.py``) imported as a module.

    It is registered in ``sys.modules`` under ``name`` (the file's stem by default), as an
    import would: a dataclass in it looks its module up there.
    """
    path = ROOT / relative
    name = name or path.stem
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
