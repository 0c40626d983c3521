"""MJCF files of the passive-jointed arm, shipped as package data.

Attributes:
    ROBOT_XML: Path of the robot file (the arm only).
    SCENE_XML: Path of the scene file (includes the robot; floor, light, cameras, integrator).
"""

from pathlib import Path

MODELS_DIR: Path = Path(__file__).resolve().parent
ROBOT_XML: Path = MODELS_DIR / "passive_arm.xml"
SCENE_XML: Path = MODELS_DIR / "scene.xml"

__all__ = ["MODELS_DIR", "ROBOT_XML", "SCENE_XML"]
