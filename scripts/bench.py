"""Benchmark of the twin: ratios measured in one run on one machine (not a timed test).

Each figure is timed ``--repeats`` rounds; in a round a ratio's numerator and denominator
run back to back, so each round gives the ratio under one machine load.  The table shows
the ratio of the median times and the min / median / max of the per-round ratios (the
noise).  Ratios:

* ``single_vs_raw``: one closed-loop ``paper-sim`` SMC run with realistic sensors (and the
  Sec IV uncertainty) divided by a bare Python loop of ``mj_step`` over the same physics
  steps with no controller.  The raw loop replays the run's own torques (``ctrl`` and
  ``qfrc_applied`` set once per period), so it integrates the same trajectory with the
  same constraint work; ``single_vs_raw_idle`` is the same against a loop at zero torque.
* ``sweep_vs_rollout``: physics steps per second of a 256-variant closed-loop sweep
  (``run_batch``, tracking, SMC, payload masses 0..1.8 kg, realistic sensors) divided by an
  open-loop ``mujoco.rollout`` of the same models, steps and threads that replays the
  sweep's own torques (so it integrates the same trajectories with the same constraint
  work, as ``single_vs_raw`` does); ``sweep_vs_rollout_idle`` is the same against a
  rollout at zero torque (the arms at rest: the elbow's friction and the solver have less
  to do, so this figure also counts physics the rollout skips; before issue 17 it was the
  only one).
* ``sweep_vs_rollout_3r``: the same on ``planar-3r`` (three joints, two motors, a braked
  passive wrist, brake released): 256 variants of a batched PD on both motors
  (:class:`MotorPD`) against a rollout of the sweep's own torques; the issue's goal >= 0.7.
* ``vs_numpy_rk4``: the hand-written numpy RK4 peer (``scripts/numpy_rk4.py``) divided by
  the twin's ideal ``paper-sim`` SMC run (same controller, rate and physics step).
* ``logging_fraction``: writing the Rerun recording of the ``tracking`` scenario divided by
  running it.
* ``vec_speedup``: aggregate environment steps per second of the Gymnasium vector
  environment (``twin.gym.vector.TwinVectorEnv``, ``tracking``, N = 256 sub-environments,
  realistic sensors, one ``mujoco.batch`` call per step on 2 threads) divided by the
  single environment's (``twin.gym.env.TwinEnv``): the same steps, the same actions (a
  fixed sinusoid), ``N x`` the single environment's time over the vector environment's;
  the issue's goal >= 40.  ``vec_vs_rollout``: the vector environment's physics steps per
  second over an open-loop ``mujoco.rollout`` of the same models, steps and threads at
  the same torque (the physics alone: the ceiling of any environment on this model);
  ``vec_speedup`` can reach at most the single environment's step time over that
  rollout's time per environment step.

SIL figures (issue 20), each from one ``twin serve tracking`` run of 10 s (0.2 s with
``--quick``), not timed rounds: a run is a whole session, its figures are its own.

* ``sil_lockstep_py``: lockstep with the Python client ``twin sil-client --controller smc``:
  simulated seconds over the wall seconds of the exchange, as a multiple of real time; the
  issue's goal >= 1.5.  The client's process starts first and is warm (its imports and the
  law's compiled kernels loaded, about 2 s) before it is handed the serve's address; the
  wall time is its ``Client.run``, from the hello to the answer to the last frame.  The
  serve's own figure (its summary line, which also counts the serve's set-up, the wait for
  the hello, so the client's assembly, and writing the JSON) is printed beside it.
* ``sil_lockstep_c``: the same with ``examples/sil/smc_client`` (built with its Makefile into
  a temporary folder; skipped, with the reason, where there is no ``cc`` or ``make``); the
  wall time runs from its start to its exit, after the answer to the last frame.
* ``sil_realtime_c``: ``--mode realtime`` with the C client: missed samples as % of the
  samples, the frames' pacing error p99 and the round trip p99 [µs] from the serve's JSON;
  the issue's goals: misses <= 0.1 %, frames within 50 µs p99.

Round trips (p50 / p99) are printed for every SIL run.  A missed goal is marked ``MISSED``.

Usage: python scripts/bench.py [--repeats 5] [--json bench.json] [--quick] [--only vec,...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import selectors
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

sys.path.insert(0, str(Path(__file__).resolve().parent))

from numpy_rk4 import simulate_rk4

import twin
from twin.cli.output import write_rrd
from twin.controllers.passive import SlidingMode
from twin.controllers.references import CosineTracking
from twin.plant.arm import load_arm
from twin.plant.nominal import nominal_params
from twin.scenarios.runs import run_scenario
from twin.sim.engine import BatchResult, models_for, run_batch
from twin.sim.goal import Goal


def paired_times(fns: dict[str, Callable[[], Any]], repeats: int) -> dict[str, list[float]]:
    """Wall times of each ``fn()``, ``repeats`` rounds, every fn once per round, in turn.

    Each round times a ratio's numerator and denominator back to back, so a ratio taken
    within a round sees the same machine load: its spread over the rounds is the noise.
    One warm-up call of each fn first.
    """
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return times


def _single(repeats: int, duration: float) -> dict[str, list[float]]:
    """One closed-loop run against bare mj_step loops (its own torques, and zero torque)."""
    p, goal = nominal_params(), Goal(CosineTracking())
    cfg = twin.PlantConfig(uncertainty=True)
    model = twin.build_model(cfg)
    h = twin.resolve(model)
    n = round(duration * cfg.sample_rate_hz)

    def single() -> twin.SimResult:
        return twin.simulate(
            controller=SlidingMode(p), duration=duration, config=cfg, model=model, goal=goal
        )

    run = single()
    u, tau = run.log.u_applied / h.gear, run.log.tau_dist

    def raw_replay() -> None:
        data = mujoco.MjData(model)
        for k in range(n):
            data.ctrl[h.motor] = u[k]
            data.qfrc_applied[h.z_dof] = tau[k]
            for _ in range(cfg.substeps):
                mujoco.mj_step(model, data)

    def raw_idle() -> None:
        data = mujoco.MjData(model)
        for _ in range(n * cfg.substeps):
            mujoco.mj_step(model, data)

    return paired_times({"single": single, "raw_replay": raw_replay, "raw_idle": raw_idle}, repeats)


class MotorPD:
    """A batched PD of every motor joint of an arm toward 0.3 sin(2 pi t) [rad] (any r).

    The closed loop of ``sweep_vs_rollout_3r``: its law costs what a small user controller
    does (a few numpy operations on (B, r) arrays per sample); the passive joints swing.
    """

    def __init__(self, arm: Any, kp: float = 40.0, kd: float = 4.0) -> None:
        self.cols, self.kp, self.kd = list(arm.motor_index), kp, kd

    def reset(self) -> None:
        """Nothing to clear."""

    def __call__(self, obs: Any) -> np.ndarray:
        """The motors' torques [N m]: (B,) with one motor, else (B, r)."""
        target = 0.3 * np.sin(2.0 * np.pi * obs.t)[:, None]
        th, thd = obs.theta[:, self.cols], obs.thetad[:, self.cols]
        u = self.kp * (target - th) - self.kd * thd
        return u if u.shape[1] > 1 else u[:, 0]


def _sweep(
    repeats: int, sweep_duration: float, nsweep: int, arm: Any = None
) -> tuple[dict[str, list[float]], int]:
    """A closed-loop batched sweep against open-loop rollouts of the same models.

    The paper's arm (``arm`` None): the tracking scenario's SMC; another arm: :class:`MotorPD`
    (the figures' names then end ``_3r``).
    """
    configs = [twin.PlantConfig(payload_mass=m) for m in np.linspace(0.0, 1.8, nsweep)]
    models = models_for(configs, arm)
    substeps = configs[0].substeps
    ns = round(sweep_duration * configs[0].sample_rate_hz)
    n = 2 if arm is None else arm.n
    if arm is None:
        controller, goal = SlidingMode(nominal_params()), Goal(CosineTracking())
        keep = ("q", "z", "q_ref", "u_applied", "brake", "dac_saturated", "tach_saturated")
    else:
        controller, goal, keep = MotorPD(arm), None, None

    def sweep() -> BatchResult:
        return run_batch(
            controller=controller,
            configs=configs,
            duration=sweep_duration,
            initial_states=np.zeros((nsweep, 2 * n)),
            brake_engaged=np.zeros(nsweep, bool),
            seeds=list(range(nsweep)),
            goal=goal,
            models=models,
            nthread=2,
            channels=keep,
            arm=arm,
        )

    datas = [mujoco.MjData(models[0]) for _ in range(2)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((nsweep, mujoco.mj_stateSize(models[0], spec)))
    for i, m in enumerate(models):
        mujoco.mj_getState(m, mujoco.MjData(m), state0[i], spec)
    assert not any(c.uncertainty for c in configs)  # the motor's torque is all there is
    handles = twin.resolve(models[0], arm)
    log = sweep().log
    applied = log.layout.group("u_applied")
    # (B, N, nu): each motor's torque at the shaft, held over each period
    u = np.stack([log.arrays[c][:ns] / g for c, g in zip(applied, handles.gears, strict=True)])
    control = {
        "rollout": np.repeat(u.transpose(2, 1, 0), substeps, axis=1),  # the sweep's own torques
        "rollout_idle": np.zeros((nsweep, ns * substeps, models[0].nu)),  # the arm at rest
    }
    state_out = np.zeros((nsweep, ns * substeps, state0.shape[1]))
    suffix = "" if arm is None else "_3r"
    with rollout.Rollout(nthread=2) as pool:

        def open_loop(name: str) -> Callable[[], None]:
            return lambda: pool.rollout(models, datas, state0, control[name], state=state_out)

        fns = {"sweep": sweep, "rollout": open_loop("rollout")}
        if arm is None:
            fns["rollout_idle"] = open_loop("rollout_idle")
        times = paired_times(fns, repeats)
    return {f"{k}{suffix}": v for k, v in times.items()}, nsweep * ns * substeps


def _peer(repeats: int, duration: float) -> dict[str, list[float]]:
    """The twin's ideal paper-sim run against the hand-written numpy RK4 peer."""
    p, goal = nominal_params(), Goal(CosineTracking())
    ideal = twin.ideal_config(uncertainty=True)
    ideal_model = twin.build_model(ideal)

    def twin_ideal() -> None:
        twin.simulate(
            controller=SlidingMode(p), duration=duration, config=ideal, model=ideal_model,
            goal=goal,
        )  # fmt: skip

    def peer() -> None:
        simulate_rk4(SlidingMode(p), p, reference=CosineTracking(), duration=duration)

    return paired_times({"twin_ideal": twin_ideal, "numpy_rk4": peer}, repeats)


def _vec(repeats: int, steps: int, nvec: int) -> dict[str, list[float]]:
    """The Gymnasium single environment's steps against the vector environment's."""
    from twin.gym.env import TwinEnv
    from twin.gym.vector import TwinVectorEnv

    single, vector = TwinEnv("tracking"), TwinVectorEnv(nvec, "tracking")
    actions = 3.0 * np.sin(5.0 * np.arange(steps) / 2900.0)
    batched = np.repeat(actions[:, None, None], nvec, axis=1)
    models = vector.twins.core.models
    substeps = vector.twins.core.substeps
    gear = twin.resolve(models[0]).gear
    control = np.repeat(np.repeat(actions / gear, substeps)[None, :, None], nvec, axis=0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((nvec, mujoco.mj_stateSize(models[0], spec)))
    mujoco.mj_getState(models[0], mujoco.MjData(models[0]), state0[0], spec)
    state0[1:] = state0[0]
    datas = [mujoco.MjData(models[0]) for _ in range(2)]
    state_out = np.zeros((nvec, steps * substeps, state0.shape[1]))

    def gym_single() -> None:
        single.reset(seed=0)
        for a in actions[:, None]:
            single.step(a)

    def gym_vector() -> None:
        vector.reset(seed=0)
        for a in batched:
            vector.step(a)

    with rollout.Rollout(nthread=2) as pool:

        def gym_rollout() -> None:
            pool.rollout(models, datas, state0, control, state=state_out)

        fns = {"gym_single": gym_single, "gym_vector": gym_vector, "gym_rollout": gym_rollout}
        return paired_times(fns, repeats)


def _logging(repeats: int, duration: float) -> dict[str, list[float]]:
    """Writing the tracking scenario's recording against running it."""
    runs: list[Any] = []

    def scenario() -> None:
        runs[:] = [run_scenario("tracking", duration=duration)]

    out = Path("/tmp") / "bench_tracking.rrd"
    return paired_times(
        {"tracking_run": scenario, "tracking_rrd": lambda: write_rrd(out, runs[0])}, repeats
    )


#: s; generous bounds on the SIL runs' processes (a loaded machine imports slowly).
SIL_START_S = 120.0
SIL_RUN_S = 600.0
ROOT = Path(__file__).resolve().parents[1]

#: The Python client's process: warm first (imports, the law's kernels), then ready; it
#: runs ``twin sil-client ADDRESS ARGS...`` when it reads the serve's address on stdin, and
#: prints the wall seconds of the exchange (``Client.run``: the hello to the last answer).
PY_CLIENT = """
import sys, time
from twin.cli.main import main
from twin.scenarios.runs import run_scenario
from twin.sil.client import Client
run_scenario("tracking", ["smc"], duration=0.01)
spans, timed = [], Client.run
def run(self):
    start = time.perf_counter()
    try:
        return timed(self)
    finally:
        spans.append(time.perf_counter() - start)
Client.run = run
print("ready", flush=True)
address = sys.stdin.readline().strip()
status = main(["sil-client", address, *sys.argv[1:]])
print("exchange_s", *spans, flush=True)
sys.exit(status)
"""


def _first_line(proc: subprocess.Popen, what: str) -> str:
    """The first stdout line of ``proc`` within SIL_START_S (else RuntimeError)."""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout=SIL_START_S):
            raise RuntimeError(f"{what}: no first line within {SIL_START_S:g} s")
    return proc.stdout.readline()


def _build_c_client(folder: Path) -> Path | str:
    """smc_client built by examples/sil's Makefile in ``folder``, or why not."""
    for tool in ("cc", "make"):
        if shutil.which(tool) is None:
            return f"no `{tool}` on PATH: the C example cannot be built"
    build = folder / "sil"
    shutil.copytree(ROOT / "examples" / "sil", build, ignore=shutil.ignore_patterns("smc_client"))
    done = subprocess.run(["make", "-C", str(build)], capture_output=True, text=True)
    if done.returncode != 0:
        return f"make failed: {(done.stdout + done.stderr).strip().splitlines()[-1]}"
    return build / "smc_client"


def _sil_run(mode: str, seconds: float, client: str | Path, folder: Path) -> dict[str, Any]:
    """One ``twin serve tracking`` with a client (``py`` or the C binary): its figures.

    The serve (its JSON in ``folder``) runs in its own process group, killed by its id if
    anything is left at the end; the client by its pid.
    """
    out_json = folder / f"serve_{mode}.json"
    serve_cmd = [sys.executable, "-m", "twin", "serve", "tracking", "--duration", str(seconds)]
    serve_cmd += ["--mode", mode, "--json", str(out_json)]
    pipe = subprocess.PIPE
    server = subprocess.Popen(
        serve_cmd, stdout=pipe, stderr=pipe, text=True, start_new_session=True
    )
    proc = None
    try:
        if client == "py":
            args = ["--controller", "smc", "--duration", str(seconds)]
            py = [sys.executable, "-c", PY_CLIENT, *args]
            proc = subprocess.Popen(py, stdin=pipe, stdout=pipe, stderr=pipe, text=True)
            if _first_line(proc, "twin sil-client") != "ready\n":
                raise RuntimeError("twin sil-client: did not start")
        first = _first_line(server, "twin serve")
        found = re.fullmatch(r"listening on (\S+):(\d+)\n", first)
        if found is None:
            raise RuntimeError(f"twin serve: first line {first!r}")
        host, port = found.groups()
        start = time.perf_counter()
        if proc is None:
            proc = subprocess.Popen([str(client), host, port], stdout=pipe, stderr=pipe, text=True)
        else:
            proc.stdin.write(f"{host}:{port}\n")
            proc.stdin.flush()
        client_out, client_err = proc.communicate(timeout=SIL_RUN_S)
        wall = time.perf_counter() - start  # the C client's start and exit: about 1 ms
        spans = re.findall(r"exchange_s ([0-9.e+-]+)", client_out)
        if spans:  # the Python client's exchange, without its start-up and exit
            wall = float(spans[-1])
        _, serve_err = server.communicate(timeout=SIL_RUN_S)
    finally:
        if proc is not None and proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
    if proc.returncode != 0 or server.returncode != 0:
        raise RuntimeError(
            f"SIL {mode} run failed: client exit {proc.returncode} ({client_err.strip()}), "
            f"serve exit {server.returncode} ({serve_err.strip()})"
        )
    sil = json.loads(out_json.read_text())["sil"]
    said = re.search(r"([0-9.]+)x real time", serve_err)
    figures: dict[str, Any] = {
        "mode": mode,
        "simulated_s": seconds,
        "wall_s": wall,
        "real_time_factor": seconds / wall,
        "serve_real_time_factor": float(said.group(1)) if said else None,
        "samples": sil["samples"],
        "misses": sil["misses"],
        "misses_pct": 100.0 * sil["misses"] / sil["samples"],
        "rejected": sum(sil["rejected"].values()),
        "latency_p50_us": sil["latency_us"]["p50"],
        "latency_p99_us": sil["latency_us"]["p99"],
        "latency_max_us": sil["latency_us"]["max"],
    }
    if "pacing_us" in sil:
        figures["pacing_p99_us"] = sil["pacing_us"]["p99"]
        figures["pacing_max_us"] = sil["pacing_us"]["max"]
    return figures


def _sil(seconds: float, only: list[str] | None) -> dict[str, dict[str, Any]]:
    """The SIL figures of the groups asked for (every one by default), one run each."""
    wanted = [g for g in SIL_GROUPS if only is None or g in only]
    out: dict[str, dict[str, Any]] = {}
    built: Path | str | None = None
    with tempfile.TemporaryDirectory(prefix="bench_sil_") as tmp:
        folder = Path(tmp)
        for name in wanted:
            mode = "realtime" if "realtime" in name else "lockstep"
            if name.endswith("_py"):
                out[name] = _sil_run(mode, seconds, "py", folder)
                continue
            if built is None:
                built = _build_c_client(folder)
            if isinstance(built, str):
                out[name] = {"skipped": built}
                print(f"{name}: skipped: {built}", file=sys.stderr)
                continue
            out[name] = _sil_run(mode, seconds, built, folder)
    return out


#: The SIL figure groups (one serve run each; see the module).
SIL_GROUPS = ("sil_lockstep_py", "sil_lockstep_c", "sil_realtime_c")
#: The SIL goals: (group, figure, "<=" or ">=", bound).
SIL_GOALS = (
    ("sil_lockstep_py", "real_time_factor", ">=", 1.5),
    ("sil_realtime_c", "misses_pct", "<=", 0.1),
    ("sil_realtime_c", "pacing_p99_us", "<=", 50.0),
)

#: The figure groups of ``--only``, in the order they run.
GROUPS = ("single", "sweep", "sweep_3r", "peer", "logging", "vec", *SIL_GROUPS)

#: Each ratio as (numerator, denominator) of the timed figures (a rate ratio inverts).
RATIOS = {
    "single_vs_raw": ("single", "raw_replay"),
    "single_vs_raw_idle": ("single", "raw_idle"),
    "sweep_vs_rollout": ("rollout", "sweep"),  # steps/s of the sweep over the rollout's
    "sweep_vs_rollout_idle": ("rollout_idle", "sweep"),
    "sweep_vs_rollout_3r": ("rollout_3r", "sweep_3r"),  # the same on planar-3r, MotorPD
    "vs_numpy_rk4": ("numpy_rk4", "twin_ideal"),
    "logging_fraction": ("tracking_rrd", "tracking_run"),
    "vec_speedup": ("gym_single", "gym_vector"),  # x N: aggregate steps/s over the single's
    "vec_vs_rollout": ("gym_rollout", "gym_vector"),  # steps/s over the physics alone
}


#: Every goal, ``"<= X"`` or ``">= X"``: the ratios' (the issues') by name, the SIL
#: figures' (:data:`SIL_GOALS`) as ``group.figure``.
GOALS = {
    "single_vs_raw": "<= 2.5",
    "sweep_vs_rollout": ">= 0.8",
    "sweep_vs_rollout_3r": ">= 0.7",
    "vs_numpy_rk4": ">= 5",
    "logging_fraction": "<= 0.1",
    "vec_speedup": ">= 40",
    **{f"{g}.{k}": f"{op} {bound:g}" for g, k, op, bound in SIL_GOALS},
}


def met(value: float, goal: str) -> bool:
    """Whether ``value`` meets ``goal`` (``"<= X"``: at most X; ``">= X"``: at least X).

    Raises:
        ValueError: A goal that is not ``"<= X"`` or ``">= X"``.
    """
    op, bound = goal.split()
    if op not in ("<=", ">="):
        raise ValueError(f"expected a goal '<= X' or '>= X', got {goal!r}")
    return value <= float(bound) if op == "<=" else value >= float(bound)


def measured(ratios: dict[str, float], sil: dict[str, dict[str, Any]]) -> dict[str, float]:
    """The figures that have goals, by their :data:`GOALS` key (the SIL's as group.figure)."""
    out = dict(ratios)
    for name, figures in sil.items():
        out |= {f"{name}.{k}": v for k, v in figures.items() if f"{name}.{k}" in GOALS}
    return out


def missed_goals(values: dict[str, float], goals: dict[str, str]) -> list[str]:
    """The figures of ``values`` that miss their goal (:func:`met`), in order."""
    return [key for key, value in values.items() if key in goals and not met(value, goals[key])]


def goal_cell(key: str, value: float) -> str:
    """A figure's goal column: its goal, with ``**MISSED**`` when the value misses it; or -."""
    if key not in GOALS:
        return "-"
    return GOALS[key] + ("" if met(value, GOALS[key]) else " **MISSED**")


def bench(
    repeats: int,
    duration: float,
    sweep_duration: float,
    nsweep: int,
    nvec: int = 256,
    only: list[str] | None = None,
    sil_duration: float = 10.0,
) -> dict[str, Any]:
    """Measures every figure; returns them with the settings used.

    ``seconds`` are medians; ``ratios`` are ratios of those medians; ``spread`` gives the
    min / median / max of each ratio over the rounds (numerator and denominator timed in
    the same round).
    """
    vec_steps = round(sweep_duration * twin.PlantConfig().sample_rate_hz)
    groups = {
        "single": lambda: _single(repeats, duration),
        "sweep": lambda: _sweep(repeats, sweep_duration, nsweep)[0],
        "sweep_3r": lambda: _sweep(repeats, sweep_duration, nsweep, load_arm("planar-3r"))[0],
        "peer": lambda: _peer(repeats, duration),
        "logging": lambda: _logging(repeats, duration),
        "vec": lambda: _vec(repeats, vec_steps, nvec),
    }
    times: dict[str, list[float]] = {}
    for name in only or groups:
        if name in groups:
            times |= groups[name]()
    sil = _sil(sil_duration, only)
    steps = nsweep * vec_steps * twin.PlantConfig().substeps  # the sweep's physics steps
    scale = {"vec_speedup": nvec}  # the vector environment steps nvec at once
    sec = {name: statistics.median(values) for name, values in times.items()}
    spread = {}
    ratios = {k: v for k, v in RATIOS.items() if v[0] in times and v[1] in times}
    for key, (num, den) in ratios.items():
        rounds = [scale.get(key, 1) * a / b for a, b in zip(times[num], times[den], strict=True)]
        spread[key] = {
            "min": min(rounds),
            "median": statistics.median(rounds),
            "max": max(rounds),
        }
    ratio_values = {
        key: scale.get(key, 1) * sec[num] / sec[den] for key, (num, den) in ratios.items()
    }
    return {
        "machine": f"{platform.machine()}, {platform.python_version()}, mujoco "
        f"{mujoco.__version__}, numpy {np.__version__}",
        "settings": {
            "repeats": repeats,
            "duration_s": duration,
            "sweep_duration_s": sweep_duration,
            "sweep_variants": nsweep,
            "vec_envs": nvec,
            "vec_steps": vec_steps,
            "substeps": twin.PlantConfig().substeps,
            "sil_duration_s": sil_duration,
        },
        "seconds": sec,
        "ratios": ratio_values,
        "spread": spread,
        "goals": GOALS,
        "missed": missed_goals(measured(ratio_values, sil), GOALS),
        "absolute": _absolute(sec, duration, nsweep * sweep_duration, steps, nvec, vec_steps),
        "sil": sil,
    }


def _absolute(
    sec: dict[str, float], duration: float, simulated: float, steps: int, nvec: int, vec_steps: int
) -> dict[str, float]:
    """Real-time factors and rates of the figures measured (those in ``sec``)."""
    figures = {
        "single_real_time_factor": ("single", duration),
        "sweep_real_time_factor": ("sweep", simulated),
        "sweep_physics_steps_per_s": ("sweep", steps),
        "rollout_physics_steps_per_s": ("rollout", steps),
        "gym_single_steps_per_s": ("gym_single", vec_steps),
        "gym_vector_steps_per_s": ("gym_vector", nvec * vec_steps),
    }
    out = {key: amount / sec[name] for key, (name, amount) in figures.items() if name in sec}
    out["peak_memory_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def format_table(result: dict[str, Any]) -> str:
    """The measured ratios and absolute figures as a Markdown table.

    A figure that misses its goal reads ``**MISSED**`` beside the goal (:func:`goal_cell`,
    the ratios' and the SIL figures' alike).
    """
    spread = result["spread"]
    once = (
        f"; SIL: one {result['settings']['sil_duration_s']:g} s run each" if result["sil"] else ""
    )
    lines = [
        f"machine: {result['machine']} (this machine's figures, "
        f"{result['settings']['repeats']} rounds{once})",
        "| figure | measured | min | median | max | goal |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for key, value in result["ratios"].items():
        low, mid, high = (spread[key][k] for k in ("min", "median", "max"))
        cells = f"{value:.2f} | {low:.2f} | {mid:.2f} | {high:.2f}"
        lines.append(f"| {key} | {cells} | {goal_cell(key, value)} |")
    for key, value in result["absolute"].items():
        lines.append(f"| {key} | {value:,.1f} | | | | - |")
    lines += sil_rows(result["sil"])
    return "\n".join(lines)


def sil_rows(sil: dict[str, dict[str, Any]]) -> list[str]:
    """The SIL figures as rows of the table (one run each: no min / median / max)."""
    rows = []
    for name, f in sil.items():
        if "skipped" in f:
            rows.append(f"| {name} | skipped: {f['skipped']} | | | | - |")
            continue
        speed = f["real_time_factor"]
        said = f["serve_real_time_factor"]
        serve = "" if said is None else f" (the serve's summary: {said:.2f}x)"
        rows.append(
            f"| {name} real time factor | {speed:.2f}x{serve} | | | | "
            f"{goal_cell(f'{name}.real_time_factor', speed)} |"
        )
        rows.append(
            f"| {name} round trip p50 / p99 / max | {f['latency_p50_us']:.0f} / "
            f"{f['latency_p99_us']:.0f} / {f['latency_max_us']:.0f} us | | | | "
            f"{goal_cell(f'{name}.latency_p99_us', f['latency_p99_us'])} |"
        )
        misses = f"{f['misses']} of {f['samples']} ({f['misses_pct']:.3f} %)"
        rows.append(
            f"| {name} missed samples | {misses}, {f['rejected']} rejected | | | | "
            f"{goal_cell(f'{name}.misses_pct', f['misses_pct'])} |"
        )
        if "pacing_p99_us" in f:
            rows.append(
                f"| {name} frame pacing p99 / max | {f['pacing_p99_us']:.0f} / "
                f"{f['pacing_max_us']:.0f} us | | | | "
                f"{goal_cell(f'{name}.pacing_p99_us', f['pacing_p99_us'])} |"
            )
    return rows


def main() -> None:
    """Parses the arguments, runs the benchmark, prints and writes it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (median)")
    parser.add_argument("--json", type=Path, help="write the results as JSON")
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument(
        "--only",
        type=lambda text: text.split(","),
        help=f"figure groups, comma-separated (default all): {', '.join(GROUPS)}",
    )
    args = parser.parse_args()
    unknown = sorted(set(args.only or ()) - set(GROUPS))
    if unknown:
        parser.error(f"--only: unknown group(s) {', '.join(unknown)}; known: {', '.join(GROUPS)}")
    if args.quick:
        result = bench(1, 0.1, 0.05, 8, nvec=8, only=args.only, sil_duration=0.2)
    else:
        result = bench(args.repeats, 4.0, 1.0, 256, only=args.only)
    print(format_table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
