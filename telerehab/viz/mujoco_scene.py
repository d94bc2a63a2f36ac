"""A MuJoCo model drawn in Rerun: its geoms once as static primitives, its body poses per frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

F64 = NDArray[np.float64]

_FLOOR_HALF_M: Final = 0.75
"""Half the side of the square drawn for an (infinite) ground plane [m]."""


def body_entity(root: str, model: mujoco.MjModel, body: int) -> str:
    """The entity of a body: ``<root>/<name>`` with ``/`` in MuJoCo names turned into ``_``.

    Every body is a direct child of ``root`` (its pose is logged in the world frame), so a
    prefixed name such as ``drawer/handle`` must not nest under another body's entity.
    """
    name = model.body(body).name or f"body{body}"
    return f"{root}/{name.replace('/', '_')}"


def _xyzw(quat_wxyz: F64) -> F64:
    """MuJoCo's (w, x, y, z) quaternions as Rerun's (x, y, z, w), shape (..., 4)."""
    out: F64 = np.concatenate([quat_wxyz[..., 1:], quat_wxyz[..., :1]], axis=-1)
    return out


def _rgba(model: mujoco.MjModel, geom: int) -> NDArray[np.uint8]:
    """The geom's colour (its material's when it has one), as 8-bit RGBA."""
    mat = int(model.geom_matid[geom])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom]
    out: NDArray[np.uint8] = np.clip(np.round(rgba * 255.0), 0, 255).astype(np.uint8)
    return out


@dataclass(frozen=True, slots=True)
class BodyPoses:
    """World poses of the moving bodies at some frames.

    Attributes:
        translation_m: positions, shape (n_frames, n_moving, 3) [m].
        quaternion_xyzw: orientations, shape (n_frames, n_moving, 4).
        site_m: positions of the requested sites, shape (n_frames, n_sites, 3) [m].
    """

    translation_m: F64
    quaternion_xyzw: F64
    site_m: F64


class MujocoScene:
    """Draws a model's geoms and moves its bodies from joint positions.

    Each body with geoms becomes the entity :func:`body_entity`; its geoms are logged once,
    as static primitives in the body frame (boxes, capsules, cylinders, ellipsoids, meshes; a
    ground plane as a square). Bodies welded to the world get a static pose; the others get a
    :class:`BodyPoses` row per frame, sent with one ``send_columns`` per body for a whole batch
    of frames. Poses come from forward kinematics of a private ``MjData`` on the given joint
    positions, so nothing is read from the simulation being drawn.

    Args:
        model: the compiled model (its geometry; the kinematics use a copy of nothing else).
        root: the entity under which the bodies go.
    """

    def __init__(self, model: mujoco.MjModel, root: str) -> None:
        self.model = model
        self.root = root
        self.data = mujoco.MjData(model)
        drawn = sorted({int(b) for b in model.geom_bodyid})
        self.moving: tuple[int, ...] = tuple(
            b for b in drawn if b != 0 and int(model.body_weldid[b]) != 0
        )
        self.fixed: tuple[int, ...] = tuple(b for b in drawn if b not in self.moving)
        self.moving_entities = tuple(body_entity(root, model, b) for b in self.moving)

    # ----------------------------------------------------------------------------- static
    def log_static(self, rec: rr.RecordingStream, qpos: F64 | None = None) -> None:
        """Log every geom, and the poses of the bodies fixed to the world.

        Args:
            rec: the stream.
            qpos: joint positions for the fixed bodies' kinematics, shape (nq,) (default: the
                model's reference configuration).
        """
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0 if qpos is None else qpos
        mujoco.mj_kinematics(m, d)
        for body in self.fixed + self.moving:
            entity = body_entity(self.root, m, body) if body != 0 else f"{self.root}/ground"
            self._log_geoms(rec, entity, body)
            if body in self.fixed and body != 0:
                rec.log(
                    entity,
                    rr.Transform3D(
                        translation=d.xpos[body].copy(),
                        quaternion=rr.Quaternion(xyzw=_xyzw(d.xquat[body].copy())),
                    ),
                    static=True,
                )

    def _log_geoms(self, rec: rr.RecordingStream, entity: str, body: int) -> None:
        m = self.model
        geoms = np.flatnonzero(m.geom_bodyid == body)
        kinds: dict[str, list[int]] = {}
        for g in geoms:
            kinds.setdefault(mujoco.mjtGeom(int(m.geom_type[g])).name, []).append(int(g))
        solid = rr.components.FillMode.Solid
        for kind, ids in kinds.items():
            pos = m.geom_pos[ids].copy()
            quat = _xyzw(m.geom_quat[ids].copy())
            size = m.geom_size[ids].copy()
            colors = np.stack([_rgba(m, g) for g in ids])
            names = [m.geom(g).name or f"geom{g}" for g in ids]
            path = f"{entity}/{kind.removeprefix('mjGEOM_').lower()}"
            if kind == "mjGEOM_BOX":
                rec.log(
                    path,
                    rr.Boxes3D(half_sizes=size, centers=pos, quaternions=quat, colors=colors,
                               labels=names, show_labels=False, fill_mode=solid),
                    static=True,
                )
            elif kind == "mjGEOM_CAPSULE":
                # MuJoCo: centred on pos, axis z, half-length size[1]; Rerun: from the origin
                # along +z for ``length``. Start at pos − R ẑ·h.
                half = size[:, 1]
                axes = np.stack([_rotate_z(m.geom_quat[g]) for g in ids])
                rec.log(
                    path,
                    rr.Capsules3D(lengths=2.0 * half, radii=size[:, 0],
                                  translations=pos - axes * half[:, None], quaternions=quat,
                                  colors=colors, labels=names, show_labels=False),
                    static=True,
                )
            elif kind == "mjGEOM_CYLINDER":
                rec.log(
                    path,
                    rr.Cylinders3D(lengths=2.0 * size[:, 1], radii=size[:, 0], centers=pos,
                                   quaternions=quat, colors=colors, labels=names,
                                   show_labels=False, fill_mode=solid),
                    static=True,
                )
            elif kind in ("mjGEOM_SPHERE", "mjGEOM_ELLIPSOID"):
                half_sizes = size if kind == "mjGEOM_ELLIPSOID" else np.repeat(size[:, :1], 3, 1)
                rec.log(
                    path,
                    rr.Ellipsoids3D(half_sizes=half_sizes, centers=pos, quaternions=quat,
                                    colors=colors, labels=names, show_labels=False,
                                    fill_mode=solid),
                    static=True,
                )
            elif kind == "mjGEOM_PLANE":
                half = np.array([[_FLOOR_HALF_M, _FLOOR_HALF_M, 0.001]] * len(ids))
                rec.log(
                    path,
                    rr.Boxes3D(half_sizes=half, centers=pos - [0.0, 0.0, 0.001], quaternions=quat,
                               colors=[(60, 70, 80, 255)] * len(ids), fill_mode=solid),
                    static=True,
                )
            elif kind == "mjGEOM_MESH":
                for geom in ids:
                    self._log_mesh(rec, f"{entity}/mesh_{geom}", geom)

    def _log_mesh(self, rec: rr.RecordingStream, path: str, geom: int) -> None:
        m = self.model
        mesh = int(m.geom_dataid[geom])
        v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, m.geom_quat[geom])
        # x_body = p_geom + R_geom x_mesh
        verts = m.geom_pos[geom] + m.mesh_vert[v0 : v0 + nv] @ rot.reshape(3, 3).T
        rec.log(
            path,
            rr.Mesh3D(vertex_positions=verts, triangle_indices=m.mesh_face[f0 : f0 + nf],
                      albedo_factor=_rgba(m, geom)),
            static=True,
        )

    # ----------------------------------------------------------------------------- frames
    def poses(self, qpos: F64, sites: tuple[int, ...] = ()) -> BodyPoses:
        """World poses of the moving bodies (and positions of some sites) for joint positions.

        Args:
            qpos: joint positions, shape (n_frames, nq).
            sites: site ids whose positions to return.

        Returns:
            The poses, (n_frames, n_moving, ·) and (n_frames, n_sites, 3).
        """
        m, d = self.model, self.data
        frames = np.atleast_2d(qpos)
        moving = list(self.moving)
        n = frames.shape[0]
        pos = np.empty((n, len(moving), 3))
        quat = np.empty((n, len(moving), 4))
        site_m = np.empty((n, len(sites), 3))
        for i, q in enumerate(frames):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            pos[i] = d.xpos[moving]
            quat[i] = d.xquat[moving]
            site_m[i] = d.site_xpos[list(sites)]
        return BodyPoses(pos, _xyzw(quat), site_m)

    def send_poses(
        self, rec: rr.RecordingStream, indexes: list[rr.TimeColumn], poses: BodyPoses
    ) -> None:
        """Send a batch of frames: one ``send_columns`` per moving body.

        Args:
            rec: the stream.
            indexes: the frames' timelines, each of length n_frames.
            poses: from :meth:`poses`.
        """
        for j, entity in enumerate(self.moving_entities):
            rec.send_columns(
                entity,
                indexes=indexes,
                columns=rr.Transform3D.columns(
                    translation=poses.translation_m[:, j], quaternion=poses.quaternion_xyzw[:, j]
                ),
            )


def _rotate_z(quat_wxyz: F64) -> F64:
    """The rotated z axis R(q) ẑ, shape (3,)."""
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.array([0.0, 0.0, 1.0]), quat_wxyz)
    return out
