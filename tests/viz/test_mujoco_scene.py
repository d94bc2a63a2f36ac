"""The 3-D scene: geoms placed as in the MJCF, body poses equal to MuJoCo's kinematics."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from telerehab.robot.rehab_sim import load_model
from telerehab.viz.mujoco_scene import MujocoScene
from telerehab.viz.rerun_sink import time_columns

from .rrd import read_rrd


def test_poses_equal_mujoco_forward_kinematics(rng: np.random.Generator) -> None:
    model = load_model("rehab_drawer")
    scene = MujocoScene(model, "slave/world")
    names = [model.body(b).name for b in scene.moving]
    assert "link_s" in names and "ee" in names and "drawer/drawer" in names
    assert "base_link" not in names and "drawer/cabinet" not in names  # welded to the world
    qpos = model.key("home").qpos + rng.normal(0.0, 0.2, (4, model.nq))
    poses = scene.poses(qpos, sites=(model.site("grip").id,))
    data = mujoco.MjData(model)
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(poses.translation_m[i], data.xpos[list(scene.moving)],
                                   atol=1e-12)
        wxyz = data.xquat[list(scene.moving)]
        np.testing.assert_allclose(poses.quaternion_xyzw[i], wxyz[:, [1, 2, 3, 0]], atol=1e-12)
        np.testing.assert_allclose(poses.site_m[i, 0], data.site_xpos[model.site("grip").id],
                                   atol=1e-12)


def test_geoms_and_poses_are_logged_where_the_model_puts_them(tmp_path: Path) -> None:
    model = load_model("rehab_drawer")
    scene = MujocoScene(model, "slave/world")
    path = tmp_path / "scene.rrd"
    with rr.RecordingStream("telerehab", recording_id="scene") as rec:
        rec.save(path)
        scene.log_static(rec, model.key("home").qpos)
        qpos = np.repeat(model.key("home").qpos[None], 5, axis=0)
        t = np.arange(5) / 30.0
        scene.send_poses(rec, time_columns(t, np.arange(5) * 33), scene.poses(qpos))
    entities = read_rrd(path).entities
    for entity in scene.moving_entities:
        assert entities[entity.removeprefix("/")].rows == 5
    # link_l's capsule is fromto="0 0 0.03 0 0 0.24" (radius 0.055): Rerun's capsule starts at
    # its translation and runs ``length`` along its +z.
    capsule = entities["slave/world/link_l/capsule"].static_components
    start = np.array(capsule["Capsules3D:translations"][0][0])
    x, y, z, w = capsule["Capsules3D:quaternions"][0][0]
    axis = np.empty(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), np.array([w, x, y, z]))
    end = start + capsule["Capsules3D:lengths"][0][0] * axis
    ends = sorted([start.tolist(), end.tolist()], key=lambda p: p[2])
    np.testing.assert_allclose(ends, [[0.0, 0.0, 0.03], [0.0, 0.0, 0.24]], atol=1e-6)
    np.testing.assert_allclose(capsule["Capsules3D:radii"][0], [0.055], atol=1e-6)
    cabinet = entities["slave/world/drawer_cabinet/box"].static_components
    assert len(cabinet["Boxes3D:half_sizes"][0]) == 6  # top, bottom, sides, back, plinth
    assert entities["slave/world/drawer_cabinet"].static_rows == 1  # a fixed pose, once
    assert "slave/world/ground/plane" in entities
