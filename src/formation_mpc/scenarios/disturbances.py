"""The ``disturbances`` section: noise, delay and leader-message faults of a simulated run."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Literal, get_args

from pydantic import AfterValidator, BeforeValidator

from formation_mpc.scenarios.fields import (
    MAX_ANGLE,
    MAX_LENGTH,
    MAX_RATE,
    MAX_SPEED,
    Section,
    Seed,
    StepDelay,
    at_most,
    fmt,
    non_negative_in,
    sequence,
    to_number,
)

__all__ = ["LEADER_PREVIEWS", "ActuatorNoise", "DisturbancesConfig", "PoseNoise"]


def _probability_below_one(value: float) -> float:
    if not 0 <= value < 1:
        raise ValueError(
            f"must be a probability in [0, 1) (1 would lose every message), got {fmt(value)}"
        )
    return value


def _std_pair(units: tuple[str, str], labels: str) -> Callable[[object], object]:
    """A before-validator: a list of two numbers (the item types check each one)."""

    def check(value: object) -> object:
        sequence(value)
        assert isinstance(value, list | tuple)
        if len(value) != 2:
            raise ValueError(
                f"must be a list of 2 standard deviations {labels} "
                f"({units[0]}, {units[1]}), got {len(value)} value(s)"
            )
        return value

    return check


_PositionStd = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(non_negative_in("m", "a standard deviation")),
    AfterValidator(at_most(MAX_LENGTH, "m", "lengths of a formation of ground robots")),
]
_HeadingStd = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(non_negative_in("rad", "a standard deviation")),
    AfterValidator(at_most(MAX_ANGLE, "rad", "every angle is within pi of one below that")),
]
_SpeedStd = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(non_negative_in("m/s", "a standard deviation")),
    AfterValidator(at_most(MAX_SPEED, "m/s", "as robot.v_max")),
]
_TurnRateStd = Annotated[
    float,
    BeforeValidator(to_number),
    AfterValidator(non_negative_in("rad/s", "a standard deviation")),
    AfterValidator(at_most(MAX_RATE, "rad/s", "as robot.w_max")),
]
#: ``[position std (m, each axis), heading std (rad)]``.
PoseNoise = Annotated[
    tuple[_PositionStd, _HeadingStd],
    BeforeValidator(_std_pair(("m", "rad"), "[position, heading]")),
]
#: ``[v std (m/s), w std (rad/s)]``.
ActuatorNoise = Annotated[
    tuple[_SpeedStd, _TurnRateStd],
    BeforeValidator(_std_pair(("m/s", "rad/s"), "[v, w]")),
]
#: What the controller assumes about the leader over its horizon.
LeaderPreview = Literal["exact", "hold"]
#: Values of ``leader_preview``.
LEADER_PREVIEWS: tuple[str, ...] = get_args(LeaderPreview)


class DisturbancesConfig(Section):
    """Disturbances of the closed loop (``disturbances``); by default there are none.

    Attributes:
        seed: Seed of the random generator (``numpy.random.default_rng``), an integer >= 0;
            default 0.
        pose_noise: Standard deviations of the measurement noise on the followers' poses:
            ``[position (m, each axis), heading (rad)]``, each >= 0; default ``[0, 0]``.
        actuator_noise: Standard deviations of the noise on the executed speeds:
            ``[v (m/s), w (rad/s)]``, each >= 0; default ``[0, 0]``.
        input_delay: Whole control steps between a command and its execution, >= 0 and
            shorter than the run; default 0.
        leader_preview: ``"exact"`` (default): the controller knows the leader's path over
            its horizon; ``"hold"``: it holds the leader's current ``v, w`` over the horizon.
        leader_loss: Probability in ``[0, 1)`` that the leader's message is lost at a control
            step; default 0.
        plan_loss: Teams only: probability in ``[0, 1)`` that a follower's published plan is
            lost at a control step (the others use the last one they received, shifted by
            its age); default 0.
    """

    seed: Seed = 0
    pose_noise: PoseNoise = (0.0, 0.0)
    actuator_noise: ActuatorNoise = (0.0, 0.0)
    input_delay: StepDelay = 0
    leader_preview: LeaderPreview = "exact"
    leader_loss: Annotated[
        float, BeforeValidator(to_number), AfterValidator(_probability_below_one)
    ] = 0.0
    plan_loss: Annotated[
        float, BeforeValidator(to_number), AfterValidator(_probability_below_one)
    ] = 0.0

    @property
    def active(self) -> bool:
        """Whether any disturbance differs from none (the seed alone does not count)."""
        return self.model_copy(update={"seed": 0}) != DisturbancesConfig()
