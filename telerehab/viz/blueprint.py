"""The default viewer layout: the session (3-D, time series, events) and the learning plots."""

from __future__ import annotations

import rerun.blueprint as rrb

from telerehab.viz import entities


def default_blueprint() -> rrb.Blueprint:
    """The layout both processes of a session and the experiments send.

    Tab "Session": the robot and drawer in 3-D above the master device in its own space and the
    event log; beside them the time series in two columns (positions, velocities, forces,
    tracking error, safety and link state, link delay, losses and rejections, loop lateness).
    Tab "Learning": the velocity–position plane under ``learning/`` (demonstrations, GMM
    ellipses, GMR band) and any learning series. The time panel starts on ``sim_time``,
    following the newest data (a live session shows now, not its start).
    """
    series = [
        rrb.TimeSeriesView(name=title, origin="/", contents=[f"/{path}" for path in paths])
        for title, paths in entities.TIME_SERIES_GROUPS
    ]
    half = (len(series) + 1) // 2
    scene = rrb.Vertical(
        rrb.Spatial3DView(name="Robot and drawer", origin=f"/{entities.WORLD}"),
        rrb.Spatial3DView(name="Master device", origin=f"/{entities.DEVICE}"),
        rrb.TextLogView(
            name="Events",
            origin="/",
            contents=[f"/{entities.events('slave')}", f"/{entities.events('master')}"],
        ),
        row_shares=[5, 2, 2],
    )
    session = rrb.Horizontal(
        scene,
        rrb.Vertical(*series[:half]),
        rrb.Vertical(*series[half:]),
        column_shares=[4, 3, 3],
        name="Session",
    )
    learning = rrb.Horizontal(
        rrb.Spatial2DView(name="Velocity–position plane", origin=f"/{entities.LEARNING}"),
        rrb.TimeSeriesView(name="Learning series", origin=f"/{entities.LEARNING}"),
        column_shares=[3, 2],
        name="Learning",
    )
    return rrb.Blueprint(
        rrb.Tabs(session, learning, active_tab=0),
        rrb.TimePanel(timeline=entities.SIM_TIME, play_state="following"),
        collapse_panels=False,
    )
