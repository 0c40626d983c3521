"""The sweep spec: variants by index, the TOML schema, the command line's checks."""

from __future__ import annotations

import itertools
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from twin.sweeps.run import check_size
from twin.sweeps.spec import SweepSpec, count, variant, variant_range, variants

ROOT = Path(__file__).resolve().parents[1]


def test_variant_by_index_equals_the_product_and_the_old_monte_carlo_draw():
    spec = SweepSpec(
        scenario="tracking",
        grid={"payload_mass": (0.0, 0.5, 0.9), "seed": (1, 2)},
        samples=5,
        ranges={"friction_coulomb": (0.0, 2.0), "tach_noise_std": (0.0, 0.01)},
        seed=7,
    )
    # The scheme before variants went by index: every range drawn at once, range by range.
    rng = np.random.default_rng(7)
    draws = {n: rng.uniform(lo, hi, 5) for n, (lo, hi) in spec.ranges.items()}
    grid = [dict(zip(spec.grid, c, strict=True)) for c in itertools.product(*spec.grid.values())]
    old = [{**g, **{n: float(d[s]) for n, d in draws.items()}} for s in range(5) for g in grid]
    assert count(spec) == 30 and variants(spec) == old  # == on floats: bit for bit
    assert [variant(spec, i) for i in range(30)] == old
    assert variant_range(spec, 7, 19) == old[7:19]
    with pytest.raises(IndexError):
        variant(spec, 30)


def test_planning_a_million_variants_does_not_build_them():
    values = tuple(np.linspace(0.0, 1.0, 1000).tolist())
    spec = SweepSpec(scenario="tracking", grid={"payload_mass": values, "seed": tuple(range(1000))})
    tracemalloc.start()
    n = count(spec)
    last = variant(spec, n - 1)
    chunk = variant_range(spec, 500_000, 500_064)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert n == 10**6 and last == {"payload_mass": 1.0, "seed": 999} and len(chunk) == 64
    # A list of 10^6 dicts is ~200 MB; a chunk's 64 dicts and the grid's tuples are < 1 MB.
    assert peak < 1_000_000, peak
    with pytest.raises(ValueError, match="give --force"):
        check_size(SweepSpec(scenario="tracking", samples=10**6, ranges={"q0": (0, 0.1)}))
    with pytest.raises(ValueError, match="2,000,000 variant runs"):  # smc and ctc
        check_size(spec)
    assert check_size(spec, force=True)["runs"] == 2 * 10**6


def _file_sweep(tmp_path: Path, text: str) -> subprocess.CompletedProcess:
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "o"
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "sweep", "--file", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())
    return proc


GRID = "[grid]\npayload_mass = [0.0]\n"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('scenario = "tracking"\nduration = "4"\n' + GRID, "key 'duration' must be a number"),
        ('scenario = "tracking"\ngrid = 5\n', "key 'grid' must be a table"),
        ('scenario = "tracking"\nmonte_carlo = 5\n' + GRID, "key 'monte_carlo' must be a table"),
        ('scenario = "tracking"\nideal = "yes"\n' + GRID, "key 'ideal' must be true or false"),
        ('scenario = "tracking"\nseed = 1.5\n' + GRID, "key 'seed' must be an integer"),
        ('scenario = "tracking"\nchunk = true\n' + GRID, "key 'chunk' must be an integer"),
        ('scenario = "tracking"\ncontrollers = ["smc", "smc"]\n' + GRID, "given twice"),
        ('scenario = "tracking"\ncontrollers = "smc"\n' + GRID, "'controllers' must be a list"),
        (
            'scenario = "tracking"\n[monte_carlo]\nsamples = 2\nsaples = 3\n',
            "unknown key 'monte_carlo.saples'",
        ),
        (
            'scenario = "tracking"\n[monte_carlo]\nsamples = 2\n[monte_carlo.ranges]\nq0 = 0.1\n',
            "'monte_carlo.ranges.q0' must be [low, high]",
        ),
        (
            'scenario = "tracking"\n[monte_carlo]\nsamples = 2\nseed = 2.5\n',
            "'monte_carlo.seed' must be an integer",
        ),
        ('scenario = "tracking"\n[grid]\npayload_mass = [0.5, 0.5]\n', "gives 0.5 twice"),
        ('scenario = "tracking"\n[grid]\npayload_mass = [true]\n', "not a number or a text"),
        ('scenario = "tracking"\n[grid]\npayload_mass = {a = 1}\n', "'grid.payload_mass'"),
        ('scenario = "tracking"\nseed = 1\n[monte_carlo]\nseed = 2\n' + GRID, "give 'seed' once"),
        ("scenario = 3\n" + GRID, "key 'scenario' must be a text"),
    ],
)
def test_toml_schema_one_line_exit_2_no_files(tmp_path, text, needle):
    proc = _file_sweep(tmp_path, text)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and needle in lines[0], proc.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--grid", "payload_mass=0,0.5", "--grid", "payload_mass=1"], "given twice"),
        (["--grid", "payload_mass=0,0"], "twice"),
        (["--samples", "3", "--range", "q0=0.1"], "must be [low, high]"),
        (["--controller", "smc", "--controller", "smc", "--grid", "q0=0"], "given twice"),
    ],
)
def test_command_line_spec_checks(tmp_path, args, needle):
    out = tmp_path / "o"
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "sweep", "tracking", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], proc.stderr
    assert not out.exists()
