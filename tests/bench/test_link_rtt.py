"""The RTT benchmark's ping-pongs: two real processes over Zenoh on loopback."""

import math
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest

from telerehab.bench.link_rtt import run_rtt_bench
from telerehab.bench.ping_pong import (
    measure_link_rtt,
    measure_raw_zenoh_rtt,
    ping_pong_link,
    ping_pong_raw_zenoh,
)
from telerehab.bench.rtt_protocol import EXIT_TIMEOUT_S, START_TIMEOUT_S, link_command_bytes
from telerehab.bench.rtt_stats import RttStats
from telerehab.errors import ConfigError

N_SAMPLES = 200
WARMUP = 20


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port


def _assert_sane(stats: RttStats, payload_bytes: int, n_samples: int) -> None:
    assert stats.samples == n_samples
    assert stats.payload_bytes == payload_bytes
    for value in (stats.median_us, stats.p90_us, stats.p99_us, stats.mean_us):
        assert math.isfinite(value) and value > 0.0
    assert stats.median_us <= stats.p90_us <= stats.p99_us


@pytest.mark.integration
def test_raw_and_link_ping_pongs_measure_the_same_payload_and_really_decode() -> None:
    payload_bytes = link_command_bytes()
    n_total = WARMUP + N_SAMPLES

    raw = ping_pong_raw_zenoh(N_SAMPLES, payload_bytes, warmup=WARMUP)
    link = ping_pong_link(N_SAMPLES, warmup=WARMUP)

    assert raw.payload_bytes == link.payload_bytes == payload_bytes
    _assert_sane(raw.stats(), payload_bytes, N_SAMPLES)
    _assert_sane(link.stats(), payload_bytes, N_SAMPLES)
    assert raw.rtt_ns.shape == link.rtt_ns.shape == (N_SAMPLES,)
    assert raw.echo_received == raw.replies_accepted == n_total
    # Every command was decoded and accepted by the slave's receiver, every feedback by ours.
    assert link.echo_received == link.echo_accepted == n_total
    assert link.echo_rejected == 0
    assert link.replies_accepted == n_total
    assert link.reply_bytes > link.payload_bytes  # a feedback carries two more fields


@pytest.mark.integration
def test_measure_functions_and_bench_report_finite_figures() -> None:
    payload_bytes = link_command_bytes()
    _assert_sane(
        measure_raw_zenoh_rtt(50, payload_bytes, warmup=5, port_base=_free_port()),
        payload_bytes,
        50,
    )
    _assert_sane(measure_link_rtt(50, warmup=5), payload_bytes, 50)

    result = run_rtt_bench(n_samples=40, warmup=5, n_blocks=2)

    assert result["raw_payload_bytes"] == result["link_payload_bytes"] == payload_bytes
    assert result["samples"] == 40
    for key in ("raw_median_us", "raw_p99_us", "link_median_us", "link_p99_us"):
        assert math.isfinite(result[key]) and result[key] > 0.0
    assert result["rtt_ratio_vs_raw_zenoh"] == pytest.approx(
        result["link_median_us"] / result["raw_median_us"], rel=1e-12
    )


@pytest.mark.integration
@pytest.mark.parametrize("role", ["echo-raw", "echo-link"])
def test_echo_child_reports_and_exits_cleanly_on_sigterm(role: str) -> None:
    child = subprocess.Popen(
        [sys.executable, "-m", "telerehab.bench.link_rtt", role, "--port", str(_free_port())],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(signal.SIGTERM)  # before any peer matched: the wait is interrupted
        out, _ = child.communicate(timeout=START_TIMEOUT_S)
        assert child.returncode == 0
        assert out.split() == ["done", "received=0", "accepted=0", "rejected=0", "replied=0"]
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(EXIT_TIMEOUT_S)


@pytest.mark.parametrize("payload_bytes", [0, 7, 1025])
def test_raw_ping_pong_refuses_a_payload_size_out_of_range(payload_bytes: int) -> None:
    with pytest.raises(ConfigError, match="payload_bytes"):
        ping_pong_raw_zenoh(10, payload_bytes, warmup=0)


def test_stats_of_known_samples() -> None:
    stats = RttStats.from_rtt_ns(np.arange(1, 101, dtype=np.int64) * 1000, 148)

    assert stats.samples == 100
    np.testing.assert_allclose(
        [stats.median_us, stats.p90_us, stats.p99_us, stats.mean_us],
        [50.5, 90.1, 99.01, 50.5],
        rtol=1e-12,
    )
    with pytest.raises(ConfigError, match="at least one"):
        RttStats.from_rtt_ns(np.empty(0, dtype=np.int64), 148)
