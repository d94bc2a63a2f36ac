"""Workspace bounds of the robot's inertia, for choosing and checking the TDE gain M̄."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from telerehab.config.slave import SlaveConfig
from telerehab.errors import ConfigError

F64 = NDArray[np.float64]
_SAMPLES = 400


@lru_cache(maxsize=4)
def min_diag_inertia(scene: str) -> tuple[float, ...]:
    """Smallest M_ii(q) of the true robot over joint space (sampled), per joint, in [kg·m²].

    Sampled at 400 seeded uniform configurations within the joint limits plus the home pose;
    the result is cached per scene.
    """
    from telerehab.robot.rehab_sim import load_model
    from telerehab.robot.robot_model import RobotDynamics, build_pinocchio_model

    mj = load_model(scene)
    dyn = RobotDynamics(build_pinocchio_model(mj))
    rng = np.random.default_rng(12345)
    lo = dyn.model.lowerPositionLimit
    hi = dyn.model.upperPositionLimit
    best = np.full(7, np.inf)
    for _ in range(_SAMPLES):
        q = rng.uniform(lo, hi)
        best = np.minimum(best, np.diag(dyn.mass_matrix(q)))
    return tuple(float(v) for v in best)


def tde_mbar_bound(cfg: SlaveConfig) -> tuple[float, ...]:
    """Upper bound 2·min_q M_ii(q) on each diagonal TDE gain M̄_ii, in [kg·m²] (references.md §2)."""
    return tuple(2.0 * v for v in min_diag_inertia(cfg.sim.scene))


def check_tde_bound(cfg: SlaveConfig, source: str) -> None:
    """Refuse an explicit M̄ outside 0 < M̄_ii < 2·min_q M_ii(q) (references.md §2).

    It needs the robot's model (400 mass matrices, cached per scene), so it runs where the
    robot is built (:class:`~telerehab.robot.station.SlaveStation`) and in ``telerehab config
    check``, not when a config is loaded.

    Args:
        cfg: the slave configuration.
        source: where the configuration came from (a file name), for the message.

    Raises:
        ConfigError: ``<source>: controller.tde.mbar_kg_m2[<i>] = <value>: must be > 0 and <
            <bound>``.
    """
    mbar = cfg.controller.tde.mbar_kg_m2
    if not mbar:
        return
    for i, (value, limit) in enumerate(zip(mbar, tde_mbar_bound(cfg), strict=True)):
        if not 0.0 < value < limit:
            raise ConfigError(
                f"{source}: controller.tde.mbar_kg_m2[{i}] = {value}: must be > 0 and < {limit:.6g}"
                " (twice the smallest M_ii over the workspace; larger diverges)"
            )


def default_mbar(cfg: SlaveConfig) -> F64:
    """The TDE gain in use: ``mbar_kg_m2`` or ``mbar_fraction`` × min M_ii, shape (7,)."""
    tde = cfg.controller.tde
    if tde.mbar_kg_m2:
        return np.array(tde.mbar_kg_m2, dtype=float)
    return tde.mbar_fraction * np.array(min_diag_inertia(cfg.sim.scene))
