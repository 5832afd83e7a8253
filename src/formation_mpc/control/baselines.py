"""Controllers to compare the MPC against.

:class:`FeedbackLinearization` is the input-output linearising law of the leader-following
literature, ``u = G^-1 (F u_i + K z)``, which makes ``z' = -K z`` wherever ``G`` is
invertible and the result is within the limits; here it is saturated to the limits.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec, measured_poses, measured_time
from formation_mpc.formations.base import FormationModel
from formation_mpc.mpc.controller import LeaderPreview, sample_leader

__all__ = ["FeedbackLinearization"]


class FeedbackLinearization:
    """Saturated feedback-linearising formation controller ``u = sat(G^-1 (F u_i + K z))``.

    Args:
        model: Formation model.
        robot: Followers' limits.
        K: Gains (diagonal), one per formation state, each finite and > 0.

    Raises:
        ConfigurationError: If ``K`` does not give one finite positive gain per state.
    """

    name = "fl"

    def __init__(self, model: FormationModel, robot: RobotSpec, K: ArrayLike) -> None:
        self.model = model
        self.robot = robot
        gains = np.asarray(K, dtype=float)
        if gains.shape != (model.nz,) or not np.all(np.isfinite(gains) & (gains > 0)):
            raise ConfigurationError(
                "mpc.K", f"{model.nz} finite gains > 0 for {model.name}, got {gains.tolist()}"
            )
        self.K = np.diag(gains)

    def reset(self) -> None:
        """Nothing to forget: the law is static."""

    def step(
        self, t: float, poses: ArrayLike, leader: LeaderPreview
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Commands ``(n_followers, 2)`` within the limits, and diagnostics.

        Where ``G`` is singular or the law is not finite the robots are stopped, and the
        ``status`` diagnostic says why.

        Raises:
            ConfigurationError: ``t`` is not a finite time, or ``poses`` is not
                ``(n_followers, 3)``.
            LeaderError: ``leader.sample`` raised, or returned the wrong number of samples.
        """
        t0 = time.perf_counter()
        t = measured_time(t)
        poses = measured_poses(poses, self.model.n_followers)
        track = sample_leader(leader, np.array([t]), self.model.n_refs)
        lp, ui = track.poses[0], track.inputs[0]
        m = self.model
        status = "ok"
        try:
            Gm = m.G(lp, poses)
            rhs = m.F(lp, poses) @ ui + self.K @ m.error(lp, poses)
            if abs(float(m.singularity_fn(lp, poses.reshape(-1), m.desired))) < 1e-6:
                raise np.linalg.LinAlgError("singular G")
            u = np.linalg.solve(Gm, rhs).reshape(m.n_followers, 2)
            if not np.all(np.isfinite(u)):
                raise np.linalg.LinAlgError("non-finite input")
        except np.linalg.LinAlgError as exc:
            u = np.zeros((m.n_followers, 2))
            status = f"stop: {exc}"
        cmd = self.robot.saturate(u)
        info = {"status": status, "solve_ms": (time.perf_counter() - t0) * 1e3}
        return cmd, info
