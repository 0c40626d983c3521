"""The package as a user installs it: ``pip install .``, not ``-e`` (issue 17).

An editable install (CI, the README's set-up) imports from the repository's folders, so a
package or a data file left out of the wheel passes every other test: once ``twin`` was
installed without ``twin.calibration`` and every command failed.  Here ``python -m build``
builds the sdist and, from it, the wheel; both are checked against the source tree; the
wheel is installed into a fresh virtual environment (no system site-packages, no ``-e``;
pip installs the dependencies from the package index) and every kind of command runs there
from a folder outside the repository.

Marked ``wheel`` (about 1.5-2 min, most of it pip installing the dependencies):
``python -m pytest -m "not wheel"`` leaves it out, e.g. without a package index.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
VERSION = PROJECT["version"]
#: Repository folder -> its place in the installed package (setup.py's ``LAYOUT``).
FOLDERS = {"twin": "twin", "controllers": "twin/controllers", "models": "twin/models"}
#: What the sdist carries beside the package folders (MANIFEST.in and setuptools' defaults).
SDIST_EXTRA = ("tests", "docs", "scripts", "examples")
SDIST_FILES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", ".ci/run")
#: Left out of the copy the package is built from: build outputs, caches, version control.
GENERATED = (".git", ".*_cache", "*.egg-info", "build", "dist", "__pycache__", "*.py[cod]")

pytestmark = pytest.mark.wheel


def _files(folder: Path) -> list[str]:
    """Every file under ``folder``, relative, without caches and hidden files."""
    return sorted(
        path.relative_to(folder).as_posix()
        for path in folder.rglob("*")
        if path.is_file()
        and "__pycache__" not in path.parts
        and path.suffix not in (".pyc", ".pyo")
        and not any(part.startswith(".") for part in path.relative_to(folder).parts)
    )


def _package_files() -> set[str]:
    """Every file the wheel must hold: the package folders' files at their installed paths."""
    return {f"{dest}/{rel}" for src, dest in FOLDERS.items() for rel in _files(ROOT / src)}


def _modules() -> list[str]:
    """Every module of the package by import name, read from the source tree.

    ``__main__`` is left out: importing it runs the command.
    """
    names = []
    for path in sorted(_package_files()):
        if path.endswith(".py") and not path.endswith("__main__.py"):
            parts = path.removesuffix(".py").split("/")
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _clean_env() -> dict[str, str]:
    """The environment without what would let the repository or another venv leak in."""
    drop = {"PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP", "PYTHONUSERBASE"}
    return {key: value for key, value in os.environ.items() if key not in drop}


def _call(argv: list[str | Path], cwd: Path, timeout: float) -> str:
    """Runs ``argv`` in ``cwd``; asserts exit 0 and returns its stdout."""
    proc = subprocess.run(
        [str(a) for a in argv],
        cwd=cwd,
        env=_clean_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, f"{argv}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _generated(folder: str, names: list[str]) -> set[str]:
    """What a build leaves in the tree (``copytree``'s ``ignore``): a stale ``*.egg-info``
    would hand setuptools its old file list, so a file left out would still ship."""
    if "pyvenv.cfg" in names:  # a virtual environment inside the repository
        return set(names)
    return set(shutil.ignore_patterns(*GENERATED)(folder, names))


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    """The sdist and the wheel built from it, as ``python -m build`` makes them.

    Built from a copy of the tree without build outputs, as from a fresh clone.
    """
    import importlib.util

    assert importlib.util.find_spec("build"), "the build package comes with the [test] extra"
    out, src = tmp_path_factory.mktemp("dist"), tmp_path_factory.mktemp("src") / "tree"
    shutil.copytree(ROOT, src, ignore=_generated)
    _call([sys.executable, "-m", "build", "--outdir", out, src], cwd=src, timeout=900)
    (wheel,), (sdist,) = out.glob("*.whl"), out.glob("*.tar.gz")
    return {"wheel": wheel, "sdist": sdist}


@pytest.fixture(scope="module")
def venv(dists, tmp_path_factory) -> Path:
    """The ``bin`` folder of a fresh venv with the wheel installed (dependencies from PyPI)."""
    root = tmp_path_factory.mktemp("venv")
    _call([sys.executable, "-m", "venv", root], cwd=root, timeout=300)
    bin_ = root / "bin"
    # --no-compile: byte-compiling ~1 GB of dependencies tells nothing about the package
    _call(
        [bin_ / "python", "-m", "pip", "install", "--no-compile", dists["wheel"]],
        cwd=root,
        timeout=1200,
    )
    return bin_


@pytest.fixture
def user(tmp_path) -> Path:
    """A working folder outside the repository, as a user's."""
    assert ROOT not in tmp_path.parents
    return tmp_path


def test_wheel_holds_every_module_and_data_file_and_nothing_else(dists):
    with zipfile.ZipFile(dists["wheel"]) as whl:
        names = {n for n in whl.namelist() if not n.endswith("/")}
    info = f"{PROJECT['name'].replace('-', '_')}-{VERSION}.dist-info"
    assert {n.split("/")[0] for n in names} == {"twin", info}  # one import name
    package = {n for n in names if not n.startswith(info)}
    expected = _package_files()
    assert package == expected, (
        f"missing {sorted(expected - package)}, unexpected {sorted(package - expected)}"
    )
    assert "twin/calibration/__init__.py" in package and "twin/models/paper.toml" in package


def test_sdist_holds_the_sources_data_files_tests_and_docs(dists):
    with tarfile.open(dists["sdist"]) as tar:
        names = {m.name.split("/", 1)[1] for m in tar.getmembers() if m.isfile()}
    expected = {f"{src}/{rel}" for src in FOLDERS for rel in _files(ROOT / src)}
    expected |= {f"{src}/{rel}" for src in SDIST_EXTRA for rel in _files(ROOT / src)}
    expected |= set(SDIST_FILES)
    assert not expected - names, f"missing from the sdist: {sorted(expected - names)}"
    assert "models/passive_arm.xml" in names and "twin/calibration/fit.py" in names


def test_version_names_the_installed_mujoco_and_numpy(venv, user):
    found = _call(
        [
            venv / "python",
            "-c",
            "import mujoco, numpy; print(mujoco.__version__, numpy.__version__)",
        ],
        cwd=user,
        timeout=120,
    ).split()
    line = _call([venv / "twin", "--version"], cwd=user, timeout=120)
    assert line == f"twin {VERSION} (mujoco {found[0]}, numpy {found[1]})\n"


def test_every_module_imports_from_the_venv(venv, user):
    modules = _modules()
    assert len(modules) > 50 and "twin.calibration.fit" in modules and "twin.models" in modules
    script = (
        "import importlib, sys\n"
        "for name in sys.argv[1:]:\n"
        "    print(name, importlib.import_module(name).__file__)\n"
    )
    out = _call([venv / "python", "-c", script, *modules], cwd=user, timeout=300)
    where = dict(line.split(" ", 1) for line in out.splitlines())
    assert list(where) == modules
    site = venv.parent.resolve()
    outside = {m: f for m, f in where.items() if not Path(f).resolve().is_relative_to(site)}
    assert not outside, f"imported from outside the venv: {outside}"


def test_list_names_every_scenario(venv, user):
    from twin.scenarios.registry import SCENARIOS

    out = _call([venv / "twin", "list"], cwd=user, timeout=120)
    for name in SCENARIOS:
        assert name in out, name


def test_every_shipped_arm_generates_from_the_installed_package(venv, user):
    """The descriptions ship as package data: ``twin arm`` finds and generates each one."""
    from twin.plant.arm import arm_names

    out = _call([venv / "twin", "list"], cwd=user, timeout=120)
    for name in arm_names():
        assert name in out, name
        _call([venv / "twin", "arm", name, "--mjcf", f"{name}.xml"], cwd=user, timeout=120)
        assert (user / f"{name}.xml").read_text().startswith("<!--\n  Generated from")


def test_short_run_writes_its_metrics(venv, user):
    out = _call(
        [venv / "twin", "run", "tracking", "--duration", "0.1", "--json", "out.json"],
        cwd=user,
        timeout=300,
    )
    assert out.startswith("scenario tracking")
    body = json.loads((user / "out.json").read_text())
    assert body["scenario"] == "tracking" and set(body["results"]) == {"smc", "ctc"}
    for metrics in body["results"].values():
        assert math.isfinite(metrics["rms_error_deg"]) and metrics["rms_error_deg"] > 0
        assert metrics["max_torque_nm"] > 0


def test_exported_log_replays_to_the_count(venv, user):
    _call(
        [venv / "twin", "export-log", "tracking", "--duration", "0.2", "--out", "log.csv"],
        cwd=user,
        timeout=300,
    )
    lines = (user / "log.csv").read_text().splitlines()
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    assert len(rows) == round(0.2 * 2900)  # 0.2 s at the rig's 2.9 kHz
    assert int(rows[-1]["enc_shoulder"]) != 0  # the arm moved: the comparison is not of zeros
    _call([venv / "twin", "replay", "log.csv", "--json", "r.json"], cwd=user, timeout=300)
    body = json.loads((user / "r.json").read_text())
    assert body["logs"][0]["samples"] == len(rows)
    # the twin's own log, same seed: the replay gives back every count (test_calibration)
    for channel, numbers in body["channels"].items():
        assert numbers["max_abs"] == 0, channel


def test_gymnasium_makes_the_envs_from_the_installed_package(venv, user):
    """``gymnasium.make`` and ``make_vec`` from the wheel: the ids register on import."""
    script = (
        "import gymnasium, numpy\n"
        "env = gymnasium.make('twin.gym:twin/Tracking-v0', duration=0.01)\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, reward, term, trunc, _ = env.step(numpy.array([1.0]))\n"
        "import twin.gym\n"
        "envs = gymnasium.make_vec('twin/Position-v0', num_envs=3,\n"
        "                          vectorization_mode='vector_entry_point', duration=0.01)\n"
        "vobs, _ = envs.reset(seed=0)\n"
        "print(obs.shape[0], vobs.shape, reward < 0, twin.gym.__file__)\n"
    )
    out = _call([venv / "python", "-c", script], cwd=user, timeout=300).split()
    assert out[:4] == ["8", "(3,", "7)", "True"]
    assert Path(out[4]).resolve().is_relative_to(venv.parent.resolve())
