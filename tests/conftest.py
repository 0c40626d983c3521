"""Shared fixtures and small test twin.controllers."""

from __future__ import annotations

import fcntl
import pickle

import numpy as np
import pytest

import twin
from twin.controllers.base import Observation


class FnController:
    """Open-loop torque u(t) [N m]; batch of one."""

    def __init__(self, fn):
        self.fn = fn
        self.out = np.zeros(1)

    def reset(self) -> None:
        pass

    def __call__(self, obs: Observation) -> np.ndarray:
        self.out[0] = self.fn(float(obs.t[0]))
        return self.out


def square(amp: float, period: float):
    """amp * sign(cos(2 pi t / P)): the shoulder swings about its start without drifting."""
    return lambda t: amp * float(np.sign(np.cos(2.0 * np.pi * t / period)))


@pytest.fixture(scope="session")
def ideal_model():
    return twin.build_model(twin.ideal_config())


@pytest.fixture(scope="session")
def nominal_params(ideal_model):
    return twin.arm_params(ideal_model)


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory, worker_id):
    """One ``twin reproduce`` shared by the tests that read its runs (8-15 s).

    Computed once per test session: the pytest-xdist workers share it as a pickle in
    their common temporary folder, the first to come computing it under a file lock.
    """
    from twin.scenarios.reproduce import reproduce

    if worker_id == "master":  # not under xdist
        return reproduce()
    shared = tmp_path_factory.getbasetemp().parent / "reproduced.pickle"
    with open(f"{shared}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not shared.exists():
            part = shared.with_suffix(".part")
            part.write_bytes(pickle.dumps(reproduce(), protocol=pickle.HIGHEST_PROTOCOL))
            part.rename(shared)
        return pickle.loads(shared.read_bytes())


@pytest.fixture
def small_battery(monkeypatch):
    """Cuts the scorecard's battery to the first level of each criterion's part.

    For the tests of a card's plumbing (``--set``, ``--plant``, another arm's parts), not of
    its scores: on the paper's arm 16 runs instead of the quick battery's 48 (each run is
    still the battery's own, ``twin.score.run.jobs``).  Call it with the criteria to keep
    whole: ``small_battery(whole=("payload",))``.
    """
    from twin.score import run as score_run

    jobs = score_run.jobs

    def install(whole: tuple[str, ...] = ()) -> None:
        def first_of_each(kind, **kw):
            seen, out = set(), []
            for job in jobs(kind, **kw):
                if job.criterion in whole or (job.criterion, job.part) not in seen:
                    seen.add((job.criterion, job.part))
                    out.append(job)
            return out

        monkeypatch.setattr(score_run, "jobs", first_of_each)

    return install
