"""A run's log as bytes, from the plant to the recorder, and the record built from it.

The plant alone sees what the record is made of: the true poses (the controllers get
measured ones, noisy under ``pose_noise``), the commands applied (after actuator noise and
input delay) and every step's diagnostics row. When the loop ends, the plant serves the
run's log as one JSON document (:func:`encode_log`) on a zenoh queryable; the recorder
asks for it until it is answered (a query is answered over zenoh's reliable link, so the
transport's ``drop`` option, which loses published messages, cannot lose it), rebuilds the
:class:`~formation_mpc.sim.log.RunLog` (:func:`decode_log`) and makes the record with
:func:`~formation_mpc.sim.loop.record_run`, as the in-process run does
(:func:`record_of`). Numbers are written by :func:`repr` and read back exactly, so the
record is the plant's bit for bit.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.results.record import SimResult
from formation_mpc.results.recovery import clip_spans
from formation_mpc.runtime.errors import MessageError
from formation_mpc.sim.log import RunLog
from formation_mpc.sim.loop import record_run
from formation_mpc.sim.measure import FormationMeasure

__all__ = ["ReceivedLog", "decode_log", "encode_log", "record_key", "record_of"]

_FORMAT = "formation_mpc/run-log/1"


def record_key(domain_id: int, namespace: str) -> str:
    """The zenoh key the plant serves the run's log on (beside the presence tokens)."""
    ns = namespace.strip("/").replace("/", ".") or "_"
    return f"formation_mpc/{domain_id}/{ns}/record"


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not a log value: {type(value).__name__}")


def encode_log(result: SimResult, controller: str) -> bytes:
    """The log of a finished run (its record without what the recorder measures again).

    Args:
        result: The plant's record of the run.
        controller: The controller's name, as the record gives it.

    Returns:
        UTF-8 JSON: step, times, true poses (the final ones last), applied commands,
        diagnostics columns, status and reason.
    """
    doc = {
        "format": _FORMAT,
        "step": result.step,
        "controller": controller,
        "times": result.times,
        "poses": result.follower_poses,
        "commands": result.commands,
        "diagnostics": result.diagnostics,
        "status": result.status,
        "reason": result.reason,
    }
    return json.dumps(doc, default=_plain).encode()


@dataclass
class ReceivedLog:
    """A run's log as the recorder received it.

    Attributes:
        log: The run log, as the plant's loop recorded it.
        final_poses: The followers' true poses at the end.
        controller: The controller's name.
    """

    log: RunLog
    final_poses: NDArray[np.float64]
    controller: str


def decode_log(data: bytes) -> ReceivedLog:
    """Read :func:`encode_log`'s bytes.

    Raises:
        MessageError: Not a run log, or its parts disagree in length.
    """
    try:
        doc = json.loads(bytes(data).decode())
        if doc.get("format") != _FORMAT:
            raise ValueError(f"format {doc.get('format')!r}")
        step = float(doc["step"])
        times = [float(t) for t in doc["times"]]
        poses = np.asarray(doc["poses"], dtype=float)
        commands = np.asarray(doc["commands"], dtype=float)
        n = len(commands)
        if len(times) != n + 1 or len(poses) != n + 1 or not math.isfinite(step):
            raise ValueError(f"{len(times)} times and {len(poses)} poses for {n} commands")
        log = RunLog(step)
        log.times = times[:n]
        log.poses = [p.copy() for p in poses[:n]]
        log.commands = [c.copy() for c in commands]
        log.diags = {str(k): list(v) for k, v in dict(doc["diagnostics"]).items()}
        log.status, log.reason = str(doc["status"]), str(doc["reason"])
        return ReceivedLog(log, poses[n].copy(), str(doc["controller"]))
    except (ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as exc:
        raise MessageError(f"not a run log: {exc}") from None


def record_of(scenario: Any, received: ReceivedLog) -> SimResult:
    """The record of a scenario's run from its log, as one process makes it.

    The same measure and metadata as :func:`~formation_mpc.scenarios.simulation.simulate`.
    """
    robot = scenario.robot_spec()
    common: dict[str, Any] = {
        "leader": scenario.build_leader(),
        "robot": robot,
        "controller": received.controller,
        "name": scenario.name,
        "stage_weights": scenario.mpc.P,
    }
    if getattr(scenario, "is_team", False):
        formation = FormationMeasure.of_graph(scenario.team_graph(), robot.d)
        common["obstacles"] = scenario.obstacles_array()
        common["safety_radius"] = scenario.safety_radius
    else:
        from formation_mpc.scenarios.building import build_model

        formation = FormationMeasure.of_model(build_model(scenario), scenario.follower_names)
    result = record_run(formation, received.log, received.final_poses, **common)
    if getattr(scenario, "is_team", False) and len(result.times):
        result.warned_spans = clip_spans(scenario.warned_spans(), float(result.times[-1]))
    return result
