"""``open_sink``: from a ``--rerun`` spec to a sink (Rerun is imported only when it is used)."""

from __future__ import annotations

from telerehab.viz.sink import NullSink, Sink
from telerehab.viz.spec import SinkSpec, parse_sink_spec


def open_sink(
    spec: str | SinkSpec,
    *,
    app_id: str,
    recording_id: str,
    role: str,
    bind: str = "127.0.0.1",
) -> Sink:
    """Open the sink a spec names.

    Args:
        spec: ``off|spawn|connect[=URL]|serve[=GRPC_PORT[,WEB_PORT]]|save=PATH``, or parsed.
        app_id: Rerun application id (:data:`~telerehab.viz.sink.APP_ID` for this package).
        recording_id: Rerun recording id; use
            :func:`~telerehab.viz.sink.recording_id_for_session` so that both processes of a
            session share one recording.
        role: who logs (``"slave"``, ``"master"``, an experiment); ``{role}`` in a save path
            is replaced by it.
        bind: the address ``serve`` listens on (gRPC server and web viewer); loopback by
            default, since a session runs on a patient's host. ``"0.0.0.0"`` exposes the live
            data to the network.

    Returns:
        A :class:`~telerehab.viz.sink.NullSink` for ``off``, else a
        :class:`~telerehab.viz.rerun_sink.RerunSink`.

    Raises:
        ConfigError: a malformed spec (naming it and the valid choices), or ``spawn`` without
            a display.
        TransportError: ``serve`` could not start its web viewer.
    """
    parsed = parse_sink_spec(spec) if isinstance(spec, str) else spec
    if not parsed.enabled:
        return NullSink()
    from telerehab.viz.rerun_sink import RerunSink

    return RerunSink(parsed, app_id=app_id, recording_id=recording_id, role=role, bind=bind)
