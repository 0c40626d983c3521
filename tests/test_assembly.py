"""One assembly of a run: ``twin run`` and the same sweep variant give the same metrics.

``run_scenario`` (and so ``twin run --json``) is a batch of one through
``twin.scenarios.runs.run_variants``, the function a sweep's batch runs; these tests check,
for every scenario of the registry, that the keys and values agree bit for bit.
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from twin.cli.main import main
from twin.scenarios.registry import SCENARIOS
from twin.scenarios.runs import run_scenario
from twin.sweeps.run import run_chunk
from twin.sweeps.spec import SweepSpec

#: Short runs [s]: long enough for each scenario's events (coupling locks at 1.0 s,
#: brake-catch engages at 0.1 s), short enough for the test.
DURATIONS = {"coupling": 1.1, "brake-catch": 0.3}
SHORT_S = 0.2
ROW_ONLY = ("variant", "controller", "failed", "reason")


def same(a: Any, b: Any) -> bool:
    """Equal values of equal types, floats bit for bit (NaN equals NaN), recursively."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a.hex() == b.hex()  # 'nan' for every NaN; -0.0 differs from 0.0
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_same_tells_bits_apart():
    assert same({"a": [1.0, None, math.nan]}, {"a": [1.0, None, math.nan]})
    assert not same(0.1 + 0.2, 0.3) and not same(0.0, -0.0) and not same(0, 0.0)
    assert not same({"a": 1.0}, {"a": 1.0, "b": None})


def assert_row_is_run(row: dict[str, Any], metrics: dict[str, Any], values: dict) -> None:
    """The sweep row's metrics (its keys less the row's own and the parameters) are the run's."""
    assert not row["failed"], row["reason"]
    mine = {k: v for k, v in row.items() if k not in (*ROW_ONLY, *values)}
    assert mine.keys() == metrics.keys(), set(mine) ^ set(metrics)
    for key, value in metrics.items():
        assert same(mine[key], value), (key, mine[key], value)


def cli_json(tmp_path, name: str, argv: list[str]) -> dict[str, Any]:
    """The ``results`` of ``twin run NAME ARGV --json``."""
    path = tmp_path / f"{name}.json"
    assert main(["run", name, *argv, "--json", str(path)]) == 0
    return json.loads(path.read_text())["results"]


def check(tmp_path, name: str, values: dict, *, faults=(), ideal=None, argv=()) -> None:
    """run_scenario, ``twin run --json`` and variant 0 of a sweep agree for each controller."""
    duration = DURATIONS.get(name, SHORT_S)
    grid = {k: (v,) for k, v in values.items()} or {"seed": (0,)}
    spec = SweepSpec(scenario=name, grid=grid, duration=duration, faults=faults, ideal=ideal)
    rows = {r["controller"]: r for r in run_chunk(spec, 0, 1)}
    done = run_scenario(name, duration=duration, values=values, faults=faults, ideal=ideal)
    assert done.failure is None and rows.keys() == done.runs.keys()
    cli = cli_json(tmp_path, name, ["--duration", str(duration), *argv])
    for controller, run in done.runs.items():
        assert_row_is_run(rows[controller], run.metrics, {*values, "seed"})
        written = json.loads(json.dumps(rows[controller]))  # as variants.jsonl holds it
        assert_row_is_run(written, cli[controller], {*values, "seed"})


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_run_equals_its_sweep_variant(tmp_path, name):
    check(tmp_path, name, {})


def test_payload_at_zero_runs_its_nominal_twin(tmp_path):
    check(tmp_path, "payload", {"payload_mass": 0}, argv=["--set", "payload_mass=0"])
    smc = run_scenario("payload", ["smc"], duration=SHORT_S, values={"payload_mass": 0.0})
    metrics = smc.runs["smc"].metrics
    assert smc.runs["smc"].nominal is not None
    assert metrics["error_change_deg"] == 0.0 and metrics["payload_mass_kg"] == 0.0
    assert metrics["nominal_rms_error_deg"] == metrics["rms_error_deg"]  # the same arm


def test_set_values_ideal_and_a_fault_equal_the_sweep_variant(tmp_path):
    values = {"payload_mass": 0.3, "ctrl.lam": 12.0, "tach_noise_std": 0.002, "seed": 3}
    faults = ("tach_dropout@0.05+0.1",)
    argv = [f"--set={k}={v}" for k, v in values.items()] + ["--fault", faults[0]]
    check(tmp_path, "payload", values, faults=faults, argv=argv)
    glitch = "encoder_glitch:elbow=40@0.1"
    argv = ["--set", "q0=0.2", "--set", f"fault={glitch}", "--ideal"]
    check(tmp_path, "step", {"q0": 0.2, "fault": glitch}, ideal=True, argv=argv)


def test_a_failure_is_the_same_in_a_run_and_its_variant(tmp_path):
    law = tmp_path / "nan_late.py"
    law.write_text(
        "import numpy as np\n"
        "from twin.controllers.passive import SlidingMode\n"
        "class NanLate(SlidingMode):\n"
        "    def __call__(self, obs):\n"
        "        u = super().__call__(obs).copy()\n"
        "        u[obs.t >= 0.05] = np.nan\n"
        "        return u\n"
    )
    spec = SweepSpec(scenario="payload", controllers=(f"{law}:NanLate",), grid={"seed": (0,)},
                     duration=SHORT_S)  # fmt: skip
    (row,) = run_chunk(spec, 0, 1)
    done = run_scenario("payload", [f"{law}:NanLate"], duration=SHORT_S)
    assert row["failed"] and done.failure is not None and not done.runs
    assert str(done.failure.error).startswith(f"{row['reason']} at t = 0.05")
    assert done.failure.error.result.config.payload_mass > 0  # the payload run's log


def test_a_run_given_twice_is_simulated_once_with_the_same_bits(monkeypatch):
    """run_variants simulates each distinct setup once and hands its outcome to each copy.

    The values differ in form but not in the run (payload 0 is the default; m1_scale 1.0 is
    nominal), so the batch holds 2 variants, not 4; each outcome equals that run's alone.
    """
    import twin.scenarios.runs as runs
    from twin.scenarios.controllers import parse_controller
    from twin.scenarios.registry import get_scenario

    sizes = []
    batch = runs.run_batch

    def counted(**kw):
        sizes.append(len(kw["configs"]))
        return batch(**kw)

    monkeypatch.setattr(runs, "run_batch", counted)
    sc, spec = get_scenario("tracking"), parse_controller("smc")
    values = [{}, {"payload_mass": 0.3}, {"payload_mass": 0.0}, {"m1_scale": 1.0}]
    out = runs.run_variants(sc, spec, values, [0, 0, 0, 0], duration=SHORT_S)
    assert sizes == [2]
    alone = [runs.run_variants(sc, spec, [v], [0], duration=SHORT_S)[0] for v in values]
    assert sizes == [2, 1, 1, 1, 1]
    for a, b in zip(out, alone, strict=True):
        assert same(a.metrics, b.metrics)
    assert not same(out[0].metrics, out[1].metrics)  # the payload's run is another
    assert out[0] is not out[2]  # each copy its own outcome
    runs.run_variants(sc, spec, [{}, {}], [0, 1], duration=SHORT_S)
    assert sizes[-1] == 2  # another seed is another run
