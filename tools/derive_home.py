"""Derive the SIA5F `home` keyframe: the grip site on the closed drawer's handle, same orientation.

One-off script (its output is pasted into scenes/rehab_drawer.xml); damped least squares IK in
MuJoCo with a posture term, also checking that the fully open handle position is reachable.
"""

import sys

import mujoco
import numpy as np

SCENE = "scenes/rehab_drawer.xml"


def solve(m: mujoco.MjModel, d: mujoco.MjData, target_pos: np.ndarray, target_mat: np.ndarray,
          q_seed: np.ndarray) -> np.ndarray:
    q = q_seed.copy()
    sid = m.site("grip").id
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    for _ in range(2000):
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        err_p = target_pos - d.site_xpos[sid]
        cur = d.site_xmat[sid].reshape(3, 3)
        rel = target_mat @ cur.T
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rel.ravel())
        err_r = np.zeros(3)
        mujoco.mju_quat2Vel(err_r, quat, 1.0)
        mujoco.mj_jacSite(m, d, jacp, jacr, sid)
        J = np.vstack([jacp[:, :7], jacr[:, :7]])
        e = np.concatenate([err_p, err_r])
        lam = 1e-3
        dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
        N = np.eye(7) - np.linalg.pinv(J) @ J
        dq += N @ (0.1 * (q_seed - q))
        q = q + 0.5 * dq
        if np.linalg.norm(e) < 1e-10:
            break
    return q


def main() -> int:
    m = mujoco.MjModel.from_xml_path(SCENE)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    target = d.site("drawer/handle_grip")
    tpos = target.xpos.copy()
    tmat = target.xmat.reshape(3, 3).copy()
    seed = np.array([0.0, 0.3, 0.0, 1.0, 0.0, 0.7, 0.0])
    q_home = solve(m, d, tpos, tmat, seed)
    q_open = solve(m, d, tpos - np.array([0.25, 0, 0]), tmat, q_home)
    for name, q in (("home", q_home), ("open", q_open)):
        d.qpos[:7] = q
        mujoco.mj_forward(m, d)
        lo, hi = m.jnt_range[:7].T
        margin = np.min(np.minimum(q - lo, hi - q))
        print(name, " ".join(f"{v:.6f}" for v in q), "grip", d.site("grip").xpos,
              f"joint-limit margin {np.degrees(margin):.1f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
