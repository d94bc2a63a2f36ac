import threading

import pytest

from telerehab.errors import ConfigError, LinkTimeoutError, TransportError
from telerehab.link.transport import InMemoryHub, InMemoryTransport

KEY = "telerehab/s/cmd"


def test_publish_reaches_every_subscriber_of_the_exact_key() -> None:
    hub = InMemoryHub()
    sender, receiver = InMemoryTransport(hub), InMemoryTransport(hub)
    first, second = receiver.subscribe(KEY), sender.subscribe(KEY)
    other = receiver.subscribe("telerehab/s/fb")
    for k in range(3):
        sender.publish(KEY, bytes([k]))
    assert first.drain() == [b"\x00", b"\x01", b"\x02"]
    assert second.drain() == [b"\x00", b"\x01", b"\x02"]
    assert first.drain() == []
    assert other.drain() == []


def test_full_subscription_drops_the_oldest() -> None:
    hub = InMemoryHub()
    transport = InMemoryTransport(hub, subscription_capacity=2)
    subscription = transport.subscribe(KEY)
    for k in range(5):
        transport.publish(KEY, bytes([k]))
    assert subscription.drain() == [b"\x03", b"\x04"]
    assert subscription.overflowed == 3


def test_wait_returns_what_is_there_and_times_out_otherwise() -> None:
    transport = InMemoryTransport(InMemoryHub())
    subscription = transport.subscribe(KEY)
    transport.publish(KEY, b"a")
    assert subscription.wait(timeout_s=1.0) == [b"a"]
    with pytest.raises(LinkTimeoutError, match="timeout_s=0.01"):
        subscription.wait(timeout_s=0.01)


def test_wait_is_woken_by_a_publisher_on_another_thread() -> None:
    hub = InMemoryHub()
    subscription = InMemoryTransport(hub).subscribe(KEY)
    publisher = InMemoryTransport(hub)
    thread = threading.Thread(target=publisher.publish, args=(KEY, b"late"))
    thread.start()
    try:
        assert subscription.wait(timeout_s=5.0) == [b"late"]
    finally:
        thread.join(timeout=5.0)


def test_close_detaches_and_refuses_further_use() -> None:
    hub = InMemoryHub()
    with InMemoryTransport(hub) as receiver:
        subscription = receiver.subscribe(KEY)
    sender = InMemoryTransport(hub)
    sender.publish(KEY, b"x")
    assert subscription.drain() == []
    with pytest.raises(TransportError):
        receiver.publish(KEY, b"x")
    with pytest.raises(TransportError):
        receiver.subscribe(KEY)
    receiver.close()  # idempotent


def test_advertise_congestion_is_fixed_per_key() -> None:
    transport = InMemoryTransport(InMemoryHub())
    transport.advertise(KEY, "block")
    transport.advertise(KEY, "block")
    with pytest.raises(ConfigError, match="already advertised"):
        transport.advertise(KEY, "drop")
    transport.publish("telerehab/s/fb", b"x")  # auto-advertised with "drop"
    with pytest.raises(ConfigError, match="already advertised"):
        transport.advertise("telerehab/s/fb", "block")
    with pytest.raises(ConfigError, match="congestion"):
        transport.advertise("telerehab/t/fb", "maybe")  # type: ignore[arg-type]


def test_subscription_capacity_is_validated() -> None:
    with pytest.raises(ConfigError, match="subscription_capacity"):
        InMemoryTransport(InMemoryHub(), subscription_capacity=0)
