"""The 2.9 kHz loop: determinism, failures that keep their data, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import twin
from twin.models import MODELS_DIR
from twin.plant.arm import load_arm
from twin.plant.mjcf import joint_address

from .conftest import FnController

PAPER_TOML = MODELS_DIR / "paper.toml"


def run(seed: int):
    return twin.simulate(
        controller=FnController(lambda t: 2.0 * math.sin(4 * t)),
        duration=1.0,
        seed=seed,
        brake_schedule=[(0.4, True), (0.7, False)],
    )


def test_same_seed_bit_identical():
    a, b = run(7), run(7)
    for key, value in a.log.as_dict().items():
        np.testing.assert_array_equal(value, b.log.as_dict()[key], err_msg=key)
    assert a.events == b.events and a.final_state == b.final_state


def test_seed_drives_the_tachometer_noise():
    a, b = run(7), run(8)
    assert not np.array_equal(a.log.zd_meas, b.log.zd_meas)
    np.testing.assert_array_equal(a.log.q_meas[:100], b.log.q_meas[:100])  # noise is tach only


def test_nonfinite_torque_raises_physics_error_and_keeps_log():
    ctrl = FnController(lambda t: float("nan") if t >= 0.5 else 1.0)
    with pytest.raises(twin.PhysicsError) as info:
        twin.simulate(controller=ctrl, duration=1.0)
    err = info.value
    assert err.t == pytest.approx(0.5, abs=1e-3)
    assert err.result.log.length == 1450  # samples 0 .. 1449 are kept
    assert np.all(np.isfinite(err.result.log.z))
    assert "t = 0.5" in str(err)


def test_divergence_raises_physics_error_and_keeps_log():
    # Negative damping on the elbow makes the plant unstable: its rate grows exponentially.
    model = twin.build_model(twin.ideal_config())
    h = twin.resolve(model)
    model.dof_damping[h.q_dof] = -0.05
    with pytest.raises(twin.PhysicsError) as info:
        twin.simulate(
            controller=FnController(lambda t: 1.0),
            duration=5.0,
            config=twin.ideal_config(),
            model=model,
        )
    err = info.value
    res = err.result
    assert 0 < res.log.length < 5 * 2900
    assert len(res.log.t) == res.log.length and np.all(np.isfinite(res.log.qd))
    assert err.t == pytest.approx(res.log.t[-1] + 1 / 2900)
    assert "diverged" in str(err)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (dict(substeps=0), "substeps"),
        (dict(substeps=2.5), "substeps"),
        (dict(payload_mass=-1.0), "payload_mass"),
        (dict(payload_mass=float("nan")), "payload_mass"),
        (dict(velocity_filter_hz=2000.0), "velocity_filter_hz"),
        (dict(ideal="yes"), "ideal"),
    ],
)
def test_bad_config_names_parameter(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        twin.PlantConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (dict(duration=0.0), "duration"),
        (dict(duration=-1.0), "duration"),
        (dict(duration=float("nan")), "duration"),
        (dict(initial_state=(0, 0, 0)), "initial_state"),
        (dict(seed=-3), "seed"),
    ],
)
def test_bad_simulate_arguments(kwargs, needle):
    args = dict(controller=FnController(lambda t: 0.0), duration=0.1) | kwargs
    with pytest.raises(ValueError, match=needle):
        twin.simulate(**args)


def test_unknown_joint_name():
    with pytest.raises(ValueError, match="unknown joint name 'wrist'; allowed: shoulder, elbow"):
        joint_address(twin.build_model(), "wrist")


def test_unreadable_or_wrong_arm_file(tmp_path):
    with pytest.raises(ValueError, match="neither a shipped arm"):
        load_arm(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_TOML.read_text().replace('kind = "passive"', 'kind = "free"'))
    with pytest.raises(ValueError, match=r"joint\[1\]\.kind: must be one of motor, passive"):
        load_arm(bad)


def test_negative_mass_in_description_is_rejected(tmp_path):
    bad = tmp_path / "neg.toml"
    bad.write_text(PAPER_TOML.read_text().replace("mass = 0.836", "mass = -0.836"))
    with pytest.raises(ValueError, match=r"link\[1\]\.mass: must be positive"):
        load_arm(bad)
