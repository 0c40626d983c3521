"""Batched runs and sweeps: identical to single runs, failures isolated, files as it goes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import twin
from twin.controllers.passive import SlidingMode
from twin.controllers.references import CosineTracking
from twin.plant.nominal import nominal_params
from twin.scenarios.runs import run_scenario
from twin.sim.engine import run_batch, variant_result
from twin.sim.goal import Goal
from twin.sweeps.run import run_chunk, run_sweep
from twin.sweeps.spec import SweepSpec, read_sweep_file, variants


def test_mixed_batch_equals_single_runs_bit_for_bit():
    """Different plants, sensors and seeds in one batch: each variant's log equals its own run."""
    configs = [
        twin.PlantConfig(),
        twin.ideal_config(uncertainty=True),
        twin.PlantConfig(payload_mass=0.9, velocity_filter_hz=40.0),
        twin.PlantConfig(friction=False, tach_noise_std=0.003),
    ]
    states = np.array([[0, 0, 0, 0], [0.1, -0.2, 0, 0.5], [0, 0.3, 0.2, 0], [-0.5, 0, 0, 0]])
    seeds = [0, 1, 2, 3]
    p = nominal_params()
    batch = run_batch(
        controller=SlidingMode(p, lam=np.array([10, 8, 12, 10.0])),
        configs=configs,
        duration=0.5,
        initial_states=states,
        brake_engaged=np.zeros(4, bool),
        seeds=seeds,
        goal=Goal(CosineTracking()),
    )
    for i, cfg in enumerate(configs):
        alone = twin.simulate(
            controller=SlidingMode(p, lam=[10, 8, 12, 10.0][i]),
            duration=0.5,
            config=cfg,
            initial_state=states[i],
            seed=seeds[i],
            goal=Goal(CosineTracking()),
        )
        mine = variant_result(batch, i)
        for key, value in alone.log.as_dict().items():
            np.testing.assert_array_equal(mine.log.as_dict()[key], value, err_msg=f"{i} {key}")
        assert mine.events == alone.events


def test_failed_variant_does_not_stop_the_batch():
    class NanForOne:
        def __init__(self):
            self.inner = SlidingMode(nominal_params())

        def reset(self):
            self.inner.reset()

        def __call__(self, obs):
            u = self.inner(obs).copy()
            if obs.t[0] >= 0.1:
                u[1] = np.nan
            return u

    configs = [twin.PlantConfig()] * 3
    batch = run_batch(
        controller=NanForOne(),
        configs=configs,
        duration=0.3,
        initial_states=np.zeros((3, 4)),
        brake_engaged=np.zeros(3, bool),
        seeds=[0, 1, 2],
        goal=Goal(CosineTracking()),
    )
    assert batch.failures[0] is None and batch.failures[2] is None
    assert batch.failures[1].reason == "controller NanForOne returned a non-finite torque"
    assert batch.failures[1].t == pytest.approx(0.1, abs=1 / 2900)
    np.testing.assert_array_equal(batch.log.lengths, [870, 290, 870])


def test_sweep_variant_equals_twin_run(tmp_path):
    spec = SweepSpec(scenario="payload", grid={"payload_mass": (0.0, 0.9)}, duration=0.5, chunk=1)
    rows = run_chunk(spec, 0, 2)
    for row in rows:
        single = run_scenario(
            "payload",
            [row["controller"]],
            duration=0.5,
            values={"payload_mass": row["payload_mass"], "seed": row["variant"]},
        )
        metrics = single.runs[row["controller"]].metrics
        for key, value in metrics.items():
            assert row[key] == value, key  # bit-identical: same engine, B = 1 vs B = 2


def test_grid_and_monte_carlo_variants():
    spec = SweepSpec(
        scenario="tracking",
        grid={"ctrl.lam": (5.0, 10.0), "ctrl.phi": (1.0, 2.0)},
        controllers=("smc",),
    )
    assert variants(spec) == [
        {"ctrl.lam": 5.0, "ctrl.phi": 1.0},
        {"ctrl.lam": 5.0, "ctrl.phi": 2.0},
        {"ctrl.lam": 10.0, "ctrl.phi": 1.0},
        {"ctrl.lam": 10.0, "ctrl.phi": 2.0},
    ]
    mc = SweepSpec(scenario="tracking", samples=5, ranges={"payload_mass": (0.0, 1.0)}, seed=4)
    first, again = variants(mc), variants(mc)
    assert first == again and len(first) == 5
    assert all(0.0 <= v["payload_mass"] <= 1.0 for v in first)


def test_gain_sweep_changes_the_result():
    spec = SweepSpec(
        scenario="paper-sim", grid={"ctrl.lam": (5.0, 20.0)}, controllers=("smc",), duration=0.5
    )
    rows = run_chunk(spec, 0, 2)
    assert rows[0]["rms_error_deg"] != rows[1]["rms_error_deg"]


def test_sweep_writes_as_it_goes_and_keeps_finished_chunks(tmp_path, monkeypatch):
    import twin.sweeps.run as sw

    spec = SweepSpec(
        scenario="tracking",
        grid={"payload_mass": (0.0, 0.3, 0.6)},
        duration=0.2,
        chunk=1,
        controllers=("smc",),
    )
    real = sw.run_chunk
    calls = []

    def interrupted(spec, start, stop, progress=None):
        calls.append(start)
        if start == 2:
            raise KeyboardInterrupt
        return real(spec, start, stop, progress)

    monkeypatch.setattr(sw, "run_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path / "out")
    lines = (tmp_path / "out" / "variants.jsonl").read_text().splitlines()
    assert [json.loads(line)["variant"] for line in lines] == [0, 1]
    assert len((tmp_path / "out" / "variants.csv").read_text().splitlines()) == 3  # header + 2


def test_sweep_summary_files(tmp_path):
    spec = SweepSpec(scenario="tracking", grid={"payload_mass": (0.0, 0.5)}, duration=0.2)
    summary = run_sweep(spec, tmp_path)
    for name in ("variants.csv", "variants.jsonl", "summary.json", "summary.csv"):
        assert (tmp_path / name).is_file()
    assert not (tmp_path / "summary.rrd").exists()  # dropped for the PNGs (docs/sweeps.md)
    assert tmp_path / "sweep_rms_error_deg.png" in summary["pictures"]
    assert (tmp_path / "sweep_rms_error_deg.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    block = summary["controllers"]["smc"]["metrics"]["rms_error_deg"]
    assert block["n"] == 2 and block["median"] <= block["p95"] <= block["max"]
    assert json.loads((tmp_path / "summary.json").read_text())["variants"] == 2


MEMORY_PROBE = """
import sys, tracemalloc
from pathlib import Path
import numpy as np
from twin.sweeps.run import run_sweep
from twin.sweeps.spec import SweepSpec

def spec(n):
    grid = {"payload_mass": tuple(np.linspace(0, 1, n))}
    return SweepSpec(scenario="tracking", grid=grid, duration=0.3, chunk=2, controllers=("smc",))

def peak(n):
    tracemalloc.start()
    run_sweep(spec(n), Path(sys.argv[1]) / f"m{n}", pictures=False)  # a figure's canvas is larger
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return top

run_sweep(spec(8), Path(sys.argv[1]) / "warm", pictures=False)
print(peak(2), peak(8))
"""


def test_memory_is_flat_in_the_number_of_chunks(tmp_path):
    """The peak of a sweep's traced memory does not grow with its chunks.

    Measured in a fresh process, as a user's ``twin sweep`` runs, after an untraced run of
    the larger sweep: the first run of a code path in a process imports modules and
    compiles (or loads) numba kernels, some 31 MB (measured), which would otherwise land in
    whichever measurement meets it first (in the small one the test could not fail).  In
    the suite's own process, on a worker that had run other test files first, the large
    one came out 4.29-4.30 MB against 0.43 MB in 2 of 6 fresh-clone runs, warm-up or not;
    alone, or in a fresh process, the peaks are 433, 451, 468 kB for 2, 8, 16 variants
    (also with the garbage collector off).  What state of that process adds the 3.9 MB was
    not found (left for the next stop); the property tested is the sweep's, so it is
    measured where no other test's state is.
    """
    proc = subprocess.run(
        [sys.executable, "-c", MEMORY_PROBE, str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    small, large = (int(x) for x in proc.stdout.split())
    # 4x the variants in 4x the chunks: the peak is one chunk's logs (plus the final
    # summary's few floats per row); 1.5x leaves room for allocator noise.
    assert large < 1.5 * small


def test_toml_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        'scenario = "payload"\ncontrollers = ["smc"]\nduration = 0.5\n'
        "[grid]\npayload_mass = [0.0, 0.9]\n[monte_carlo]\nsamples = 2\n"
        "[monte_carlo.ranges]\nuncertainty_f = [0.0, 0.5]\n"
    )
    spec = read_sweep_file(path)
    assert spec.scenario == "payload" and spec.controllers == ("smc",)
    assert len(variants(spec)) == 4


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("scenario = 'payload'\n[grid]\nmass = [1.0]\n", "unknown parameter 'mass'"),
        ("scenario = 'payload'\n[grid]\n", "empty sweep"),
        ("scenario = 'payload'\n[grid]\npayload_mass = [-1.0]\n", "must be in [0, 8.36] kg"),
        ("scenario = 'payload'\n[grid]\npayload_mass = []\n", "has no values"),
        ("scenario = 'payload\n", "does not parse"),
        ("scenario = 'payload'\nfoo = 1\n[grid]\npayload_mass = [1.0]\n", "unknown key 'foo'"),
        ("scenario = 'payload'\n[monte_carlo]\nsamples = -2\n", "non-negative"),
    ],
)
def test_bad_sweep_files_exit_2(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin",
            "sweep",
            "--file",
            str(path),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_failed_variant_is_recorded_and_the_sweep_goes_on(tmp_path):
    law = tmp_path / "nan_second.py"
    law.write_text(
        "import numpy as np\n"
        "from twin.controllers.passive import SlidingMode\n"
        "class NanSecond(SlidingMode):\n"
        "    def __call__(self, obs):\n"
        "        u = super().__call__(obs).copy()\n"
        "        u[1] = np.nan\n"
        "        return u\n"
    )
    spec = SweepSpec(
        scenario="tracking",
        grid={"payload_mass": (0.0, 0.3, 0.6)},
        duration=0.2,
        controllers=(f"{law}:NanSecond",),
    )
    rows = run_chunk(spec, 0, 3)
    assert [r["failed"] for r in rows] == [False, True, False]
    assert rows[1]["reason"] == "controller NanSecond returned a non-finite torque"
    assert "rms_error_deg" in rows[0] and "rms_error_deg" not in rows[1]


def test_brake_catch_sweep_variant_equals_twin_run():
    """The scenario's initial state (elbow at 10 rad/s) reaches sweep variants too."""
    spec = SweepSpec(scenario="brake-catch", grid={"brake_holding_torque": (8.0, 16.0)}, chunk=2)
    rows = run_chunk(spec, 0, 2)
    for row in rows:
        values = {"brake_holding_torque": row["brake_holding_torque"], "seed": row["variant"]}
        single = run_scenario("brake-catch", values=values).runs["none"].metrics
        for key, value in single.items():
            assert row[key] == value, key  # bit-identical: same engine, B = 1 vs B = 2
    assert rows[0]["stop_time_s"] > 1.8 * rows[1]["stop_time_s"]  # half the torque: ~2x
