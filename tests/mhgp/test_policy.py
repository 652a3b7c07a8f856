"""Policy level: the two-route task of :mod:`bdi_ppl.envs.two_routes`, on which a mixture of GPs must
beat a uni-modal GP (issue 10). Sweep over more seeds: ``benchmarks/mhgp_two_routes.py``."""

from __future__ import annotations

import pytest

from bdi_ppl.envs.two_routes import two_routes_demos, two_routes_outcome
from bdi_ppl.mhgp.model import MHGP

CONFIGS = {
    "thesis": lambda m, seed: MHGP.thesis_defaults(num_components=m, seed=seed),
    "default": lambda m, seed: MHGP(num_components=m, seed=seed),
    "warm": lambda m, seed: MHGP(num_components=m, seed=seed, warm_start=True),  # the warm start, per-point z
    # methods._GP: the warm start from the bound-chosen lengthscale, one assignment per demonstration, episodes
    # that keep to the components they started on
    "registry": lambda m, seed: MHGP(num_components=m, seed=seed, warm_start=True, warm_lengthscales=(1.0, 0.1),
                                     episode_gate=True),
}
#: configurations fitted with one assignment per demonstration (fit(..., groups=episode ids))
GROUPED = {"registry"}
STARTS = [(0.0, 0.0), (0.0, 0.02), (0.0, -0.02)]
#: Fewest successful fits of four (demonstration seeds 0, 1 × fit seeds 0, 1), measured over 12 (demo
#: seeds 0–3 × fit seeds 0–2): the default (cold start, gated selection) 12/12; the thesis's configuration
#: ((4.34) follows the flat component of the straight stretch after the wall) 9/12; the warm start
#: (one component keeps most points, and its mean averages the routes) 8/12; the registry's (warm start, one
#: assignment per demonstration) 12/12 (``benchmarks/mhgp_two_routes.py --configs registry_demo_ls01``), and
#: 12/12 with its episodes kept to the components they started on (``--configs registry_gate``, 2026-12-22).
MIN_SUCCESSES = {"default": 4, "thesis": 2, "warm": 2, "registry": 4}
#: The (demonstration seed, fit seed) pairs fitted: ``make test`` fits two of the four, a different fit seed on each
#: demonstration seed, and asks for the same share of successes (half for the thesis's and the warm start's
#: configurations, all for the others); ``pytest -m slow`` fits all four
FITS = {"fast": ((0, 0), (1, 1)), "slow": ((0, 0), (0, 1), (1, 0), (1, 1))}
#: configurations checked by ``pytest -m slow`` only: the warm start with per-point q(Z) is neither the registry's nor
#: the thesis's, and its fits are the costliest here; the registry's warm start is checked in ``make test``
SLOW = {"warm"}


def succeeds(policy) -> bool:
    def outcome(start) -> str:
        policy.reset()  # each start is an episode of its own (``episode_gate`` keeps per-episode state)
        return two_routes_outcome(policy.act, start)

    return all(outcome(s) == "goal" for s in STARTS)


@pytest.fixture(scope="module")
def demos():
    return {seed: two_routes_demos(seed=seed, episodes=True) for seed in (0, 1)}


def test_unimodal_gp_drives_into_the_wall(demos):
    """The premise: averaging the routes fails here (with or without the thesis's kernel)."""
    S, A, _ = demos[0]
    for config in ("thesis", "default"):
        policy = CONFIGS[config](1, 0).fit(S, A).as_policy()
        assert [two_routes_outcome(policy.act, s) for s in STARTS] == ["wall"] * 3, config


@pytest.mark.parametrize("fits", [pytest.param("slow", marks=pytest.mark.slow), "fast"])
@pytest.mark.parametrize("config", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in CONFIGS])
def test_mixture_goes_round_the_wall(demos, config, fits):
    def fit(demo_seed, fit_seed):
        S, A, E = demos[demo_seed]
        return CONFIGS[config](3, fit_seed).fit(S, A, groups=E if config in GROUPED else None)

    wins = [succeeds(fit(demo_seed, fit_seed).as_policy()) for demo_seed, fit_seed in FITS[fits]]
    assert sum(wins) >= MIN_SUCCESSES[config] * len(wins) / 4, wins
