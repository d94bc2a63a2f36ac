"""The patient side's signal columns, written once; every table and episode of it derives here.

Units are in the names. The slave's signal table (:data:`SLAVE_COLUMNS`) is what the slave
applied per tick, after safety; an RMKT episode keeps the station's part of it
(:data:`STATION_COLUMNS`, no link); an imitation run records the same state and contact
columns around what the skill commanded.
"""

from typing import Final

STATE_COLUMNS: Final = (
    "tick",
    "time_s",
    "wall_time_s",
    "s_m",
    "sd_m_s",
    "s_ref_m",
    "sd_ref_m_s",
)
"""When (tick, sim and wall time), where the end effector is and where it is asked to be."""

CONTACT_COLUMNS: Final = ("force_n", "drawer_m")
"""The interaction force at the wrist sensor and the drawer opening."""

_TRACKING_COLUMNS: Final = ("error_m", "off_axis_m")
_LINK_COLUMNS: Final = ("cmd_position_m", "cmd_velocity_m_s", "cmd_age_s", "hold")
_PASSIVITY_COLUMNS: Final = ("energy_in_j", "energy_out_j", "pc_dissipated_j")
GUARD_COLUMNS: Final = ("force_limit_active", "speed_limit_active")
"""1.0 at the ticks at which the safety layer's force or speed limit acted on the reference: a
point held under the limits by these is not judged stable (docs/stability.md)."""

SLAVE_COLUMNS: Final = (
    *STATE_COLUMNS,
    *CONTACT_COLUMNS,
    *_TRACKING_COLUMNS,
    *_LINK_COLUMNS,
    "limits_active",
    *GUARD_COLUMNS,
    "accepted",
    *_PASSIVITY_COLUMNS,
)
"""Columns of the slave's signal table: what was applied (after safety), per tick."""

STATION_COLUMNS: Final = tuple(
    c
    for c in SLAVE_COLUMNS
    if c not in (*_LINK_COLUMNS, *GUARD_COLUMNS, "accepted", *_PASSIVITY_COLUMNS)
)
"""The slave station's own applied state, without the link's and passivity's columns."""
