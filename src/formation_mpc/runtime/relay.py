"""A robot driver's odometry as the controllers' exact state: the relay node.

A real robot's driver publishes ``<robot>/odom`` (``nav_msgs/msg/Odometry``) and drives the
robot from ``<robot>/cmd_vel``; the controller nodes read ``<robot>/state``. The relay turns
one into the other for one robot: the step index is the stamp's nearest multiple of the
control step, ``t`` is that step's time exactly as the plant would hold it (``k * step``),
and the heading is unwrapped against the previous one, as the simulation keeps headings
continuous. Odometry between two control instants (a driver at a higher rate) is passed on
only once per step: the first message of each new step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formation_mpc.runtime.mailbox import Mailbox
from formation_mpc.runtime.messages import ODOMETRY, Odometry
from formation_mpc.runtime.options import NodeOptions
from formation_mpc.runtime.presence import Presence
from formation_mpc.runtime.stats import transport_summary, write_node_stats
from formation_mpc.runtime.stopping import StopSignals
from formation_mpc.runtime.transport import Publisher
from formation_mpc.runtime.wire import STATE, encode_state, topic

__all__ = ["OdomRelay", "unwrap_heading"]


def unwrap_heading(previous: float | None, yaw: float) -> float:
    """``yaw`` plus the whole turns that bring it nearest to ``previous`` (if any)."""
    if previous is None:
        return yaw
    return yaw + 2.0 * math.pi * round((previous - yaw) / (2.0 * math.pi))


class OdomRelay:
    """Publishes ``<robot>/state`` from ``<robot>/odom`` for one robot.

    Args:
        robot: The robot's name.
        step: The scenario's control step (s).
        options: Network settings.
    """

    def __init__(self, robot: str, step: float, options: NodeOptions) -> None:
        self.robot = robot
        self.step = float(step)
        self.options = options
        self.mail = Mailbox()
        self._last_k = -1
        self._heading: float | None = None
        self._pub: Publisher | None = None
        self.stats: dict[str, Any] = {"node": f"relay-{robot}", "relayed": 0, "skipped": 0}

    def on_odometry(self, odom: Odometry, _info: object = None) -> None:
        """Relay one odometry message (called by the subscription)."""
        k = round(odom.t / self.step)
        if k <= self._last_k or self._pub is None:
            self.stats["skipped"] += 1
            return
        self._last_k = k
        self._heading = unwrap_heading(self._heading, float(odom.pose[2]))
        pose = np.array([odom.pose[0], odom.pose[1], self._heading])
        self._pub.publish(encode_state(k, k * self.step, pose, odom.v, odom.w))
        self.stats["relayed"] += 1

    def run(self) -> dict[str, Any]:
        """Relay until a signal asks to stop; return the statistics."""
        with StopSignals(self.mail.close):
            return self._run()

    def _run(self) -> dict[str, Any]:
        net = self.options.transport(node=f"relay_{self.robot}")
        presence: Presence | None = None
        try:
            self._pub = net.publisher(topic(self.robot, "state"), STATE)
            net.subscribe(topic(self.robot, "odom"), ODOMETRY, self.on_odometry)
            presence = Presence(net, f"relay-{self.robot}")
            while not self.mail.closed:
                self.mail.wait(lambda: False, 0.5)
        finally:
            self.stats["transport"] = transport_summary(net.stats)
            if presence is not None:
                presence.close()
            write_node_stats(self.options.stats_path, self.stats)
            net.close()
        return self.stats
