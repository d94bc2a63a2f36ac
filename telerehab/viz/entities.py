"""Entity paths and timeline names of a session's recording, in one place."""

from __future__ import annotations

from typing import Final, Literal

Role = Literal["master", "slave"]

SIM_TIME: Final = "sim_time"
"""Simulated time of the logging process, a duration [s] (the table's ``time_s``)."""
TICK: Final = "tick"
"""The logging process's control-loop tick, a sequence."""
WALL_TIME: Final = "wall_time"
"""Unix time at the tick, a timestamp: the clock both processes share in real time."""

WORLD: Final = "slave/world"
"""The slave's 3-D scene: ``<WORLD>/<body>`` per MuJoCo body, its geoms below it."""
WRIST_FORCE: Final = f"{WORLD}/wrist_force"
PATIENT_SPRING: Final = f"{WORLD}/patient_spring"
DEVICE: Final = "master/device"
"""The master's haptic device in its own space (its axis along x, metres)."""
LEARNING: Final = "learning"
"""Where the learning views look (demonstrations, GMM, GMR) by default."""


def signals(role: Role) -> str:
    """``<role>/signals``: one scalar series per signal-table column."""
    return f"{role}/signals"


def link(role: Role) -> str:
    """``<role>/link``: the receiver's counters and one-way delay."""
    return f"{role}/link"


def loop(role: Role) -> str:
    """``<role>/loop``: loop timing (lateness of each tick start)."""
    return f"{role}/loop"


def events(role: Role) -> str:
    """``<role>/events``: state changes as text lines."""
    return f"{role}/events"


LINK_FIELDS: Final = (
    "received",
    "accepted",
    "dropped",
    "late",
    "out_of_order",
    "rejected",
    "stream_restarts",
    "sent_lost",
    "delay_p50_ms",
    "delay_p99_ms",
    "delay_max_ms",
)
"""Series under ``<role>/link``: counts since the start, delay over the receiver's window."""

LATENESS: Final = "lateness_ms"
"""Series under ``<role>/loop``: how late each tick started [ms], real time only."""

TIME_SERIES_GROUPS: Final[tuple[tuple[str, tuple[str, ...]], ...]] = (
    (
        "Positions [m]",
        (
            "slave/signals/s_m",
            "slave/signals/s_ref_m",
            "slave/signals/drawer_m",
            "master/signals/cmd_position_m",
        ),
    ),
    (
        "Velocities [m/s]",
        (
            "slave/signals/sd_m_s",
            "slave/signals/sd_ref_m_s",
            "slave/signals/cmd_velocity_m_s",
            "master/signals/cmd_velocity_m_s",
        ),
    ),
    (
        "Forces [N]",
        (
            "slave/signals/force_n",
            "master/signals/feedback_force_n",
            "master/signals/rendered_force_n",
            "master/signals/hand_force_n",
        ),
    ),
    ("Tracking error [m]", ("slave/signals/error_m", "slave/signals/off_axis_m")),
    (
        "Safety and link state",
        (
            "slave/signals/limits_active",
            "slave/signals/hold",
            "master/signals/link_up",
        ),
    ),
    (
        "Link delay [ms]",
        tuple(f"{role}/link/delay_{q}_ms" for role in ("slave", "master") for q in ("p50", "p99")),
    ),
    (
        "Link losses and rejections",
        tuple(
            f"{role}/link/{name}"
            for role in ("slave", "master")
            for name in ("dropped", "late", "rejected", "sent_lost")
        ),
    ),
    ("Loop lateness [ms]", ("slave/loop/lateness_ms", "master/loop/lateness_ms")),
)
"""The time-series views of the default blueprint: title and the series it shows."""
