"""Tests of the separate-hosts harness: the delaying relay, the namespace pair, both together."""

import json
import signal
import socket
import statistics
import subprocess
import time

import pytest

from .echo import EchoServer, measure_rtt_s, recv_exactly
from .netns import (
    REPO_ROOT,
    NetnsPair,
    harness_command,
    list_netns,
    netns_available,
    netns_pair_fixture,  # noqa: F401  (registers the netns_pair fixture)
    popen_in,
    read_ready_line,
    run_in,
    stop_process,
)
from .relay import DelayRelay, parse_host_port

DELAY_S = 0.020
TOLERANCE_S = 0.003
BURST_SLACK_S = 0.010
LOCALHOST = "127.0.0.1"
N_ROUND_TRIPS = 50


def median_rtt_s(host: str, port: int) -> float:
    return statistics.median(measure_rtt_s(host, port, N_ROUND_TRIPS))


def test_relay_adds_the_configured_delay_to_each_round_trip() -> None:
    with EchoServer(LOCALHOST) as echo:
        baseline_s = median_rtt_s(LOCALHOST, echo.port)
        with DelayRelay(LOCALHOST, 0, LOCALHOST, echo.port, DELAY_S, DELAY_S) as relay:
            relayed_s = median_rtt_s(LOCALHOST, relay.port)
        stats = relay.stats()  # after stop(): every write has been counted
    excess_s = relayed_s - baseline_s
    print(
        f"loopback: baseline {baseline_s * 1e3:.3f} ms, relayed {relayed_s * 1e3:.3f} ms, "
        f"excess {excess_s * 1e3:.3f} ms, max write lateness "
        f"{stats.forward.max_late_s * 1e3:.3f}/{stats.backward.max_late_s * 1e3:.3f} ms"
    )
    assert abs(excess_s - 2 * DELAY_S) <= TOLERANCE_S, f"excess {excess_s * 1e3:.3f} ms"
    assert stats.n_connections == 1
    assert stats.forward.n_bytes == stats.backward.n_bytes == (N_ROUND_TRIPS + 5) * 200


def test_relay_pipelines_a_burst_in_order() -> None:
    n_messages, size_bytes = 100, 200
    messages = [i.to_bytes(4, "big") * (size_bytes // 4) for i in range(n_messages)]
    t_sent_s: list[float] = []
    t_arrived_s: list[float] = []
    received = bytearray()
    with (
        EchoServer(LOCALHOST) as echo,
        DelayRelay(LOCALHOST, 0, LOCALHOST, echo.port, DELAY_S, DELAY_S) as relay,
        socket.create_connection((LOCALHOST, relay.port), timeout=5.0) as sock,
    ):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.sendall(b"w")  # warm-up: the relay's and the echo's connection threads are running
        assert recv_exactly(sock, 1) == b"w"
        for message in messages:  # 20 kB: fits the socket buffers, so no reader is needed yet
            t_sent_s.append(time.monotonic())
            sock.sendall(message)
        while len(received) < n_messages * size_bytes:
            chunk = sock.recv(65536)
            assert chunk, f"connection closed after {len(received)} bytes"
            now_s = time.monotonic()
            received += chunk
            t_arrived_s.extend([now_s] * (len(received) // size_bytes - len(t_arrived_s)))
    assert bytes(received) == b"".join(messages)
    latencies_s = [arrived - sent for sent, arrived in zip(t_sent_s, t_arrived_s, strict=True)]
    total_s = t_arrived_s[-1] - t_sent_s[0]
    send_span_s = t_sent_s[-1] - t_sent_s[0]
    print(
        f"burst: {n_messages} x {size_bytes} B sent in {send_span_s * 1e3:.3f} ms, last echo after "
        f"{total_s * 1e3:.3f} ms, per-message latency {min(latencies_s) * 1e3:.3f}"
        f"..{max(latencies_s) * 1e3:.3f} ms"
    )
    # Each message waits one round-trip delay, not behind the ones in flight before it: a
    # stop-and-wait relay would take n_messages * 2 * DELAY_S = 4 s. The slack on the total
    # absorbs one scheduling hiccup of a loaded CI machine.
    assert abs(statistics.median(latencies_s) - 2 * DELAY_S) <= TOLERANCE_S
    assert min(latencies_s) >= 2 * DELAY_S - TOLERANCE_S
    assert 2 * DELAY_S - TOLERANCE_S <= total_s <= 2 * DELAY_S + send_span_s + BURST_SLACK_S


def test_relay_delays_each_direction_by_its_own_delay() -> None:
    delay_forward_s, delay_backward_s = 0.005, 0.025
    forward_s: list[float] = []
    backward_s: list[float] = []
    with (
        socket.create_server((LOCALHOST, 0)) as listener,
        DelayRelay(
            LOCALHOST, 0, LOCALHOST, listener.getsockname()[1], delay_forward_s, delay_backward_s
        ) as relay,
        socket.create_connection((LOCALHOST, relay.port), timeout=5.0) as client,
    ):
        listener.settimeout(5.0)
        server, _ = listener.accept()
        with server:
            server.settimeout(5.0)
            for sock in (client, server):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            for _ in range(10):
                t_sent_s = time.monotonic()
                client.sendall(b"f")
                assert recv_exactly(server, 1) == b"f"
                t_at_server_s = time.monotonic()
                server.sendall(b"b")
                assert recv_exactly(client, 1) == b"b"
                forward_s.append(t_at_server_s - t_sent_s)
                backward_s.append(time.monotonic() - t_at_server_s)
    assert abs(statistics.median(forward_s) - delay_forward_s) <= TOLERANCE_S
    assert abs(statistics.median(backward_s) - delay_backward_s) <= TOLERANCE_S


def test_relay_forwards_half_close_and_stop_aborts_open_connections() -> None:
    with (
        EchoServer(LOCALHOST) as echo,
        DelayRelay(LOCALHOST, 0, LOCALHOST, echo.port, 0.002, 0.002) as relay,
    ):
        with socket.create_connection((LOCALHOST, relay.port), timeout=5.0) as sock:
            sock.sendall(b"hello")
            sock.shutdown(socket.SHUT_WR)
            echoed = b""
            while chunk := sock.recv(100):
                echoed += chunk
        assert echoed == b"hello"  # and recv returned b"": the echo server's close came back

        with socket.create_connection((LOCALHOST, relay.port), timeout=5.0) as idle:
            idle.sendall(b"x")
            assert idle.recv(1) == b"x"
            t_stop_s = time.monotonic()
            relay.stop()
            stop_duration_s = time.monotonic() - t_stop_s
            assert idle.recv(1) == b""
    assert stop_duration_s < 1.0


def test_relay_rejects_invalid_arguments() -> None:
    with pytest.raises(ValueError, match="delay_s_backward"):
        DelayRelay(LOCALHOST, 0, LOCALHOST, 1, 0.0, -0.001)
    with pytest.raises(ValueError, match="target_port"):
        DelayRelay(LOCALHOST, 0, LOCALHOST, 0, 0.0, 0.0)
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_host_port("localhost")


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_relay_cli_prints_ready_and_exits_cleanly_on_signal(stop_signal: signal.Signals) -> None:
    with EchoServer(LOCALHOST) as echo:
        proc = subprocess.Popen(
            harness_command(
                "relay", "--listen", f"{LOCALHOST}:0", "--target", f"{LOCALHOST}:{echo.port}",
                "--delay-ms-forward", "5", "--delay-ms-backward", "5",
            ),
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
        )  # fmt: skip
        try:
            host, port = parse_host_port(read_ready_line(proc, "relay ready ", timeout_s=10.0))
            assert host == LOCALHOST
            rtts_s = measure_rtt_s(host, port, count=5)
            assert min(rtts_s) >= 0.010
            proc.send_signal(stop_signal)
            assert proc.wait(timeout=5.0) == 0
        finally:
            stop_process(proc)


@pytest.mark.integration
def test_netns_pair_connects_a_to_b_and_is_removed_on_exit() -> None:
    reason = netns_available()
    if reason is not None:
        pytest.skip(f"needs Linux network namespaces with veth: {reason}")
    with NetnsPair() as pair:
        names = {pair.ns_a, pair.ns_b}
        assert names <= list_netns()
        assert len(pair.if_a) <= 15 and len(pair.if_b) <= 15
        server = popen_in(
            pair.ns_b,
            harness_command("echo", "server", "--listen", f"{pair.ip_b}:0"),
            stdout=subprocess.PIPE,
        )
        try:
            host, port = parse_host_port(read_ready_line(server, "echo ready ", timeout_s=10.0))
            assert host == pair.ip_b
            client = harness_command("echo", "client", "--target", f"{host}:{port}", "--count", "3")
            result = json.loads(run_in(pair.ns_a, client, timeout_s=10.0).stdout)
            assert result["count"] == 3
            # The root namespace has no route into the pair: it really is another host.
            with pytest.raises(OSError):
                socket.create_connection((host, port), timeout=0.5).close()
        finally:
            stop_process(server)
    assert names.isdisjoint(list_netns())


@pytest.mark.integration
def test_netns_pair_cleans_up_after_an_exception() -> None:
    reason = netns_available()
    if reason is not None:
        pytest.skip(f"needs Linux network namespaces with veth: {reason}")
    names: set[str] = set()
    with pytest.raises(KeyError), NetnsPair() as pair:
        names = {pair.ns_a, pair.ns_b}
        raise KeyError("boom")
    assert names
    assert names.isdisjoint(list_netns())


@pytest.mark.integration
def test_relay_process_in_ns_a_adds_delay_across_the_veth(netns_pair: NetnsPair) -> None:
    delay_ms = DELAY_S * 1e3
    echo_server = popen_in(
        netns_pair.ns_b,
        harness_command("echo", "server", "--listen", f"{netns_pair.ip_b}:0"),
        stdout=subprocess.PIPE,
    )
    relay: subprocess.Popen[bytes] | None = None
    try:
        echo_address = read_ready_line(echo_server, "echo ready ", timeout_s=10.0)
        relay = popen_in(
            netns_pair.ns_a,
            harness_command(
                "relay", "--listen", f"{netns_pair.ip_a}:0", "--target", echo_address,
                "--delay-ms-forward", str(delay_ms), "--delay-ms-backward", str(delay_ms),
            ),
            stdout=subprocess.PIPE,
        )  # fmt: skip
        relay_address = read_ready_line(relay, "relay ready ", timeout_s=10.0)

        def median_rtt_ms_from_a(target: str) -> float:
            client = harness_command("echo", "client", "--target", target, "--count", "50")
            result = json.loads(run_in(netns_pair.ns_a, client, timeout_s=15.0).stdout)
            assert result["count"] == 50
            return float(result["median_rtt_ms"])

        direct_ms = median_rtt_ms_from_a(echo_address)
        relayed_ms = median_rtt_ms_from_a(relay_address)
        excess_ms = relayed_ms - direct_ms
        print(
            f"netns: direct {direct_ms:.3f} ms, relayed {relayed_ms:.3f} ms, "
            f"excess {excess_ms:.3f} ms"
        )
        assert abs(excess_ms - 2 * delay_ms) <= TOLERANCE_S * 1e3
        assert stop_process(relay) == 0  # SIGTERM is a clean exit
    finally:
        if relay is not None:
            stop_process(relay)
        stop_process(echo_server)
