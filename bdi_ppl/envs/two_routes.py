"""A minimal two-route task for policy-level checks of multi-modal learners (issue 10).

A point agent starts at the origin and must pass a wall (``x ∈ [4, 6]``, ``|y| < 1.5``) above or below
it to reach ``x ≥ 9.5``. The demonstrator goes straight ahead at 0.2 per step and, before the wall,
sideways at ±0.15 per step (open loop, with motor noise of standard deviation 0.005); half of the
demonstrations are the exact mirror images of the other half (``y → −y``). Between the routes a
uni-modal regressor's mean has no lateral component (by the symmetry) and the averaged field does not
push the agent off the centre line, so it drives into the wall; a mixture that follows one component
goes round it. Deterministic kinematics ``s ← s + π(s)``, no Gymnasium wrapper: it is a check, not a
benchmark task.

>>> S, A = two_routes_demos(n_per_route=1, seed=0)
>>> S.shape, A.shape
((96, 2), (96, 2))
>>> two_routes_outcome(lambda s: np.array([0.2, 0.0]))
'wall'
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["WALL_X", "WALL_HALF_Y", "GOAL_X", "two_routes_demos", "two_routes_outcome"]

WALL_X, WALL_HALF_Y, GOAL_X = (4.0, 6.0), 1.5, 9.5


def two_routes_demos(n_per_route: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``2 · n_per_route`` demonstrations (48 steps each): ``n_per_route`` above the wall, then their
    mirror images below. :returns: ``(S [N, 2], A [N, 2])``."""
    if n_per_route < 1:
        raise ValueError(f"n_per_route must be >= 1; got {n_per_route}")
    rng = np.random.default_rng(seed)
    S, A = [], []
    for _ in range(n_per_route):
        s = np.zeros(2)
        while s[0] < GOAL_X:
            a = np.array([0.2, 0.15 if s[0] < WALL_X[0] else 0.0]) + rng.normal(0.0, 0.005, 2)
            S.append(s.copy())
            A.append(a)
            s = s + a
    S, A = np.array(S), np.array(A)
    flip = np.array([1.0, -1.0])
    return np.r_[S, S * flip], np.r_[A, A * flip]


def two_routes_outcome(act: Callable[[np.ndarray], np.ndarray], start: tuple[float, float] = (0.0, 0.0),
                       steps: int = 80) -> str:
    """``"goal"`` (``x ≥ 9.5``), ``"wall"`` or ``"timeout"`` of the rollout ``s ← s + act(s)`` from ``start``."""
    s = np.array(start, dtype=float)
    for _ in range(steps):
        s = s + np.asarray(act(s), dtype=float)
        if WALL_X[0] <= s[0] <= WALL_X[1] and abs(s[1]) < WALL_HALF_Y:
            return "wall"
        if s[0] >= GOAL_X:
            return "goal"
    return "timeout"
