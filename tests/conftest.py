"""Shared fixtures and small test twin.controllers."""

from __future__ import annotations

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
def reproduced():
    """One ``twin reproduce`` shared by the tests that read its runs (about 15 s)."""
    from twin.scenarios.reproduce import reproduce

    return reproduce()
