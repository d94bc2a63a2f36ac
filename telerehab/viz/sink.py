"""The visualisation sink every part of the system logs to, and the null sink for when it is off."""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Final, Literal, Self

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
TextLevel = Literal["DEBUG", "INFO", "WARN", "ERROR"]

MM: Final = (1e3, 1e3)
"""Default display scale of the 2-D learning plots: SI in, mm and mm/s drawn."""

APP_ID: Final = "telerehab"
"""The Rerun application id of every recording this package makes."""


def recording_id_for_session(session_id: str) -> str:
    """The Rerun recording id of a session: the session id itself.

    Both processes of a session derive it without talking to each other, so their data lands
    in one recording (live, and when their saved files are opened together). Reusing a session
    id therefore merges the recordings of the two sessions in the viewer.
    """
    return session_id


class Sink(abc.ABC):
    """Where a process's signals, 3-D scene and learned models are drawn.

    Inputs are numpy arrays in SI units. Timelines: ``sim_time`` (simulated time, a duration
    [s]), ``tick`` (the control loop's tick, a sequence) and ``wall_time`` (Unix time, a
    timestamp [s]); the ones given are set on every row.

    A sink is a context manager; :meth:`close` flushes and may be called more than once.
    """

    @abc.abstractmethod
    def log_signals(
        self,
        entity: str,
        columns: Mapping[str, NDArray[np.floating] | NDArray[np.integer]],
        *,
        time_s: NDArray[np.floating],
        tick: NDArray[np.integer] | NDArray[np.floating] | None = None,
        wall_time_s: NDArray[np.floating] | None = None,
    ) -> None:
        """Log a block of rows of scalar signals, one series per column.

        Args:
            entity: parent entity path; column ``c`` goes to ``<entity>/<c>``.
            columns: column name (with its unit) → values, each shape (n,).
            time_s: simulated time of each row [s], shape (n,).
            tick: loop tick of each row, shape (n,), or None.
            wall_time_s: Unix time of each row [s], shape (n,), or None.

        Raises:
            ConfigError: a column's length differs from ``time_s``'s.
        """

    @abc.abstractmethod
    def log_demonstrations(
        self,
        entity: str,
        demos: Sequence[tuple[NDArray[np.floating], NDArray[np.floating]]],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """Draw demonstrations as line strips in the velocity–position plane (static).

        Args:
            entity: the entity path (one strip per demonstration, labelled by index).
            demos: (position_m (n_i,), velocity_m_s (n_i,)) per demonstration.
            scale: factors applied to (position, velocity) before drawing (default mm, mm/s).
        """

    @abc.abstractmethod
    def log_gmm(
        self,
        entity: str,
        means: NDArray[np.floating],
        covariances: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """Draw a 2-D Gaussian mixture: each component's 1σ and 2σ ellipses and its mean (static).

        The n-σ ellipse encloses the probability of ±nσ in one dimension (68.27 %, 95.45 %),
        so its Mahalanobis radius is the χ² quantile for two degrees of freedom (1.515, 2.486),
        as :func:`telerehab.learning.ellipse.gaussian_ellipse` computes. Entities:
        ``<entity>/sigma1``, ``<entity>/sigma2`` (one strip per component), ``<entity>/means``.

        Args:
            entity: parent entity path.
            means: component means, shape (K, 2), SI.
            covariances: component covariances, shape (K, 2, 2), SI.
            scale: factors applied to the two dimensions before drawing.

        Raises:
            ConfigError: bad shapes or a covariance that is not positive definite.
        """

    @abc.abstractmethod
    def log_gmr_band(
        self,
        entity: str,
        x: NDArray[np.floating],
        mean: NDArray[np.floating],
        var: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """Draw a GMR prediction: the mean and the mean ± 2σ band, σ = √var (static).

        Entities: ``<entity>/mean``, ``<entity>/upper_2sigma``, ``<entity>/lower_2sigma``.

        Args:
            entity: parent entity path.
            x: query inputs, shape (n,), SI.
            mean: predicted mean, shape (n,), SI.
            var: predicted variance, shape (n,), SI², ≥ 0.
            scale: factors applied to (x, prediction) before drawing.

        Raises:
            ConfigError: shapes differ or a variance is negative.
        """

    @abc.abstractmethod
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
        """Draw GMR queries over time (imitation): the point (x, mean) and its ±2σ bar.

        Entities: ``<entity>/point`` (Points2D) and ``<entity>/bar_2sigma`` (one segment), one
        row per query on the given timelines; ``<entity>/std`` the σ as a scalar series.

        Args:
            entity: parent entity path.
            x: query inputs, shape (n,), SI.
            mean: predicted mean, shape (n,), SI.
            var: predicted variance, shape (n,), SI².
            time_s: simulated time of each query [s], shape (n,).
            tick: loop tick of each query, shape (n,), or None.
            scale: factors applied to (x, prediction) before drawing.
        """

    @abc.abstractmethod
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
        """Log an event line (state changes, end-of-run summaries); static if no time is given."""

    @abc.abstractmethod
    def close(self) -> None:
        """Flush everything logged and release the sink; later calls do nothing."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class NullSink(Sink):
    """Visualisation off: every call returns at once and nothing is kept."""

    def log_signals(
        self,
        entity: str,
        columns: Mapping[str, NDArray[np.floating] | NDArray[np.integer]],
        *,
        time_s: NDArray[np.floating],
        tick: NDArray[np.integer] | NDArray[np.floating] | None = None,
        wall_time_s: NDArray[np.floating] | None = None,
    ) -> None:
        """See :meth:`Sink.log_signals`; does nothing."""

    def log_demonstrations(
        self,
        entity: str,
        demos: Sequence[tuple[NDArray[np.floating], NDArray[np.floating]]],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_demonstrations`; does nothing."""

    def log_gmm(
        self,
        entity: str,
        means: NDArray[np.floating],
        covariances: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_gmm`; does nothing."""

    def log_gmr_band(
        self,
        entity: str,
        x: NDArray[np.floating],
        mean: NDArray[np.floating],
        var: NDArray[np.floating],
        *,
        scale: tuple[float, float] = MM,
    ) -> None:
        """See :meth:`Sink.log_gmr_band`; does nothing."""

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
        """See :meth:`Sink.log_gmr_query`; does nothing."""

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
        """See :meth:`Sink.log_text`; does nothing."""

    def close(self) -> None:
        """See :meth:`Sink.close`; does nothing."""
