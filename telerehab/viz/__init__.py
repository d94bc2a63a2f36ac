"""Visualisation: a sink interface, a null sink and a Rerun sink; the only user of rerun-sdk.

A leaf of the package: the numeric core (link, timing, control, dynamics, sim, ...) never imports
it; the processes, the CLI and the experiments do. Importing this package does not import
rerun; :func:`open_sink` does, when visualisation is on.
"""

from telerehab.viz.open_sink import open_sink
from telerehab.viz.sink import APP_ID, NullSink, Sink, recording_id_for_session
from telerehab.viz.spec import SPEC_CHOICES, SinkSpec, parse_sink_spec

__all__ = [
    "APP_ID",
    "SPEC_CHOICES",
    "NullSink",
    "Sink",
    "SinkSpec",
    "open_sink",
    "parse_sink_spec",
    "recording_id_for_session",
]
