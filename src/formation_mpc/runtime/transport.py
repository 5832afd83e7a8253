"""Publish and subscribe ROS 2 messages over a zenoh session.

The session's options and lifetime are here; a publisher's work is in
:mod:`~formation_mpc.runtime.publisher`, a subscription's in
:mod:`~formation_mpc.runtime.subscription` and the counters in
:mod:`~formation_mpc.runtime.counters` (all re-exported from here).

A :class:`Transport` is one zenoh session. Its publishers send CDR bytes on the key of their topic
(see :mod:`formation_mpc.runtime.keys`) and, in the ``rmw_zenoh`` layout, attach to each sample
the sequence number, source timestamp and GID that rmw_zenoh subscribers expect. Its
subscriptions decode what arrives and hand it to a callback.

By default the session is a zenoh *peer* that listens on ``tcp/127.0.0.1:<any port>`` and has
multicast scouting off, so it reaches nothing beyond this machine's loopback and nothing at all
until ``connect`` names an endpoint (another peer's, or a router's such as rmw_zenoh's
``tcp/127.0.0.1:7447``); peers connected to a common one learn of each other by gossip.

For experiments, the publishing side can lose messages (``drop``, a probability drawn per message
from a generator seeded by ``seed``, the publisher's key and its rank on that key) and delay them
(``latency_ms``, on one background thread per transport, at most 10 000 in flight). A dropped
message still takes a sequence number, as a message lost on the network would.

Given a node name in the ``rmw_zenoh`` layout, the transport also declares rmw_zenoh's graph
tokens (:mod:`~formation_mpc.runtime.graph`): the node's, and one per publisher and
subscription while it exists, so ``ros2 node list`` and ``ros2 topic list`` show them.

Samples whose key, attachment or payload is malformed are logged and dropped; so are exceptions
of the callbacks: nothing raises into zenoh's threads. :attr:`Transport.stats` counts them.
Callbacks run on zenoh's threads: hand the message over to your own thread if the work is long.
"""

from __future__ import annotations

import json
import logging
import numbers
import threading
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, Literal, Self, TypeVar, overload

import numpy as np
import zenoh

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.runtime._delay import DelayLine
from formation_mpc.runtime.counters import Counters, TransportStats
from formation_mpc.runtime.errors import TopicNameError, TransportError
from formation_mpc.runtime.graph import GraphTokens, check_node_name
from formation_mpc.runtime.keys import (
    LAYOUTS,
    Layout,
    normalize_namespace,
    topic_key,
)
from formation_mpc.runtime.messages import MessageType, message_type
from formation_mpc.runtime.publisher import Publisher
from formation_mpc.runtime.subscription import SampleInfo, Subscription

__all__ = ["Publisher", "SampleInfo", "Subscription", "Transport", "TransportStats"]

_log = logging.getLogger(__name__)

M = TypeVar("M")
Mode = Literal["peer", "client"]

_DEFAULT_PEER_LISTEN = ("tcp/127.0.0.1:0",)
_DELAY_CAPACITY = 10_000


class Transport:
    """A zenoh session that carries ROS 2 messages.

    Args:
        layout: Key layout, ``"rmw_zenoh"`` or ``"ros2dds"`` (see :mod:`.keys`).
        domain_id: ``ROS_DOMAIN_ID`` (in ``rmw_zenoh`` keys only).
        namespace: Namespace of relative topic names (``rmw_zenoh``), or the bridge's namespace
            that prefixes every topic (``ros2dds``).
        mode: Zenoh mode, ``"peer"`` or ``"client"`` (a client needs ``connect``).
        connect: Endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
        listen: Endpoints to listen on; defaults to ``["tcp/127.0.0.1:0"]`` for a peer and to
            none for a client.
        drop: Probability in ``[0, 1]`` that a published message is lost.
        latency_ms: Delay added to each published message, in milliseconds.
        seed: Seed of the loss draws.
        node: The ROS 2 node name this transport is, announced with its publishers and
            subscriptions in rmw_zenoh's graph (``rmw_zenoh`` layout only; ``None``: none).

    Raises:
        TopicNameError: ``layout``, ``domain_id``, ``namespace`` or ``node`` is invalid.
        ConfigurationError: ``mode``, ``drop``, ``latency_ms`` or the endpoints are invalid
            (a ``ValueError``).
        TransportError: Zenoh cannot open the session (e.g. the listen port is taken).
    """

    def __init__(
        self,
        layout: Layout = "rmw_zenoh",
        *,
        domain_id: int = 0,
        namespace: str = "",
        mode: Mode = "peer",
        connect: Sequence[str] = (),
        listen: Sequence[str] | None = None,
        drop: float = 0.0,
        latency_ms: float = 0.0,
        seed: int = 0,
        node: str | None = None,
    ) -> None:
        if node is not None:
            check_node_name(node)
        if layout not in LAYOUTS:
            raise TopicNameError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if isinstance(domain_id, bool) or not isinstance(domain_id, int) or domain_id < 0:
            raise TopicNameError(f"domain_id must be a non-negative integer, got {domain_id!r}")
        if mode not in ("peer", "client"):
            raise ConfigurationError("mode", f"must be 'peer' or 'client', got {mode!r}")
        for option, value in (("drop", drop), ("latency_ms", latency_ms)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigurationError(option, f"must be a number, got {value!r}")
        if not 0.0 <= float(drop) <= 1.0:
            raise ConfigurationError("drop", f"must be a probability in [0, 1], got {drop!r}")
        if not 0.0 <= float(latency_ms) < float("inf"):
            raise ConfigurationError(
                "latency_ms", f"must be finite and non-negative, got {latency_ms!r}"
            )
        connect_list = _endpoints(connect, "connect")
        if listen is None:
            listen = _DEFAULT_PEER_LISTEN if mode == "peer" else ()
        listen_list = _endpoints(listen, "listen")
        if mode == "client" and not connect_list:
            raise ConfigurationError("connect", "a zenoh client needs at least one endpoint")

        self.layout: Layout = layout
        self.domain_id = domain_id
        self.namespace = normalize_namespace(namespace)
        self.mode: Mode = mode
        self.connect: tuple[str, ...] = connect_list
        self.listen: tuple[str, ...] = listen_list
        self.drop = float(drop)
        self.latency_ms = float(latency_ms)
        self.seed = int(seed)

        self._counters = Counters()
        self._lock = threading.Lock()
        self._closed = False
        self._publishers: list[Publisher] = []
        self._subscriptions: list[Subscription] = []
        self._ranks: Counter[str] = Counter()
        self._delay_line: DelayLine | None = None
        self._session = self._open()
        self.node = node
        self._graph: GraphTokens | None = None
        if node is not None and layout == "rmw_zenoh":
            self._graph = GraphTokens(self._session, domain_id, self.namespace, node)

    # --- public API ---

    def publisher(self, topic: str, msg_type: str | MessageType[Any]) -> Publisher:
        """Declare a publisher.

        Args:
            topic: Topic name, relative to the namespace or absolute.
            msg_type: A :class:`MessageType` or its ROS 2 name, e.g. ``"nav_msgs/msg/Odometry"``.

        Returns:
            The publisher.

        Raises:
            TopicNameError: The topic cannot be mapped to a key.
            MessageError: The message type is not one the runtime carries.
            TransportError: The transport is closed.
        """
        kind = message_type(msg_type)
        key = self.key(topic, kind.name)
        with self._lock:
            self._check_open()
            rank = self._ranks[key]
            self._ranks[key] += 1
        rng = np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(zlib.crc32(key.encode()), rank))
        )
        pub = Publisher(self, topic, kind, key, rng)
        with self._lock:
            self._publishers.append(pub)
        return pub

    @overload
    def subscribe(
        self, topic: str, msg_type: MessageType[M], callback: Callable[[M, SampleInfo], None]
    ) -> Subscription: ...

    @overload
    def subscribe(
        self, topic: str, msg_type: str, callback: Callable[[Any, SampleInfo], None]
    ) -> Subscription: ...

    def subscribe(
        self,
        topic: str,
        msg_type: str | MessageType[Any],
        callback: Callable[[Any, SampleInfo], None],
    ) -> Subscription:
        """Declare a subscription.

        Args:
            topic: Topic name, relative to the namespace or absolute.
            msg_type: A :class:`MessageType` or its ROS 2 name.
            callback: Called on a zenoh thread with each decoded message and its
                :class:`SampleInfo`; its exceptions are logged and counted.

        Returns:
            The subscription.

        Raises:
            TopicNameError: The topic cannot be mapped to a key.
            MessageError: The message type is not one the runtime carries.
            TransportError: The transport is closed.
        """
        kind = message_type(msg_type)
        key = self.key(topic, kind.name)
        self._check_open()
        sub = Subscription(self, topic, kind, key, callback)
        with self._lock:
            self._subscriptions.append(sub)
        return sub

    def key(self, topic: str, msg_type: str) -> str:
        """The zenoh key of a topic in this transport's layout, domain and namespace.

        Args:
            topic: Topic name.
            msg_type: ROS 2 type name.

        Returns:
            The key expression.
        """
        return topic_key(
            topic,
            msg_type,
            layout=self.layout,
            domain_id=self.domain_id,
            namespace=self.namespace,
        )

    @property
    def stats(self) -> TransportStats:
        """A snapshot of the counters."""
        return self._counters.snapshot()

    @property
    def session(self) -> zenoh.Session:
        """The zenoh session itself (for liveliness tokens and other zenoh features)."""
        return self._session

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def close(self) -> None:
        """Stop delayed sends, undeclare every publisher and subscription, close the session.

        Calling it again does nothing.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            delay_line, self._delay_line = self._delay_line, None
            publishers, self._publishers = self._publishers, []
            subscriptions, self._subscriptions = self._subscriptions, []
        if delay_line is not None:
            discarded = delay_line.close()
            if discarded:
                self._counters.add("discarded", discarded)
        for sub in subscriptions:
            sub.close()
        for pub in publishers:
            pub.close()
        if self._graph is not None:
            self._graph.close()
        try:
            self._session.close()
        except Exception:  # closing twice or a broken link: nothing left to do
            _log.debug("closing the zenoh session failed", exc_info=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return (
            f"Transport(layout={self.layout!r}, domain_id={self.domain_id}, "
            f"namespace={self.namespace!r}, mode={self.mode!r}, {state})"
        )

    # --- internals used by Publisher and Subscription ---

    def _open(self) -> zenoh.Session:
        config = zenoh.Config()
        try:
            config.insert_json5("mode", json.dumps(self.mode))
            config.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
            config.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
            config.insert_json5("scouting/multicast/enabled", "false")
        except Exception as exc:
            raise ConfigurationError("listen/connect", f"invalid zenoh endpoints: {exc}") from exc
        try:
            return zenoh.open(config)
        except Exception as exc:
            raise TransportError(
                f"zenoh could not open a {self.mode} session "
                f"(listen={list(self.listen)}, connect={list(self.connect)}): {exc}"
            ) from exc

    def _graph_token(self, kind: Literal["MP", "MS"], topic: str, msg_type: str) -> Any:
        return None if self._graph is None else self._graph.declare(kind, topic, msg_type)

    def _withdraw(self, token: Any) -> None:
        if token is not None and self._graph is not None:
            self._graph.withdraw(token)

    def _check_open(self) -> None:
        if self._closed:
            raise TransportError("the transport is closed")

    def _declare_publisher(self, key: str) -> zenoh.Publisher:
        try:
            return self._session.declare_publisher(key)
        except Exception as exc:
            raise TransportError(f"zenoh could not declare a publisher on {key!r}: {exc}") from exc

    def _declare_subscriber(
        self, key: str, handler: Callable[[zenoh.Sample], None]
    ) -> zenoh.Subscriber[None]:
        try:
            return self._session.declare_subscriber(key, handler)
        except Exception as exc:
            raise TransportError(f"zenoh could not declare a subscriber on {key!r}: {exc}") from exc

    def _delay(self, action: Callable[[], None]) -> bool:
        with self._lock:
            if self._closed:
                return False
            if self._delay_line is None:
                self._delay_line = DelayLine(_DELAY_CAPACITY)
            line = self._delay_line
        return line.schedule(self.latency_ms / 1000.0, action)


def _endpoints(endpoints: Sequence[str], what: str) -> tuple[str, ...]:
    if isinstance(endpoints, str):
        raise ConfigurationError(what, f"must be a list of endpoints, got the string {endpoints!r}")
    out = tuple(endpoints)
    for endpoint in out:
        if not isinstance(endpoint, str) or "/" not in endpoint:
            raise ConfigurationError(
                what, f"an endpoint must look like 'tcp/127.0.0.1:7447', got {endpoint!r}"
            )
    return out
