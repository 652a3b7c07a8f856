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


def two_routes_demos(n_per_route: int = 3, seed: int = 0, episodes: bool = False):
    """``2 · n_per_route`` demonstrations (48 steps each): ``n_per_route`` above the wall, then their
    mirror images below. :returns: ``(S [N, 2], A [N, 2])``, and with ``episodes`` also ``[N]`` demonstration
    ids (``0 … 2·n_per_route − 1``; for ``MHGP.fit(..., groups=)``)."""
    if n_per_route < 1:
        raise ValueError(f"n_per_route must be >= 1; got {n_per_route}")
    rng = np.random.default_rng(seed)
    S, A, E = [], [], []
    for e in range(n_per_route):
        s = np.zeros(2)
        while s[0] < GOAL_X:
            a = np.array([0.2, 0.15 if s[0] < WALL_X[0] else 0.0]) + rng.normal(0.0, 0.005, 2)
            S.append(s.copy())
            A.append(a)
            E.append(e)
            s = s + a
    S, A, E = np.array(S), np.array(A), np.array(E)
    flip = np.array([1.0, -1.0])
    out = np.r_[S, S * flip], np.r_[A, A * flip]
    return (*out, np.r_[E, E + n_per_route]) if episodes else out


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
