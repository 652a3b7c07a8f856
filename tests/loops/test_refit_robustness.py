"""Refit robustness (the chapter-3 policies): the same data, fitted from other initialisations, should give the same
closed-loop outcome. Checked on one committed pair of the aperture_v1 task, DP-OnIL_UCB seed 0's training data after
iteration 5 (``studies/ch3_aperture_v1_refit_data``), whose registry refits are a coin flip (fit seeds 0-5:
100 / 0 / 100 / 0 / 100 / 100 % over 30 tests, ``benchmarks/onpolicy_refit_seeds.py``; docs/changelog.md,
2026-12-24 and 2026-12-25)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bdi_ppl.loops.common import evaluate_policy
from bdi_ppl.models.ensemble import EnsemblePolicy
from benchmarks.onpolicy_refit_seeds import refit_setup

PAIR = Path(__file__).resolve().parents[2] / "studies" / "ch3_aperture_v1_refit_data" / "results" / "DP-OnIL_UCB"
#: the benchmark's test starts (its --test-seed) and fewer episodes: a failing fit fails on all of them
TESTS, TEST_SEED = 10, 123


def _successes(fit_seeds, **overrides) -> list[float]:
    """Refits of seed 0's data after iteration 5, as ``benchmarks/onpolicy_refit_seeds.py`` makes them."""
    _, demos, kw, env = refit_setup(PAIR / "seed0", 5, overrides)
    out = []
    for s in fit_seeds:
        pi = EnsemblePolicy(**{**kw, "seed": s}).fit(demos.states, demos.actions, groups=demos.episode)
        out.append(evaluate_policy(env, pi, TESTS, np.random.default_rng(TEST_SEED)).success_rate)
    return out


@pytest.mark.xfail(strict=True, reason="the registry's fits of these data succeed or fail by their initialisation "
                   "(fit seed 0: 100 %, fit seed 1: 0 %); not yet fixed")
def test_the_registrys_refits_agree():
    rates = _successes([0, 1])
    assert max(rates) - min(rates) <= 0.2, rates


def test_a_larger_learning_rate_makes_these_refits_agree():
    """Adam's learning rate 10⁻² (the registry's 10⁻³, Table A.1): 100 % on all six fit seeds of this pair and of
    seeds 1 and 2's (benchmarks/results/refit_noise/ap_DP-OnIL_UCB_s*_lr01.json); not the registry's default, as it
    lowers shaft reach v2's refits."""
    rates = _successes([0, 1], lr=1e-2)
    assert min(rates) >= 0.9, rates


def test_full_batch_lbfgs_makes_these_refits_agree():
    """Every head fitted by full-batch L-BFGS (``optimizer="lbfgs"``) at the registry's budget of 300 (iterations
    here): 100 % on all six fit seeds of this pair and of seeds 1 and 2's
    (benchmarks/results/refit_lbfgs/ap_DP-OnIL_UCB_s*_lbfgs.json); not the registry's default, as it leaves most
    shaft reach v2 pairs a coin flip (docs/changelog.md, 2026-12-25, "full-batch L-BFGS")."""
    rates = _successes([0, 1], optimizer="lbfgs")
    assert min(rates) >= 0.9, rates
