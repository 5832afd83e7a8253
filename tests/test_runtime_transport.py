"""Pub/sub between zenoh sessions on loopback: delivery, loss, latency, bad samples."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

zenoh = pytest.importorskip("zenoh")

from formation_mpc.runtime import (  # noqa: E402
    CLOCK,
    ODOMETRY,
    TWIST,
    Attachment,
    MessageError,
    SampleInfo,
    TopicNameError,
    Transport,
    TransportError,
    encode_attachment,
    encode_clock,
    encode_odometry,
    encode_twist,
)

WAIT_S = 5.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class Inbox:
    """Collects what a subscription receives; ``wait`` blocks until ``n`` messages arrived."""

    items: list[tuple[Any, SampleInfo]] = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def __call__(self, message: Any, info: SampleInfo) -> None:
        with self.cond:
            self.items.append((message, info))
            self.cond.notify_all()

    def wait(self, n: int, timeout_s: float = WAIT_S) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: len(self.items) >= n, timeout_s)


@pytest.fixture
def hub() -> Iterator[tuple[Transport, str]]:
    """A transport that listens on a known loopback port, and that port's endpoint."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with Transport(listen=[endpoint], namespace="robot1") as transport:
        yield transport, endpoint


def _att(info: SampleInfo) -> Attachment:
    assert info.attachment is not None
    return info.attachment


def _peer(endpoint: str, **options: Any) -> Transport:
    options.setdefault("namespace", "robot1")
    return Transport(connect=[endpoint], **options)


def test_attachment_matches_zenoh_serialization() -> None:
    # rmw_zenoh writes the attachment with zenoh-ext's serializer: int64, int64, 16-byte array.
    from zenoh.ext import Int64, z_deserialize, z_serialize

    gid = bytes(range(16))
    ours = encode_attachment(7, 1_700_000_000_000_000_001, gid)
    theirs = z_serialize((Int64(7), Int64(1_700_000_000_000_000_001), gid)).to_bytes()
    assert ours == theirs
    seq, stamp, back = z_deserialize(tuple[Int64, Int64, bytes], zenoh.ZBytes(ours))
    assert (int(seq), int(stamp), back) == (7, 1_700_000_000_000_000_001, gid)


def test_pub_sub_between_two_sessions(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    sub_side.subscribe("odom", ODOMETRY, inbox)
    with _peer(endpoint) as pub_side:
        pub = pub_side.publisher("odom", ODOMETRY)
        assert pub.key == sub_side.key("odom", "nav_msgs/msg/Odometry")
        assert pub.key.startswith("0/robot1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_")
        assert pub.wait_for_subscribers(WAIT_S)
        before = time.time_ns()
        for k in range(5):
            assert pub.publish(encode_odometry(0.1 * k, [k, -k, 0.5], 0.2, -0.1))
        assert inbox.wait(5)
        after = time.time_ns()
        assert pub_side.stats.published == pub_side.stats.sent == 5
    for k, (odom, info) in enumerate(inbox.items):
        assert odom.t == pytest.approx(0.1 * k)
        assert list(odom.pose[:2]) == [k, -k]
        assert info.key == pub.key
        assert info.attachment is not None
        assert info.attachment.seq == k + 1  # rmw_zenoh numbers from 1
        assert info.attachment.gid == pub.gid and len(pub.gid) == 16
        assert before <= info.attachment.timestamp_ns <= after
        assert info.attachment.timestamp_ns <= info.received_ns
    assert sub_side.stats.received == 5
    assert sub_side.stats.malformed == 0


def test_ros2dds_layout_sends_no_attachment() -> None:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    inbox = Inbox()
    with (
        Transport("ros2dds", listen=[endpoint], namespace="bot1") as sub_side,
        Transport("ros2dds", connect=[endpoint], namespace="bot1") as pub_side,
    ):
        sub_side.subscribe("cmd_vel", TWIST, inbox)
        pub = pub_side.publisher("cmd_vel", "geometry_msgs/msg/Twist")
        assert pub.key == "bot1/cmd_vel"
        assert pub.wait_for_subscribers(WAIT_S)
        pub.publish(encode_twist(0.5, 0.25))
        assert inbox.wait(1)
    twist, info = inbox.items[0]
    assert (twist.v, twist.w) == (0.5, 0.25)
    assert info.attachment is None and info.key == "bot1/cmd_vel"


def test_drop_zero_delivers_everything(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    sub_side.subscribe("/clock", CLOCK, inbox)
    with _peer(endpoint, drop=0.0, seed=3) as pub_side:
        pub = pub_side.publisher("/clock", CLOCK)
        assert pub.wait_for_subscribers(WAIT_S)
        sent = [pub.publish(encode_clock(k / 100)) for k in range(50)]
        assert all(sent)
        assert inbox.wait(50)
    assert [clock.t for clock, _ in inbox.items] == [k / 100 for k in range(50)]
    assert [_att(info).seq for _, info in inbox.items] == list(range(1, 51))


def test_drop_one_delivers_nothing(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    sub_side.subscribe("/clock", CLOCK, inbox)
    with _peer(endpoint, drop=1.0) as lossy, _peer(endpoint) as control:
        dropped = lossy.publisher("/clock", CLOCK)
        marker = control.publisher("/clock", CLOCK)
        assert dropped.wait_for_subscribers(WAIT_S) and marker.wait_for_subscribers(WAIT_S)
        assert not any(dropped.publish(encode_clock(1.0)) for _ in range(30))
        marker.publish(encode_clock(2.0))
        assert inbox.wait(1)  # the link works: the control message came through
        time.sleep(0.1)
        assert lossy.stats.published == lossy.stats.dropped == 30
        assert lossy.stats.sent == 0
    assert [clock.t for clock, _ in inbox.items] == [2.0]
    assert _att(inbox.items[0][1]).gid == marker.gid


def test_drop_is_seeded_per_message() -> None:
    def pattern(seed: int) -> list[bool]:
        with Transport(drop=0.5, seed=seed) as transport:
            pub = transport.publisher("odom", ODOMETRY)
            data = encode_odometry(0.0, [0.0, 0.0, 0.0], 0.0, 0.0)
            return [pub.publish(data) for _ in range(64)]

    first = pattern(11)
    assert first == pattern(11)
    assert first != pattern(12)
    assert 10 < sum(first) < 54


def test_latency_delays_delivery_in_order(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    arrivals: list[float] = []
    inbox = Inbox()

    def record(message: Any, info: SampleInfo) -> None:
        arrivals.append(time.monotonic())
        inbox(message, info)

    sub_side.subscribe("cmd_vel", TWIST, record)
    with _peer(endpoint, latency_ms=150.0) as pub_side:
        pub = pub_side.publisher("cmd_vel", TWIST)
        assert pub.wait_for_subscribers(WAIT_S)
        start = time.monotonic()
        for k in range(5):
            assert pub.publish(encode_twist(float(k), 0.0))
        assert time.monotonic() - start < 0.1  # publish does not block
        assert inbox.wait(5)
    assert [twist.v for twist, _ in inbox.items] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert arrivals[0] - start >= 0.14
    assert arrivals[-1] - start < WAIT_S


def test_close_discards_delayed_messages() -> None:
    transport = Transport(latency_ms=10_000.0)
    pub = transport.publisher("cmd_vel", TWIST)
    assert pub.publish(encode_twist(1.0, 0.0))
    transport.close()
    assert transport.stats.discarded == 1
    assert transport.stats.sent == 0


def test_malformed_payload_is_counted_and_dropped(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    sub_side.subscribe("odom", ODOMETRY, inbox)
    with _peer(endpoint) as pub_side:
        pub = pub_side.publisher("odom", ODOMETRY)
        assert pub.wait_for_subscribers(WAIT_S)
        pub.publish(b"definitely not CDR")
        pub.publish(encode_twist(1.0, 0.0))  # valid CDR, wrong type
        pub.publish(encode_odometry(1.0, [0.0, 0.0, 0.0], 0.0, 0.0))
        assert inbox.wait(1)
    assert sub_side.stats.malformed_payload == 2
    assert sub_side.stats.received == 1
    assert [_att(info).seq for _, info in inbox.items] == [3]


def test_malformed_attachment_is_counted_and_dropped(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    sub_side.subscribe("odom", ODOMETRY, inbox)
    key = sub_side.key("odom", "nav_msgs/msg/Odometry")
    payload = encode_odometry(1.0, [0.0, 0.0, 0.0], 0.0, 0.0)
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    try:
        raw = session.declare_publisher(key)
        deadline = time.monotonic() + WAIT_S
        while not raw.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        raw.put(payload)  # no attachment
        raw.put(payload, attachment=b"\x01\x02\x03")  # too short
        raw.put(payload, attachment=encode_attachment(9, time.time_ns(), bytes(16)))
        assert inbox.wait(1)
    finally:
        session.close()
    assert sub_side.stats.malformed_attachment == 2
    assert _att(inbox.items[0][1]).seq == 9


class _FakeBytes:
    def __init__(self, data: bytes | Exception) -> None:
        self._data = data

    def to_bytes(self) -> bytes:
        if isinstance(self._data, Exception):
            raise self._data
        return self._data


@dataclass
class _FakeSample:
    key_expr: str
    payload: _FakeBytes
    attachment: _FakeBytes | None


def test_bad_samples_never_raise_into_zenoh() -> None:
    inbox = Inbox()
    with Transport() as transport:
        sub = transport.subscribe("odom", ODOMETRY, inbox)
        good = _FakeBytes(encode_odometry(1.0, [0.0, 0.0, 0.0], 0.0, 0.0))
        att = _FakeBytes(encode_attachment(1, 0, bytes(16)))
        sub._on_sample(_FakeSample("0/odom/elsewhere", good, att))  # type: ignore[arg-type]
        sub._on_sample(_FakeSample(sub.key, _FakeBytes(RuntimeError("boom")), att))  # type: ignore[arg-type]
        sub._on_sample(_FakeSample(sub.key, good, _FakeBytes(RuntimeError("boom"))))  # type: ignore[arg-type]
        sub._on_sample(_FakeSample(sub.key, good, att))  # type: ignore[arg-type]
        stats = transport.stats
    assert (stats.malformed_key, stats.malformed_payload, stats.malformed_attachment) == (1, 1, 1)
    assert stats.malformed == 3
    assert len(inbox.items) == 1 and stats.received == 1


def test_callback_errors_are_counted_not_raised(hub: tuple[Transport, str]) -> None:
    sub_side, endpoint = hub
    inbox = Inbox()
    calls: list[float] = []

    def fragile(clock: Any, info: SampleInfo) -> None:
        calls.append(clock.t)
        if clock.t < 1.0:
            raise RuntimeError("callback bug")
        inbox(clock, info)

    sub_side.subscribe("/clock", CLOCK, fragile)
    with _peer(endpoint) as pub_side:
        pub = pub_side.publisher("/clock", CLOCK)
        assert pub.wait_for_subscribers(WAIT_S)
        pub.publish(encode_clock(0.5))
        pub.publish(encode_clock(1.5))
        assert inbox.wait(1)
    assert calls == [0.5, 1.5]
    assert sub_side.stats.callback_errors == 1


def test_closed_transport_refuses_work() -> None:
    transport = Transport()
    pub = transport.publisher("odom", ODOMETRY)
    transport.close()
    transport.close()  # idempotent
    assert transport.closed
    with pytest.raises(TransportError):
        pub.publish(encode_odometry(0.0, [0.0, 0.0, 0.0], 0.0, 0.0))
    with pytest.raises(TransportError):
        transport.publisher("odom", ODOMETRY)
    with pytest.raises(TransportError):
        transport.subscribe("odom", ODOMETRY, Inbox())


def test_publish_needs_bytes() -> None:
    with Transport() as transport:
        pub = transport.publisher("odom", ODOMETRY)
        with pytest.raises(MessageError):
            pub.publish("odom")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("options", "error"),
    [
        ({"layout": "dds"}, TopicNameError),
        ({"domain_id": -1}, TopicNameError),
        ({"namespace": "bad name"}, TopicNameError),
        ({"mode": "router"}, ValueError),
        ({"mode": "client"}, ValueError),  # a client must connect somewhere
        ({"drop": 1.5}, ValueError),
        ({"drop": float("nan")}, ValueError),
        ({"latency_ms": -1.0}, ValueError),
        ({"listen": "tcp/127.0.0.1:0"}, ValueError),  # a string, not a list
        ({"connect": ["127.0.0.1"]}, ValueError),
        # A plain ValueError or TypeError that named nothing.
        ({"drop": "x"}, ValueError),
        ({"drop": None}, ValueError),
        ({"latency_ms": "a"}, ValueError),
    ],
)
def test_invalid_options_are_refused(options: dict[str, Any], error: type[Exception]) -> None:
    from formation_mpc.core.errors import FormationMPCError

    with pytest.raises(error) as info:
        Transport(**options)
    assert isinstance(info.value, FormationMPCError)  # each names the option


def test_taken_port_is_a_transport_error(hub: tuple[Transport, str]) -> None:
    _, endpoint = hub
    with pytest.raises(TransportError, match="could not open"):
        Transport(listen=[endpoint])


def test_unknown_message_type_is_refused() -> None:
    with Transport() as transport, pytest.raises(MessageError, match="unknown message type"):
        transport.publisher("chatter", "std_msgs/msg/String")
