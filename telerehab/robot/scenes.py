"""Where the MJCF scenes live and which file each scene name means."""

from __future__ import annotations

import os
from pathlib import Path

from telerehab.errors import SceneError

SCENE_FILES = {
    "rehab_drawer": "rehab_drawer.xml",
    "sia5f": "motoman_sia5f/scene.xml",
    "drawer": "drawer/scene.xml",
}
ROBOT_FILE = "motoman_sia5f/sia5f.xml"
ROBOT_JOINTS = ("joint_s", "joint_l", "joint_e", "joint_u", "joint_r", "joint_b", "joint_t")


def scenes_dir() -> Path:
    """The folder holding the MJCF scenes: ``$TELEREHAB_SCENES`` or the checkout's ``scenes/``.

    Raises:
        SceneError: if the folder does not exist.
    """
    env = os.environ.get("TELEREHAB_SCENES")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "scenes"
    if not path.is_dir():
        raise SceneError(f"scenes folder {path} not found (set TELEREHAB_SCENES to its location)")
    return path


def scene_path(name: str) -> Path:
    """The MJCF file of a named scene.

    Raises:
        SceneError: for an unknown name (listing the valid ones) or a missing file.
    """
    if name not in SCENE_FILES:
        raise SceneError(f"unknown scene {name!r}; available scenes: {', '.join(SCENE_FILES)}")
    path = scenes_dir() / SCENE_FILES[name]
    if not path.is_file():
        raise SceneError(f"scene file {path} not found")
    return path
