"""Open-loop replay of rig logs (docs/rig-logs.md): :class:`LogPlayer`, :func:`replay_batch`.

The logged D/A codes and brake commands drive the twin from the log's start state, at rest
(the encoders' zero is that state); the twin's sensors are then written in the log's own
format (``twin.sim.export.log_from_run``) and compared channel by channel, in counts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.controllers.base import ControllerBase, Observation
from twin.plant.arm import two_link
from twin.plant.config import PlantConfig
from twin.rig.logs import RigLog
from twin.scenarios.parameters import RunSetup, setup
from twin.sim.engine import BatchResult, run_batch, variant_result
from twin.sim.export import log_from_run, units
from twin.sim.log import SimResult


class LogPlayer(ControllerBase):
    """Open loop: sample k's torques are the log's D/A codes k, its brake commands row k.

    Args:
        log: The rig log (its sample rate must be the twin's), of any arm.
    """

    batched_params = True

    def __init__(self, log: RigLog) -> None:
        super().__init__()
        arm, unit = log.arm, units(log.arm)
        self.rate = log.sample_rate_hz
        dac = [f"dac_{arm.names[i]}" for i in arm.motor_index]
        # (N, r) [N m] and (N, nb): one column per motor and per brake
        self.torque = np.column_stack([log.counts[c] * unit[c][0] for c in dac])
        brakes = [f"brake_{arm.names[i]}" for i in arm.brake_index]
        self.brake = np.column_stack([log.counts[c] for c in brakes]).astype(bool)
        self._one = (self.torque.shape[1] == 1, self.brake.shape[1] == 1)
        self._out = np.zeros((1, self.torque.shape[1]))
        self._cmd = np.zeros((1, self.brake.shape[1]), dtype=bool)

    def _index(self, obs: Observation) -> int:
        return min(round(float(obs.t[0]) * self.rate), len(self.torque) - 1)

    def __call__(self, obs: Observation) -> NDArray[np.float64]:
        """The logged torques at the sample [N m], shape (B,) with one motor, else (B, r)."""
        if self._out.shape[0] != obs.t.shape[0]:
            self._out = np.zeros((obs.t.shape[0], self.torque.shape[1]))
        self._out[:] = self.torque[self._index(obs)]
        return self._out[:, 0] if self._one[0] else self._out

    def brake_command(self, obs: Observation) -> NDArray[np.bool_]:
        """The logged brake commands (True = engage), shape (B,) with one brake, else (B, nb)."""
        if self._cmd.shape[0] != obs.t.shape[0]:
            self._cmd = np.zeros((obs.t.shape[0], self.brake.shape[1]), dtype=bool)
        self._cmd[:] = self.brake[self._index(obs)]
        return self._cmd[:, 0] if self._one[1] else self._cmd


def start_state(log: RigLog, values: Mapping[str, Any]) -> tuple[float, ...]:
    """The (2n,) start state: each joint's logged start angle (else 0), at rest.

    On a two-link arm (z0, q0, zd0, qd0): ``--set z0/q0`` first, then the log's metadata,
    else 0; a log starts at rest, but the rates ``zd0``/``qd0`` may still be set.
    """
    arm = log.arm
    if not two_link(arm):
        return (*(float(log.start.get(j, 0.0)) for j in arm.names), *(0.0,) * arm.n)
    z0 = values.get("z0", log.z0 if log.z0 is not None else 0.0)
    q0 = values.get("q0", log.q0 if log.q0 is not None else 0.0)
    return (float(z0), float(q0), float(values.get("zd0", 0.0)), float(values.get("qd0", 0.0)))


def replay_setup(
    log: RigLog, values: Mapping[str, Any], base: PlantConfig | None = None
) -> RunSetup:
    """The run of a replay: the default plant (or ``base``) with ``values`` applied.

    Raises:
        ValueError: A bad value, a ``ctrl.``/fault parameter (a replay has no controller and
            replays the rig's faults as logged), or a log at another sample rate.
    """
    for name in values:
        if name.startswith("ctrl.") or name in ("fault", "fault_start"):
            raise ValueError(f"--set {name}: a replay has no controller and no scheduled fault")
    start = start_state(log, values)
    if not two_link(log.arm):
        state = [k for k in ("z0", "q0", "zd0", "qd0") if k in values]
        if state:
            raise ValueError(f"--set {state[0]}: the paper's start state; arm {log.arm.name!r} "
                             "starts from the log's start angles")  # fmt: skip
        run = setup(base or PlantConfig(), values, seed=0)
        run = dataclasses.replace(run, initial_state=start)
    else:
        run = setup(base or PlantConfig(), values, seed=0, initial_state=start)
    if run.config.sample_rate_hz != log.sample_rate_hz:
        raise ValueError(
            f"the log's sample rate {log.sample_rate_hz:g} Hz is not the twin's "
            f"{run.config.sample_rate_hz:g} Hz"
        )
    return run


def replay_batch(
    log: RigLog,
    configs: Sequence[PlantConfig],
    initial_state: Sequence[float],
    seed: int = 0,
    channels: Sequence[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> BatchResult:
    """Replays one log on B plants at once (one batch of the engine).

    Args:
        log: The rig log (N samples).
        configs: B plant configs.
        initial_state: (2n,) angles then rates at the first sample (the paper's: z, q, zd,
            qd) [rad, rad/s].
        seed: Seed of every variant (the tachometer noise).
        channels: Log channels to keep (None: all).
        progress: Thread-safe ``progress(simulated, total)`` [s]: the engine's
            per-simulated-second calls and its wall-time heartbeat (None: none).
    """
    size = len(configs)
    return run_batch(
        controller=LogPlayer(log),
        configs=configs,
        duration=len(log.t) / log.sample_rate_hz,
        initial_states=np.tile(np.asarray(initial_state, float), (size, 1)),
        brake_engaged=np.tile(LogPlayer(log).brake[0][:, None], (1, size)),
        seeds=[seed] * size,
        arm=log.arm,
        channels=channels,
        progress=progress,
        heartbeat=progress,
    )


@dataclasses.dataclass(frozen=True)
class Replay:
    """One log replayed.

    Attributes:
        name: The log's name (its file stem).
        rig: The rig's log.
        twin: The twin's run in the log format (shorter than ``rig`` if the run failed).
        result: The twin's run.
        failure: Why the run failed (one line), or None.
    """

    name: str
    rig: RigLog
    twin: RigLog
    result: SimResult
    failure: str | None


def replay(
    name: str,
    log: RigLog,
    run: RunSetup,
    progress: Callable[[float, float], None] | None = None,
) -> Replay:
    """Replays ``log`` open loop on the plant of ``run`` (its config, start state, seed).

    ``progress(simulated, total)`` [s] is thread-safe (see :func:`replay_batch`).
    """
    batch = replay_batch(log, [run.config], run.initial_state, run.seed, progress=progress)
    result = variant_result(batch, 0)
    failure = batch.failures[0]
    twin = log_from_run(result)
    return Replay(name, log, twin, result, None if failure is None else failure.reason)
