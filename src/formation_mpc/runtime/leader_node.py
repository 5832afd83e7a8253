"""The leader node: publishes the virtual leader's ``leader/odom`` at every tick of ``/clock``.

The controllers know the virtual leader's path from the scenario, as the paper's followers
know its future (a reference trajectory shared by the team), so a lost leader message
cannot upset them; this node is what a ROS 2 tool (RViz, a bag recorder) sees of it, and
the place where a real leader robot's driver would publish instead.
"""

from __future__ import annotations

import time
from typing import Any

from formation_mpc.runtime.mailbox import Mailbox
from formation_mpc.runtime.messages import CLOCK, ODOMETRY, encode_odometry
from formation_mpc.runtime.options import LEADER_NODE, PLANT_NODE, NodeOptions
from formation_mpc.runtime.presence import Presence
from formation_mpc.runtime.stats import transport_summary, write_node_stats
from formation_mpc.runtime.stopping import StopSignals
from formation_mpc.runtime.wire import topic

__all__ = ["LeaderNode"]


class LeaderNode:
    """Publishes the scenario's leader on ``leader/odom``.

    Args:
        scenario: The scenario.
        options: Network settings.
    """

    def __init__(self, scenario: Any, options: NodeOptions) -> None:
        self.leader = scenario.build_leader()
        self.options = options
        self.mail = Mailbox()

    def run(self) -> dict[str, Any]:
        """Serve until the plant ends or a signal asks to stop; return the statistics."""
        with StopSignals(self.mail.close):
            return self._run()

    def _run(self) -> dict[str, Any]:
        net = self.options.transport(seed_offset=10_000, node=LEADER_NODE)
        stats: dict[str, Any] = {"node": LEADER_NODE, "published": 0}
        presence: Presence | None = None
        try:
            odom = net.publisher(topic(LEADER_NODE, "odom"), ODOMETRY)
            net.subscribe("/clock", CLOCK, self.mail.receiver("clock", PLANT_NODE))
            presence = Presence(net, LEADER_NODE)
            deadline = time.monotonic() + self.options.startup_s
            while not presence.wait_for([PLANT_NODE], 0.2):
                if self.mail.closed or time.monotonic() > deadline:
                    break
            serial = [0]
            while not self.mail.closed:
                if not self.mail.wait(lambda: _newer(self.mail, serial[0]), 0.5):
                    if not presence.is_alive(PLANT_NODE):
                        break
                    continue
                letter = self.mail.get("clock", PLANT_NODE)
                assert letter is not None
                serial[0] = letter.serial
                state = self.leader.state(letter.value.t)
                odom.publish(
                    encode_odometry(
                        state.t,
                        [state.x, state.y, state.theta],
                        state.v,
                        state.w,
                        frame_id="map",
                        child_frame_id="leader/base_link",
                    )
                )
                stats["published"] += 1
        finally:
            stats["transport"] = transport_summary(net.stats)
            if presence is not None:
                presence.close()
            write_node_stats(self.options.stats_path, stats)
            net.close()
        return stats


def _newer(mail: Mailbox, serial: int) -> bool:
    letter = mail.get("clock", PLANT_NODE)
    return letter is not None and letter.serial > serial
