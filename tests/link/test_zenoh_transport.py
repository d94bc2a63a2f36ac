import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from telerehab.errors import ConfigError, LinkTimeoutError, TransportError
from telerehab.link.codec import decode_command, encode
from telerehab.link.endpoint import LinkEndpoint
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key
from telerehab.link.receiver import LinkReceiver, ReceiverConfig
from telerehab.link.transport import Subscription
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport, build_zenoh_config

from .conftest import SESSION_ID, make_command

pytestmark = pytest.mark.integration

REPO_ROOT = Path(__file__).resolve().parents[2]
CHILD_SCRIPT = Path(__file__).with_name("zenoh_child.py")
KEY = command_key(SESSION_ID)


@pytest.fixture
def endpoint(free_port: int) -> str:
    return f"tcp/127.0.0.1:{free_port}"


@pytest.fixture
def pair(endpoint: str) -> Iterator[tuple[ZenohTransport, ZenohTransport]]:
    listener = ZenohTransport(ZenohConfig("peer", (endpoint,), ()))
    try:
        connector = ZenohTransport(ZenohConfig("peer", (), (endpoint,)))
    except BaseException:
        listener.close()
        raise
    try:
        yield listener, connector
    finally:
        connector.close()
        listener.close()


def collect(subscription: Subscription, n_payloads: int, timeout_s: float) -> list[bytes]:
    deadline_s = time.monotonic() + timeout_s
    payloads: list[bytes] = []
    while len(payloads) < n_payloads:
        remaining_s = deadline_s - time.monotonic()
        if remaining_s <= 0.0:
            break
        try:
            payloads.extend(subscription.wait(remaining_s))
        except LinkTimeoutError:
            break
    return payloads


def test_config_sets_every_network_key_explicitly(endpoint: str) -> None:
    zenoh_config = build_zenoh_config(ZenohConfig("peer", (endpoint,), ()))
    assert json.loads(zenoh_config.get_json("mode")) == "peer"
    assert json.loads(zenoh_config.get_json("listen/endpoints")) == [endpoint]
    assert json.loads(zenoh_config.get_json("connect/endpoints")) == []
    assert json.loads(zenoh_config.get_json("scouting/multicast/enabled")) is False
    client = build_zenoh_config(ZenohConfig("client", (), (endpoint,), multicast_scouting=True))
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("scouting/multicast/enabled")) is True


def test_config_file_is_the_base_and_fields_override_it(tmp_path: Path, endpoint: str) -> None:
    config_file = tmp_path / "zenoh.json5"
    config_file.write_text(
        '{ mode: "client", listen: { endpoints: ["tcp/0.0.0.0:7447"] },'
        " queries_default_timeout: 1234 }"
    )
    zenoh_config = build_zenoh_config(
        ZenohConfig("peer", (endpoint,), (), config_file=str(config_file))
    )
    assert json.loads(zenoh_config.get_json("mode")) == "peer"
    assert json.loads(zenoh_config.get_json("listen/endpoints")) == [endpoint]
    assert json.loads(zenoh_config.get_json("queries_default_timeout")) == 1234
    with pytest.raises(ConfigError, match="config_file"):
        build_zenoh_config(ZenohConfig("peer", (), (), config_file=str(tmp_path / "nope")))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mode": "router"}, "mode"),
        ({"listen_endpoints": ["tcp/127.0.0.1:1"]}, "listen_endpoints"),
        ({"listen_endpoints": ("127.0.0.1:1",)}, "listen_endpoints"),
        ({"connect_endpoints": ("tcp/",)}, "connect_endpoints"),
        ({"multicast_scouting": "no"}, "multicast_scouting"),
        ({"config_file": ""}, "config_file"),
        ({"subscriber_channel": "lifo"}, "subscriber_channel"),
        ({"subscription_capacity": 0}, "subscription_capacity"),
        (
            {
                "mode": "client",
                "listen_endpoints": ("tcp/127.0.0.1:1",),
                "connect_endpoints": ("tcp/127.0.0.1:2",),
            },
            "listen_endpoints",
        ),
        ({"mode": "client"}, "connect_endpoints"),
    ],
)
def test_zenoh_config_validation(kwargs: dict[str, object], field: str) -> None:
    fields: dict[str, object] = {"mode": "peer", "listen_endpoints": (), "connect_endpoints": ()}
    fields.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        ZenohConfig(**fields)  # type: ignore[arg-type]


def test_two_sessions_in_one_process(pair: tuple[ZenohTransport, ZenohTransport]) -> None:
    listener, connector = pair
    subscription = connector.subscribe(KEY)
    listener.advertise(KEY, "block")
    listener.wait_matched(KEY, timeout_s=5.0)
    sent = [make_command(seq) for seq in range(200)]
    for msg in sent:
        listener.publish(KEY, encode(msg))
    received = [decode_command(p) for p in collect(subscription, len(sent), timeout_s=5.0)]
    assert received == sent


def test_fifo_channel_and_the_reverse_direction(endpoint: str) -> None:
    with (
        ZenohTransport(ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo")) as a,
        ZenohTransport(ZenohConfig("peer", (), (endpoint,))) as b,
    ):
        subscription = a.subscribe(KEY)
        b.wait_matched(KEY, timeout_s=5.0)
        b.publish(KEY, b"hello")
        assert collect(subscription, 1, timeout_s=5.0) == [b"hello"]


def test_recv_blocking_takes_payloads_in_order(endpoint: str) -> None:
    with (
        ZenohTransport(ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo")) as a,
        ZenohTransport(ZenohConfig("peer", (), (endpoint,))) as b,
    ):
        subscription = a.subscribe(KEY)
        b.advertise(KEY, "block")
        b.wait_matched(KEY, timeout_s=5.0)
        for payload in (b"one", b"two", b"three"):
            b.publish(KEY, payload)
        assert [subscription.recv_blocking() for _ in range(3)] == [b"one", b"two", b"three"]


def test_wait_next_sleeps_until_a_payload_comes(endpoint: str) -> None:
    with (
        ZenohTransport(ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo")) as a,
        ZenohTransport(ZenohConfig("peer", (), (endpoint,))) as b,
    ):
        subscription = a.subscribe(KEY)
        b.advertise(KEY, "block")
        b.wait_matched(KEY, timeout_s=5.0)
        later = threading.Timer(0.05, b.publish, (KEY, b"late"))
        later.start()
        assert subscription.wait_next(timeout_s=5.0) == [b"late"]
        later.join()
        for payload in (b"one", b"two"):
            b.publish(KEY, payload)
        got = subscription.wait_next(timeout_s=5.0)
        got += collect(subscription, 2 - len(got), timeout_s=5.0)
        assert got == [b"one", b"two"]


def test_low_latency_transport_is_asked_for_and_carries_payloads(endpoint: str) -> None:
    zenoh_config = build_zenoh_config(ZenohConfig("peer", (endpoint,), (), low_latency=True))
    assert json.loads(zenoh_config.get_json("transport/unicast/lowlatency")) is True
    assert json.loads(zenoh_config.get_json("transport/unicast/qos/enabled")) is False
    with (
        ZenohTransport(
            ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo", low_latency=True)
        ) as a,
        ZenohTransport(ZenohConfig("peer", (), (endpoint,), low_latency=True)) as b,
    ):
        subscription = a.subscribe(KEY)
        b.advertise(KEY, "block")
        b.wait_matched(KEY, timeout_s=5.0)
        b.publish(KEY, b"fast")
        assert subscription.wait_next(timeout_s=5.0) == [b"fast"]


def test_wait_next_times_out_by_closing_the_transport(endpoint: str) -> None:
    transport = ZenohTransport(ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo"))
    try:
        subscription = transport.subscribe(KEY)
        start = time.monotonic()
        with pytest.raises(LinkTimeoutError, match="timeout_s=0.2"):
            subscription.wait_next(timeout_s=0.2)
        assert 0.2 <= time.monotonic() - start < 2.0
        with pytest.raises(LinkTimeoutError, match="earlier timeout"):
            subscription.wait_next(timeout_s=0.2)
        with pytest.raises(TransportError, match="session closed"):
            transport.publish(KEY, b"x")
    finally:
        transport.close()


def test_interrupt_wakes_a_blocked_recv_and_stops_publishing(endpoint: str) -> None:
    transport = ZenohTransport(ZenohConfig("peer", (endpoint,), (), subscriber_channel="fifo"))
    try:
        subscription = transport.subscribe(KEY)
        transport.advertise(KEY, "block")
        # Whether the interrupt lands before or during the wait, the wait ends with the error.
        interrupter = threading.Thread(target=transport.interrupt)
        interrupter.start()
        with pytest.raises(TransportError, match="stopped"):
            subscription.recv_blocking()
        interrupter.join()
        with pytest.raises(TransportError, match="stopped"):
            subscription.recv_blocking()
        with pytest.raises(TransportError, match="cannot publish"):
            transport.publish(KEY, b"x")
        transport.interrupt()  # idempotent
    finally:
        transport.close()
    with pytest.raises(TransportError, match="closed"):
        subscription.recv_blocking()


def test_endpoint_over_zenoh_adds_the_configured_delay(
    pair: tuple[ZenohTransport, ZenohTransport], rng: np.random.Generator
) -> None:
    listener, connector = pair
    delay_s = 0.02
    master = LinkEndpoint(
        listener,
        SESSION_ID,
        "master",
        Impairment(ImpairmentConfig(delay_s=delay_s), rng),
        congestion="block",
    )
    slave = LinkEndpoint(connector, SESSION_ID, "slave", Impairment(ImpairmentConfig(), rng))
    listener.wait_matched(master.out_key, timeout_s=5.0)
    receiver = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID))
    n_messages = 20
    for seq in range(n_messages):
        master.send(encode(make_command(seq, sender_wall_time_ns=time.time_ns())), time.monotonic())
    deadline_s = time.monotonic() + 5.0
    while receiver.stats().accepted < n_messages and time.monotonic() < deadline_s:
        master.tick(time.monotonic())
        for payload in slave.receive():
            receiver.receive(payload, wall_time_ns=time.time_ns())
        time.sleep(0.0005)  # poll interval of a deadline-bounded wait, not a sleep-to-pass
    stats = receiver.stats()
    assert stats.accepted == n_messages and stats.dropped == 0
    # The injected delay is a lower bound; loopback plus polling adds little on top.
    assert stats.wall_delay.p50_ms >= delay_s * 1e3
    assert stats.wall_delay.max_ms < delay_s * 1e3 + 500.0


def test_two_processes(endpoint: str) -> None:
    n_messages = 300
    with ZenohTransport(ZenohConfig("peer", (endpoint,), ())) as transport:
        subscription = transport.subscribe(KEY)
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
        child = subprocess.Popen(
            [sys.executable, str(CHILD_SCRIPT), endpoint, SESSION_ID, str(n_messages)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=REPO_ROOT,
            env=env,
            text=True,
        )
        try:
            receiver = LinkReceiver.for_commands(ReceiverConfig(SESSION_ID))
            for payload in collect(subscription, n_messages, timeout_s=8.0):
                receiver.receive(payload, wall_time_ns=time.time_ns())
            # Closing the child's stdin tells it everything arrived; then it exits.
            stdout, stderr = child.communicate(input="", timeout=8.0)
        finally:
            if child.poll() is None:
                child.kill()
                child.communicate()
        assert child.returncode == 0, stderr
        assert stdout.strip() == f"sent {n_messages}"
    stats = receiver.stats()
    assert (stats.accepted, stats.dropped, stats.rejected_total) == (n_messages, 0, 0)
    assert receiver.last_accepted_seq == n_messages - 1
    assert stats.wall_delay.samples == n_messages
    assert 0.0 <= stats.wall_delay.p50_ms < 1000.0


def test_busy_endpoint_raises_transport_error(endpoint: str) -> None:
    with ZenohTransport(ZenohConfig("peer", (endpoint,), ())):
        with pytest.raises(TransportError, match="Address already in use"):
            ZenohTransport(ZenohConfig("peer", (endpoint,), ()))


def test_client_without_router_raises_transport_error(endpoint: str) -> None:
    with pytest.raises(TransportError, match="cannot open"):
        ZenohTransport(ZenohConfig("client", (), (endpoint,)))


def test_wait_matched_times_out_and_closed_transport_refuses_use(endpoint: str) -> None:
    transport = ZenohTransport(ZenohConfig("peer", (endpoint,), ()))
    try:
        with pytest.raises(LinkTimeoutError, match="no subscriber"):
            transport.wait_matched(KEY, timeout_s=0.05)
        subscription = transport.subscribe(KEY)
    finally:
        transport.close()
    transport.close()  # idempotent
    assert subscription.drain() == []
    with pytest.raises(TransportError):
        transport.publish(KEY, b"x")
    with pytest.raises(TransportError):
        transport.subscribe(KEY)
