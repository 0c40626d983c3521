"""The arm descriptions (``*.toml``) and the paper's generated MJCF, shipped as package data.

Attributes:
    MODELS_DIR: The folder of the shipped descriptions (``twin.plant.arm.arm_names``).
    PAPER_XML: The paper's arm and scene as one self-contained MJCF, generated from
        ``paper.toml`` (``twin arm paper --mjcf models/passive_arm.xml``).
    SCENE_XML, ROBOT_XML: Former names of the scene and robot files; both are now
        :data:`PAPER_XML` (the generator writes robot and scene as one file).
"""

from pathlib import Path

MODELS_DIR: Path = Path(__file__).resolve().parent
PAPER_XML: Path = MODELS_DIR / "passive_arm.xml"
SCENE_XML: Path = PAPER_XML
ROBOT_XML: Path = PAPER_XML

__all__ = ["MODELS_DIR", "PAPER_XML", "ROBOT_XML", "SCENE_XML"]
