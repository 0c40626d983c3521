"""Controllers for the passive-jointed arm (numpy only; never import mujoco)."""

from twin.controllers.base import Controller, NoControl, Observation

__all__ = ["Controller", "NoControl", "Observation"]
