"""Figures of the RTT benchmark: one ping-pong run and its round-trip-time statistics."""

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import ConfigError


@dataclass(frozen=True, slots=True)
class RttStats:
    """Round-trip-time figures of one ping-pong measurement.

    Attributes:
        samples: number of round trips measured (warm-up excluded).
        payload_bytes: length of each ping [bytes].
        median_us: median round-trip time [µs].
        p90_us: 90th percentile [µs].
        p99_us: 99th percentile [µs].
        mean_us: mean [µs].
    """

    samples: int
    payload_bytes: int
    median_us: float
    p90_us: float
    p99_us: float
    mean_us: float

    @classmethod
    def from_rtt_ns(cls, rtt_ns: NDArray[np.int64], payload_bytes: int) -> "RttStats":
        """Compute the figures from raw round-trip times.

        Args:
            rtt_ns: round-trip times, shape (n,), n >= 1 [ns].
            payload_bytes: length of each ping [bytes].

        Returns:
            The figures.

        Raises:
            ConfigError: if ``rtt_ns`` is empty.
        """
        if rtt_ns.shape[0] == 0:
            raise ConfigError("RttStats needs at least one round-trip time; got none")
        rtt_us = rtt_ns.astype(np.float64) * 1e-3
        median_us, p90_us, p99_us = np.percentile(rtt_us, [50.0, 90.0, 99.0])
        return cls(
            samples=int(rtt_us.shape[0]),
            payload_bytes=payload_bytes,
            median_us=float(median_us),
            p90_us=float(p90_us),
            p99_us=float(p99_us),
            mean_us=float(rtt_us.mean()),
        )


@dataclass(frozen=True, slots=True)
class PingPongRun:
    """What one ping-pong run measured and what both ends counted.

    Attributes:
        rtt_ns: round-trip time of each measured ping, shape (n_samples,) [ns].
        payload_bytes: length of every ping [bytes] (for the link: the encoded command).
        reply_bytes: length of every reply [bytes] (the ping's for the raw echo, the encoded
            feedback's for the link).
        replies_accepted: replies the parent checked and accepted, warm-up included.
        echo_received: pings the child received.
        echo_accepted: pings the child accepted (for the link: decoded and passed every check
            of its :class:`LinkReceiver`; the raw echo checks nothing and accepts all).
        echo_rejected: pings the child rejected.
    """

    rtt_ns: NDArray[np.int64]
    payload_bytes: int
    reply_bytes: int
    replies_accepted: int
    echo_received: int
    echo_accepted: int
    echo_rejected: int

    def stats(self) -> RttStats:
        """The round-trip-time figures of this run."""
        return RttStats.from_rtt_ns(self.rtt_ns, self.payload_bytes)
