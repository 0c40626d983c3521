"""One run of the 2.9 kHz sample-and-hold loop: :func:`simulate`.

It is the batched loop of ``twin.sim.engine`` with one variant, so a single run and the same
variant inside a sweep give bit-identical logs.  Per control sample the controller gets
the sampled sensors, its torque goes through the D/A and is held for ``substeps`` RK4
steps; the Sec IV uncertainty torque, when on, is computed from the state at the sample
and held over the period too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from twin.controllers.base import Controller
from twin.plant.arm import paper_arm
from twin.plant.config import PlantConfig
from twin.rig.faults import Fault, as_faults
from twin.sim.engine import run_batch, variant_result
from twin.sim.goal import Goal
from twin.sim.log import PhysicsError, SimResult

MAX_SAMPLES = 100_000_000


def check_duration(duration: float, rate: float) -> int:
    """The samples of a run of ``duration`` [s] at ``rate`` [Hz].

    Raises:
        ValueError: Not a finite number > 0, or outside 1 to :data:`MAX_SAMPLES` samples.
    """
    if isinstance(duration, bool) or not isinstance(duration, int | float):
        raise ValueError(f"duration must be a number of seconds, got {duration!r}")
    if not math.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be finite and > 0 s, got {duration!r}")
    n = round(duration * rate)
    if n < 1 or n > MAX_SAMPLES:
        raise ValueError(f"duration gives {n} samples; allowed 1 to {MAX_SAMPLES}")
    return n


def check_seed(seed: int) -> None:
    """Raises ValueError unless ``seed`` is a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")


def simulate(
    *,
    controller: Controller,
    duration: float,
    config: PlantConfig | None = None,
    initial_state: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    brake_engaged: bool = False,
    brake_schedule: Sequence[tuple[float, bool]] = (),
    seed: int = 0,
    goal: Goal | None = None,
    model: mujoco.MjModel | None = None,
    progress: Callable[[float, float], None] | None = None,
    faults: Sequence[Fault | str] = (),
) -> SimResult:
    """Runs the closed loop for ``duration`` seconds and returns the log.

    Args:
        controller: Torque law called at every sample (see ``twin.controllers.base``).
        duration: Simulated time [s]; round(duration * rate) samples are taken.
        config: Plant options (default: realistic ``PlantConfig()``).
        initial_state: (z, q, zd, qd) at t = 0 [rad, rad, rad/s, rad/s].
        brake_engaged: Brake state at t = 0 (applied without latency; also engaged when
            the controller declares ``elbow_locked_at_start``).
        brake_schedule: (time [s], engage) commands, subject to latency.
        seed: Seed of the run's single ``numpy.random.Generator``.
        goal: The reference and targets the controller sees (default: none, NaN).
        model: A model compiled for ``config`` (default: built from the MJCF).
        progress: Called as ``progress(simulated, total)`` [s] once per simulated second.
        faults: Scheduled faults, as :class:`twin.rig.faults.Fault` or their text
            ``NAME[:JOINT][=VALUE]@START[+DURATION]`` (``twin.rig.faults``).

    Returns:
        The :class:`SimResult`.

    Raises:
        ValueError: Invalid arguments (each names the parameter and its value).
        ControllerError: The controller breaks its contract before the first step.
        PhysicsError: The run failed (diverged, or the controller failed or returned a
            non-finite torque); ``err.result`` keeps the log so far.
    """
    config = config or PlantConfig()
    check_duration(duration, config.sample_rate_hz)
    state = np.asarray(initial_state, dtype=float)
    if state.shape != (4,) or not np.all(np.isfinite(state)):
        raise ValueError(
            f"initial_state must be 4 finite numbers (z, q, zd, qd), got {initial_state!r}"
        )
    scheduled = as_faults(faults, paper_arm())
    check_seed(seed)
    if model is not None and not math.isclose(
        model.opt.timestep * config.substeps, config.period, rel_tol=1e-12
    ):
        raise ValueError(
            f"model timestep {model.opt.timestep!r} s is not period / substeps = "
            f"{config.period / config.substeps!r} s"
        )
    batch = run_batch(
        controller=controller,
        configs=[config],
        duration=duration,
        initial_states=state[None, :],
        brake_engaged=np.array([bool(brake_engaged)]),
        brake_schedule=brake_schedule,
        seeds=[int(seed)],
        goal=goal,
        models=None if model is None else [model],
        progress=progress,
        faults=[scheduled],
    )
    result = variant_result(batch, 0)
    failure = batch.failures[0]
    if failure is not None:
        raise PhysicsError(failure.reason, failure.t, failure.state, result, failure.trace)
    return result
