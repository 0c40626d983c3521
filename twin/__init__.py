"""Digital twin of the passive-jointed two-link arm (MuJoCo)."""

from twin.config import PlantConfig, ideal_config
from twin.log import Event, Log, PhysicsError, SimResult
from twin.loop import simulate
from twin.model import build_model, resolve
from twin.params import ArmParams, arm_params

__all__ = [
    "ArmParams",
    "Event",
    "Log",
    "PhysicsError",
    "PlantConfig",
    "SimResult",
    "arm_params",
    "build_model",
    "ideal_config",
    "resolve",
    "simulate",
]
