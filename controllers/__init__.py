"""Controllers for the passive-jointed arm (numpy only; never import mujoco)."""

from controllers.base import Controller, NoControl, Observation

__all__ = ["Controller", "NoControl", "Observation"]
