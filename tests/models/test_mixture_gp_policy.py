"""Policy level: a two-route task on which a mixture of GPs must beat a uni-modal GP (issue 10).

A point agent starts at the origin and must pass a wall (``x ∈ [4, 6]``, ``|y| < 1.5``) above or below.
The expert goes straight ahead at 0.2 per step and, before the wall, sideways at ±0.15 per step
(open loop, with small motor noise); half of the demonstrations are the exact mirror images of the
other half (``y → −y``). Between the two routes a uni-modal GP's mean has no lateral component (by
the symmetry) and the averaged field does not push the agent off the centre line quickly, so it
drives into the wall; a mixture that follows one component goes round it.
"""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.models.mixture_gp import MHGP

WALL_X, WALL_HALF_Y, GOAL_X = (4.0, 6.0), 1.5, 9.5


def two_routes(n_per_route: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``2 · n_per_route`` demonstrations (48 steps each): ``n_per_route`` above the wall, their mirror
    images below."""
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


def outcome(policy, start: tuple[float, float], steps: int = 80) -> str:
    """``"goal"`` (``x ≥ 9.5``), ``"wall"`` or ``"timeout"`` of a deterministic rollout ``s ← s + act(s)``."""
    s = np.array(start, dtype=float)
    for _ in range(steps):
        s = s + policy.act(s)
        if WALL_X[0] <= s[0] <= WALL_X[1] and abs(s[1]) < WALL_HALF_Y:
            return "wall"
        if s[0] >= GOAL_X:
            return "goal"
    return "timeout"


CONFIGS = {
    "thesis": lambda m, seed: MHGP.thesis_defaults(num_components=m, seed=seed),
    "default": lambda m, seed: MHGP(num_components=m, seed=seed),
    "registry": lambda m, seed: MHGP(num_components=m, seed=seed, warm_start=True),  # methods._GP's starts
}
STARTS = [(0.0, 0.0), (0.0, 0.02), (0.0, -0.02)]
#: Fewest successful fits of four (demonstration seeds 0, 1 × fit seeds 0, 1), measured over 12 (demo
#: seeds 0–3 × fit seeds 0–2): the default (cold start, gated selection) 12/12; the thesis's configuration
#: ((4.34) follows the flat component of the straight stretch after the wall) 9/12; the warm start
#: (one component keeps most points, and its mean averages the routes) 8/12.
MIN_SUCCESSES = {"default": 4, "thesis": 2, "registry": 2}


def succeeds(policy) -> bool:
    return all(outcome(policy, s) == "goal" for s in STARTS)


@pytest.fixture(scope="module")
def demos():
    return {seed: two_routes(seed=seed) for seed in (0, 1)}


def test_unimodal_gp_drives_into_the_wall(demos):
    """The premise: averaging the routes fails here (with or without the thesis's kernel)."""
    S, A = demos[0]
    for config in ("thesis", "default"):
        policy = CONFIGS[config](1, 0).fit(S, A).as_policy()
        assert [outcome(policy, s) for s in STARTS] == ["wall"] * 3, config


@pytest.mark.parametrize("config", list(CONFIGS))
def test_mixture_goes_round_the_wall(demos, config):
    wins = [succeeds(CONFIGS[config](3, fit_seed).fit(*demos[demo_seed]).as_policy())
            for demo_seed in (0, 1) for fit_seed in (0, 1)]
    assert sum(wins) >= MIN_SUCCESSES[config], wins
