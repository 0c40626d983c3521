"""The package's layers point one way (docs/layout.md "Layers"): no module imports a layer above it.

Every module of ``twin`` (``controllers/`` as ``twin.controllers``, ``models/`` as
``twin.models``) is parsed with ``ast``; every import of a ``twin`` module counts, at the top,
inside a function or under ``TYPE_CHECKING``, and so does ``importlib.import_module`` of a
literal name.  A module may import its own package and the packages of lower layers only.
"""

from __future__ import annotations

import ast
import importlib.util
import re
from collections.abc import Collection
from pathlib import Path

import pytest

#: The layers, lowest first: package -> rank.  Packages of one rank are siblings and do not
#: import each other.  The tools (viz, calibration, sweeps, score) sit between scenarios and
#: the command line in this order: viz draws what it is given; calibration and sweeps may
#: draw (a sweep writes its PNGs); score runs a battery of sweeps.
LAYERS: dict[str, int] = {
    "models": 0,  # the MJCF files (data)
    "fileio": 0,  # atomic writes, JSON, OutputError
    "kernel": 0,  # the compiled kernels' one decorator (numba)
    "plant": 1,
    "rig": 2,
    "controllers": 2,  # numpy control laws on the analytic model: beside the rig
    "sim": 3,
    "scenarios": 4,
    "viz": 5,
    "calibration": 6,
    "sweeps": 6,
    "sil": 6,  # software in the loop: the wire protocol, `twin serve`, the SIL client
    "score": 7,
    "cli": 8,
    "gym": 8,  # the Gymnasium environments (they judge episodes by the scorecard's rule)
    "twin": 9,  # the root: twin/__init__.py (lazy exports) and twin/__main__.py
}


def package_of(module: str) -> str:
    """The layer's package of a ``twin`` module (``twin.sim.log`` -> ``sim``)."""
    parts = module.split(".")
    return "twin" if len(parts) == 1 or parts[1] == "__main__" else parts[1]


def source_files() -> dict[str, Path]:
    """Every module of the package, by dotted name, from where Python imports it."""
    out: dict[str, Path] = {}
    for package in ("twin", "twin.controllers", "twin.models"):
        spec = importlib.util.find_spec(package)
        assert spec is not None and spec.submodule_search_locations, package
        root = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join([package, *parts])
            out.setdefault(name, path)  # twin.controllers from its own folder
    return out


def imported(module: str, tree: ast.AST, is_package: bool) -> list[str]:
    """The ``twin`` modules (or ``module:name``) that ``tree`` imports, anywhere in it."""
    here = module.split(".") if is_package else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
            # from twin import sim: the package sim; from twin import simulate: the root
            out += [f"{base}:{a.name}" for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.append(node.args[0].value)
    return [m for m in out if m == "twin" or m.startswith(("twin.", "twin:"))]


def target_package(target: str) -> str:
    """The layer's package of an import target (``twin.rig.io:RigIO``, ``twin:sim``)."""
    module, _, name = target.partition(":")
    if module == "twin" and name in LAYERS:
        return name  # from twin import sim
    return package_of(module)


def upward(modules: dict[str, str], packages: Collection[str] = ()) -> list[str]:
    """One line per import that does not point down: the module, the import, both layers.

    Args:
        modules: Dotted module name -> its source text.
        packages: The names among ``modules`` that are packages (``__init__.py``: their
            relative imports start at themselves).
    """
    lines = []
    for module, source in modules.items():
        mine = package_of(module)
        for target in imported(module, ast.parse(source), module in packages):
            theirs = target_package(target)
            if theirs == mine:
                continue
            if theirs not in LAYERS or mine not in LAYERS or LAYERS[theirs] >= LAYERS[mine]:
                lines.append(
                    f"{module} imports {target.replace(':', ' ')}: {mine} (layer "
                    f"{LAYERS.get(mine)}) may not import {theirs} (layer {LAYERS.get(theirs)})"
                )
    return lines


def test_every_module_is_in_a_layer():
    unknown = sorted({package_of(n) for n in source_files()} - set(LAYERS))
    assert not unknown, (
        f"packages in no layer (add them to LAYERS and docs/layout.md 'Layers'): {unknown}"
    )


def test_no_module_imports_upward_or_sideways():
    files = source_files()
    sources = {n: p.read_text(encoding="utf-8") for n, p in files.items()}
    packages = [n for n, p in files.items() if p.name == "__init__.py"]
    assert len(sources) > 60  # the whole package was read
    lines = upward(sources, packages)
    assert not lines, "\n".join(lines)


def test_the_layers_are_the_documented_ones():
    """docs/layout.md "Layers" has the same table: one row per layer, its packages in backticks."""
    page = (Path(__file__).resolve().parents[1] / "docs" / "layout.md").read_text(encoding="utf-8")
    section = page.split("## Layers", 1)[1].split("\n#", 1)[0]
    documented = {}
    for row in re.findall(r"^\| (\d+) \| ([^|]*) \|", section, flags=re.MULTILINE):
        documented.update({name: int(row[0]) for name in re.findall(r"`([a-z_]+)`", row[1])})
    assert documented == LAYERS


# -- the checker itself can fail ----------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "source", "expected"),
    [
        (
            "twin.rig.io",
            "from twin.sim.log import Event\n",
            "twin.rig.io imports twin.sim.log Event: rig (layer 2) may not import sim (layer 3)",
        ),
        (
            "twin.plant.plant_file",
            "def f():\n    from twin.scenarios import parameters\n",
            "twin.plant.plant_file imports twin.scenarios parameters: plant (layer 1) may not "
            "import scenarios (layer 4)",
        ),
        (
            "twin.sim",
            "from .. import scenarios\n",
            "twin.sim imports twin scenarios: sim (layer 3) may not import scenarios (layer 4)",
        ),
        (
            "twin.sim.env",
            "from ..scenarios.registry import SCENARIOS\n",
            "twin.sim.env imports twin.scenarios.registry SCENARIOS: sim (layer 3) may not "
            "import scenarios (layer 4)",
        ),
        (
            "twin.rig.brake",
            "if TYPE_CHECKING:\n    import twin.controllers.base\n",
            "twin.rig.brake imports twin.controllers.base: rig (layer 2) may not import "
            "controllers (layer 2)",
        ),
        (
            "twin.sweeps.run",
            "import importlib\nimportlib.import_module('twin.score.run')\n",
            "twin.sweeps.run imports twin.score.run: sweeps (layer 6) may not import score "
            "(layer 7)",
        ),
        (
            "twin.calibration.fit",
            "from twin.sweeps.run import run_group\n",
            "twin.calibration.fit imports twin.sweeps.run run_group: calibration (layer 6) may "
            "not import sweeps (layer 6)",
        ),
        (
            "twin.cli.run",
            "from twin import simulate\n",
            "twin.cli.run imports twin simulate: cli (layer 8) may not import twin (layer 9)",
        ),
    ],
)
def test_an_upward_import_is_named(module, source, expected):
    packages = [module] if module == "twin.sim" else []
    assert upward({module: source}, packages) == [expected]


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("twin.sim.engine", "from twin.rig.io import RigIO\nimport twin.plant.mjcf\n"),
        ("twin.sim.engine", "from . import log\nfrom .log import Frame\n"),
        ("twin.score.run", "from twin.sweeps.run import run_group\nfrom twin.viz import report"),
        ("twin.cli.main", "def f():\n    from twin.scenarios.env import load\n"),
        ("twin.__main__", "from twin.cli.main import main\n"),
        ("twin.plant.nominal", "from twin.models import MODELS_DIR\nimport numpy\n"),
    ],
)
def test_a_downward_import_passes(module, source):
    assert upward({module: source}) == []


# -- no module uses another module's private names -----------------------------------------


def private_uses(module: str, tree: ast.AST, modules: Collection[str]) -> list[str]:
    """``from twin.x import _name`` and ``x._name`` (x a ``twin`` module) in ``tree``."""
    aliases: set[str] = set()
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("twin"):
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    out.append(f"{module} imports {node.module}.{a.name}")
                if f"{node.module}.{a.name}" in modules:
                    aliases.add(a.asname or a.name)
        elif isinstance(node, ast.Import):
            aliases.update(a.asname for a in node.names if a.asname and a.name in modules)
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            out.append(f"{module} uses {node.value.id}.{node.attr}")
    return out


def test_no_module_uses_another_modules_private_names():
    files = source_files()
    lines = []
    for name, path in files.items():
        lines += private_uses(name, ast.parse(path.read_text(encoding="utf-8")), files)
    assert not lines, "\n".join(lines)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from twin.cli.main import _values\n", "twin.cli.rig imports twin.cli.main._values"),
        (
            "def f(a):\n    from twin.cli import main\n    return main._fail_usage(a)\n",
            "twin.cli.rig uses main._fail_usage",
        ),
        ("import twin.cli.main as m\nm._x\n", "twin.cli.rig uses m._x"),
    ],
)
def test_a_private_use_is_named(source, expected):
    modules = {"twin.cli.main", "twin.cli.rig"}
    assert private_uses("twin.cli.rig", ast.parse(source), modules) == [expected]
