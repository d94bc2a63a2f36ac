"""The Rerun sink: one recording stream to a viewer, a gRPC server or a file."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from telerehab.errors import ConfigError, TransportError
from telerehab.learning.ellipse import gaussian_ellipse
from telerehab.viz import entities
from telerehab.viz.blueprint import default_blueprint
from telerehab.viz.sink import F64, MM, Sink, TextLevel
from telerehab.viz.spec import SinkSpec
from telerehab.viz.viewer import has_display
from telerehab.viz.web_viewer import WebViewer, port_free, viewer_page_url

_PALETTE: Final = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)
_ELLIPSE_POINTS: Final = 96
_FLUSH_TIMEOUT_S: Final = 30.0


def _colors(n: int) -> NDArray[np.uint8]:
    """``n`` distinct colours, (n, 3)."""
    return _PALETTE[np.arange(n) % len(_PALETTE)]


def _vector(name: str, values: object, n: int | None = None) -> F64:
    """``values`` as a float64 vector, shape (n,) when ``n`` is given.

    Raises:
        ConfigError: not one-dimensional or of the wrong length.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        want = f"({n},)" if n is not None else "(n,)"
        raise ConfigError(f"{name}: need shape {want}, got {arr.shape}")
    return arr


def time_columns(
    time_s: NDArray[np.floating],
    tick: NDArray[np.integer] | NDArray[np.floating] | None = None,
    wall_time_s: NDArray[np.floating] | None = None,
    *,
    what: str = "time_columns",
) -> list[rr.TimeColumn]:
    """The timelines of a block of rows for ``send_columns``.

    Args:
        time_s: simulated time [s], shape (n,) → ``sim_time`` (a duration).
        tick: loop ticks, shape (n,), or None → ``tick`` (a sequence).
        wall_time_s: Unix time [s], shape (n,), or None → ``wall_time`` (a timestamp).
        what: the caller, for error messages.

    Raises:
        ConfigError: a shape is wrong.
    """
    times = _vector(f"{what} time_s", time_s)
    n = times.shape[0]
    indexes = [rr.TimeColumn(entities.SIM_TIME, duration=times)]
    if tick is not None:
        ticks = _vector(f"{what} tick", tick, n).astype(np.int64)
        indexes.append(rr.TimeColumn(entities.TICK, sequence=ticks))
    if wall_time_s is not None:
        wall = _vector(f"{what} wall_time_s", wall_time_s, n)
        indexes.append(rr.TimeColumn(entities.WALL_TIME, timestamp=wall))
    return indexes


class RerunSink(Sink):
    """A :class:`Sink` backed by one ``rr.RecordingStream``.

    Both processes of a session make one with the same application id and recording id, so
    everything they log lands in one recording.

    ``serve`` hosts a gRPC server (``rr.GrpcServerSink``, which takes a bind address: loopback
    by default, since this may run on a patient's host) and the web viewer. rerun-sdk 0.41's
    ``rr.serve_grpc`` has no bind address (it listens on every interface) and neither has
    ``rr.serve_web_viewer``; neither is used. The web viewer's static files are served by a
    child ``rerun --serve-web --bind ADDR`` instead (:class:`~telerehab.viz.web_viewer.WebViewer`).

    Args:
        spec: where to send (not ``off``: use :class:`~telerehab.viz.sink.NullSink`).
        app_id: Rerun application id.
        recording_id: Rerun recording id (the session id).
        role: who logs (``"slave"``, ``"master"``, an experiment's name); fills ``{role}`` in
            a save path and names the process in messages.
        bind: address the ``serve`` servers listen on.
        blueprint: the layout sent with the data (default: :func:`default_blueprint`).

    Raises:
        ConfigError: ``off``, or ``spawn`` on a host without a display.
        TransportError: a ``serve`` port is taken or the web viewer could not start.
    """

    def __init__(
        self,
        spec: SinkSpec,
        *,
        app_id: str,
        recording_id: str,
        role: str,
        bind: str = "127.0.0.1",
        blueprint: rrb.Blueprint | None = None,
    ) -> None:
        spec = spec.for_role(role)
        self.spec = spec
        self.role = role
        self.announcement: str | None = None
        """What ``serve`` printed: where to point a browser or a viewer."""
        self._styled: set[str] = set()
        self._web: WebViewer | None = None
        self._closed = False
        layout = blueprint if blueprint is not None else default_blueprint()
        rec = rr.RecordingStream(app_id, recording_id=recording_id)
        # Only the explicit timelines (sim_time, tick, wall_time), not Rerun's implicit ones.
        rec.set_log_tick_enabled(False)
        rec.set_log_time_enabled(False)
        self._rec = rec
        if spec.mode == "save":
            assert spec.path is not None
            spec.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(spec.path, default_blueprint=layout)
        elif spec.mode == "connect":
            rec.connect_grpc(spec.url, default_blueprint=layout)
        elif spec.mode == "spawn":
            if not has_display():
                raise ConfigError(
                    f"--rerun spawn ({role}): no display here (DISPLAY and WAYLAND_DISPLAY are "
                    "unset); use save=PATH and open it elsewhere, serve (then a browser), or "
                    "connect=URL to a viewer on another host"
                )
            rec.spawn(default_blueprint=layout)
        elif spec.mode == "serve":
            if not port_free(bind, spec.grpc_port):
                raise TransportError(
                    f"--rerun serve ({role}): port {bind}:{spec.grpc_port} is taken"
                )
            server = rr.GrpcServerSink(bind_ip=bind, port=spec.grpc_port)
            rec.set_sinks(server, default_blueprint=layout)
            host = bind if bind not in ("0.0.0.0", "::") else _public_host()  # noqa: S104
            grpc_url = f"rerun+http://{host}:{spec.grpc_port}/proxy"
            self._web = WebViewer(bind, spec.web_port, grpc_url)
            page = viewer_page_url(host, spec.web_port, grpc_url)
            self.announcement = (
                f"rerun ({role}): open {page} in a browser, or run: rerun {grpc_url}"
            )
            print(self.announcement, flush=True)
        else:
            raise ConfigError(f"RerunSink: mode {spec.mode!r} logs nothing; use NullSink")

    @property
    def recording(self) -> rr.RecordingStream:
        """The underlying stream (for the 3-D scene logger in this package)."""
        return self._rec

    # ---------------------------------------------------------------------------- signals
    def log_signals(
        self,
        entity: str,
        columns: Mapping[str, NDArray[np.floating] | NDArray[np.integer]],
        *,
        time_s: NDArray[np.floating],
        tick: NDArray[np.integer] | NDArray[np.floating] | None = None,
        wall_time_s: NDArray[np.floating] | None = None,
    ) -> None:
        """See :meth:`Sink.log_signals`: one ``send_columns`` per column."""
        times = _vector(f"log_signals({entity!r}) time_s", time_s)
        n = times.shape[0]
        values = {
            name: _vector(f"log_signals({entity!r}) {name}", v, n) for name, v in columns.items()
        }
        if n == 0:
            return
        indexes = time_columns(times, tick, wall_time_s, what=f"log_signals({entity!r})")
        rec = self._rec
        for name, column in values.items():
            path = f"{entity}/{name}"
            if path not in self._styled:
                rec.log(path, rr.SeriesLines(names=name), static=True)
                self._styled.add(path)
            rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=column))

    def log_text(
        self,
        entity: str,
        text: str,
        *,
        level: TextLevel = "INFO",
        time_s: float | None = None,
        tick: int | None = None,
        wall_time_s: float | None = None,
    ) -> None:
        """See :meth:`Sink.log_text`."""
        rec = self._rec
        timed = time_s is not None or tick is not None or wall_time_s is not None
        if time_s is not None:
            rec.set_time(entities.SIM_TIME, duration=time_s)
        if tick is not None:
            rec.set_time(entities.TICK, sequence=tick)
        if wall_time_s is not None:
            rec.set_time(entities.WALL_TIME, timestamp=wall_time_s)
        rec.log(entity, rr.TextLog(text, level=level), static=not timed)
        rec.reset_time()

    # ---------------------------------------------------------------------------- learning
    def log_demonstrations(
        self,
        entity: str,
        demos: Sequence[tuple[NDArray[np.floating], NDArray[np.floating]]],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_demonstrations`."""
        strips = []
        for i, (position, velocity) in enumerate(demos):
            x = _vector(f"log_demonstrations({entity!r}) demo {i} position_m", position)
            v = _vector(f"log_demonstrations({entity!r}) demo {i} velocity_m_s", velocity, x.size)
            strips.append(np.column_stack([x * scale[0], v * scale[1]]))
        if not strips:
            return
        self._rec.log(
            entity,
            rr.LineStrips2D(
                strips,
                colors=_colors(len(strips)),
                labels=[f"demo {i}" for i in range(len(strips))],
                show_labels=False,
            ),
            static=True,
        )

    def log_gmm(
        self,
        entity: str,
        means: NDArray[np.floating],
        covariances: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_gmm`."""
        mu = np.asarray(means, dtype=np.float64)
        cov = np.asarray(covariances, dtype=np.float64)
        if mu.ndim != 2 or mu.shape[1] != 2 or cov.shape != (mu.shape[0], 2, 2):
            raise ConfigError(
                f"log_gmm({entity!r}): need means (K, 2) and covariances (K, 2, 2), got "
                f"{mu.shape} and {cov.shape}"
            )
        k = mu.shape[0]
        s = np.asarray(scale, dtype=np.float64)
        colors = _colors(k)
        labels = [f"k={i}" for i in range(k)]
        for n_sigma in (1, 2):
            # Scaling the axes is linear, so the ellipse of the scaled Gaussian is the scaled
            # ellipse: compute in SI, draw ×scale.
            strips = [
                gaussian_ellipse(mu[i], cov[i], n_sigma=float(n_sigma)).points(_ELLIPSE_POINTS) * s
                for i in range(k)
            ]
            self._rec.log(
                f"{entity}/sigma{n_sigma}",
                rr.LineStrips2D(strips, colors=colors, labels=labels, show_labels=False),
                static=True,
            )
        self._rec.log(
            f"{entity}/means",
            rr.Points2D(mu * s, colors=colors, labels=labels, radii=rr.Radius.ui_points(4.0)),
            static=True,
        )

    def log_gmr_band(
        self,
        entity: str,
        x: NDArray[np.floating],
        mean: NDArray[np.floating],
        var: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_gmr_band`."""
        xs = _vector(f"log_gmr_band({entity!r}) x", x)
        mu = _vector(f"log_gmr_band({entity!r}) mean", mean, xs.size)
        variance = _vector(f"log_gmr_band({entity!r}) var", var, xs.size)
        if np.any(variance < 0.0):
            raise ConfigError(f"log_gmr_band({entity!r}): var has negative values")
        two_sigma = 2.0 * np.sqrt(variance)
        sx, sy = scale
        for name, y, color in (
            ("mean", mu, (20, 20, 20)),
            ("upper_2sigma", mu + two_sigma, (214, 39, 40)),
            ("lower_2sigma", mu - two_sigma, (214, 39, 40)),
        ):
            self._rec.log(
                f"{entity}/{name}",
                rr.LineStrips2D([np.column_stack([xs * sx, y * sy])], colors=[color]),
                static=True,
            )

    def log_gmr_query(
        self,
        entity: str,
        x: NDArray[np.floating],
        mean: NDArray[np.floating],
        var: NDArray[np.floating],
        *,
        time_s: NDArray[np.floating],
        tick: NDArray[np.integer] | NDArray[np.floating] | None = None,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_gmr_query`."""
        times = _vector(f"log_gmr_query({entity!r}) time_s", time_s)
        n = times.size
        xs = _vector(f"log_gmr_query({entity!r}) x", x, n) * scale[0]
        mu = _vector(f"log_gmr_query({entity!r}) mean", mean, n) * scale[1]
        sigma = np.sqrt(np.maximum(_vector(f"log_gmr_query({entity!r}) var", var, n), 0.0))
        if n == 0:
            return
        indexes = time_columns(times, tick, what=f"log_gmr_query({entity!r})")
        rec = self._rec
        rec.send_columns(
            f"{entity}/point",
            indexes=indexes,
            columns=rr.Points2D.columns(positions=np.column_stack([xs, mu])),
        )
        bars = np.stack(
            [np.column_stack([xs, mu - 2 * sigma * scale[1]]),
             np.column_stack([xs, mu + 2 * sigma * scale[1]])],
            axis=1,
        )  # (n, 2 points, 2)
        rec.send_columns(
            f"{entity}/bar_2sigma",
            indexes=indexes,
            columns=rr.LineStrips2D.columns(strips=list(bars)),
        )
        rec.send_columns(
            f"{entity}/std", indexes=indexes, columns=rr.Scalars.columns(scalars=sigma)
        )

    # ---------------------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """See :meth:`Sink.close`: flushes, finishes the file or stops the servers."""
        if self._closed:
            return
        self._closed = True
        self._rec.flush(timeout_sec=_FLUSH_TIMEOUT_S if self.spec.mode == "save" else 5.0)
        self._rec.disconnect()
        if self._web is not None:
            self._web.close()
            self._web = None


def _public_host() -> str:
    """This host's name, for URLs printed when the servers listen on every interface."""
    import socket

    return socket.gethostname()
