"""The recorder node: writes a launch's results folder, apart from the plant.

It listens to the team's topics for the whole run (:class:`~formation_mpc.runtime.
topicstats.TopicStats`: messages per topic, command latencies, each node's fallbacks) and
watches which controller nodes are alive: a node that goes away during the run (killed,
crashed, its link cut) or comes back is an event, stamped with the simulated time last
seen on ``/clock``. When the plant's loop has ended it asks the plant for the run's log
(:mod:`~formation_mpc.runtime.runlog`), builds the record as one process does and writes
``trajectory.csv``, ``scenario.yaml`` and ``metrics.json`` (with ``events`` when there
were any) and ``topics.json`` (what it saw on the topics). A lock-step launch's
``trajectory.csv`` and ``metrics.json`` are the in-process run's.

Its liveliness token tells the plant a recorder is there; it withdraws it once it holds
the log, so the plant may end while the folder is being written.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from formation_mpc.results.files import atomic_write_text, write_metrics, write_run
from formation_mpc.runtime.errors import MessageError
from formation_mpc.runtime.options import PLANT_NODE, RECORDER_NODE, NodeOptions, controller_nodes
from formation_mpc.runtime.presence import Presence
from formation_mpc.runtime.runlog import ReceivedLog, decode_log, record_key, record_of
from formation_mpc.runtime.stats import transport_summary, write_node_stats
from formation_mpc.runtime.stopping import StopSignals
from formation_mpc.runtime.topicstats import TopicStats
from formation_mpc.runtime.transport import Transport

__all__ = ["RecorderNode", "fetch_log"]

_log = logging.getLogger(__name__)

#: How often the recorder asks the plant for the log, and how long one query may take.
_POLL_S = 0.2
_QUERY_S = 5.0
#: Longest the recorder waits for the plant's log once it was asked to stop.
_STOPPING_S = 60.0


def fetch_log(net: Transport, timeout_s: float = _QUERY_S) -> ReceivedLog | None:
    """Ask the plant for the run's log once; ``None`` when it has none to give yet."""
    key = record_key(net.domain_id, net.namespace)
    for reply in net.session.get(key, timeout=timeout_s):
        sample = reply.ok
        if sample is None:
            continue
        try:
            return decode_log(sample.payload.to_bytes())
        except MessageError as exc:
            _log.warning("a reply on %s is not the run's log: %s", key, exc)
    return None


class RecorderNode:
    """Records a launch and writes its results folder.

    Args:
        scenario: The scenario.
        options: Network settings.
        out_dir: The results folder.
    """

    def __init__(self, scenario: Any, options: NodeOptions, out_dir: Path) -> None:
        self.scenario = scenario
        self.options = options
        self.out_dir = Path(out_dir)
        self.nodes = list(controller_nodes(scenario))
        self.events: list[dict[str, Any]] = []
        self._stops = StopSignals()

    def run(self) -> dict[str, Any]:
        """Record until the plant hands over the log; write the folder; return statistics.

        SIGINT or SIGTERM does not cut the record short: the recorder goes on waiting for
        the plant's log (a stopped plant hands over what it ran, marked ``interrupted``)
        while the plant is alive, at most :data:`_STOPPING_S` seconds, and writes the folder.
        A third signal stops it at once.
        """
        with StopSignals() as stops:
            return self._run(stops)

    def _run(self, stops: StopSignals) -> dict[str, Any]:
        self._stops = stops
        net = self.options.transport(seed_offset=20_000, node=RECORDER_NODE)
        stats: dict[str, Any] = {"node": RECORDER_NODE, "status": "failed"}
        watch: Presence | None = None
        own: Presence | None = None
        topics: TopicStats | None = None
        try:
            topics = TopicStats(net, list(self.scenario.follower_names), self.nodes)
            watch = Presence(net, None)
            own = Presence(net, RECORDER_NODE)
            deadline = time.monotonic() + self.options.startup_s
            while not watch.wait_for([PLANT_NODE], _POLL_S):
                if stops.requested:
                    raise KeyboardInterrupt(f"{stops.signal_name} before the plant came up")
                if time.monotonic() > deadline:
                    raise TimeoutError("the plant did not come up")
            received = self._await_log(net, watch, topics)
            own.close()  # the plant may go: the log is here
            result = record_of(self.scenario, received)
            self.events = [e for e in self.events if e["t"] < float(result.times[-1])]
            metrics = write_run(result, self.out_dir, self.scenario.to_yaml())
            if self.events:
                metrics["events"] = self.events
                write_metrics(self.out_dir, metrics)
            summary = {**topics.summary(), "events": self.events}
            atomic_write_text(self.out_dir / "topics.json", json.dumps(summary, indent=2) + "\n")
            stats.update(status=result.status, steps=len(result.commands), events=self.events)
        finally:
            if topics is not None:
                stats["topics"] = topics.summary()
            stats["transport"] = transport_summary(net.stats)
            for presence in (own, watch):
                if presence is not None:
                    presence.close()
            write_node_stats(self.options.stats_path, stats)
            net.close()
        return stats

    def _await_log(self, net: Transport, watch: Presence, topics: TopicStats) -> ReceivedLog:
        """Watch the nodes until the plant serves the log (it does once its loop ended)."""
        alive: set[str] = set()
        seen: set[str] = set()  # a node's first coming up is the start, not an event
        stopped_at: float | None = None
        while True:
            received = fetch_log(net)
            if received is not None:
                return received
            if not watch.is_alive(PLANT_NODE):
                raise RuntimeError("the plant ended without handing over the run's log")
            if self._stops.requested:
                stopped_at = stopped_at if stopped_at is not None else time.monotonic()
                if time.monotonic() - stopped_at > _STOPPING_S:
                    raise KeyboardInterrupt(
                        f"{self._stops.signal_name}: the plant did not hand over its log "
                        f"within {_STOPPING_S:.0f} s"
                    )
            deadline = time.monotonic() + _POLL_S
            while time.monotonic() < deadline:
                now = set(watch.alive() & set(self.nodes))
                t = topics.clock
                for node in sorted(alive - now):
                    self._event(t, node, "lost")
                for node in sorted((now - alive) & seen):
                    self._event(t, node, "joined")
                seen |= now
                alive = now
                time.sleep(0.02)

    def _event(self, t: float | None, node: str, kind: str) -> None:
        _log.info("%s %s at t = %s", node, kind, t)
        self.events.append({"t": 0.0 if t is None else t, "node": node, "kind": kind})
