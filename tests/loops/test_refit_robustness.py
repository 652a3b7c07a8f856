"""Refit robustness (the chapter-3 policies): the same data, fitted from other initialisations, should give the same
closed-loop outcome. Checked on one committed pair of the aperture_v1 task, DP-OnIL_UCB seed 0's training data after
iteration 5 (``studies/ch3_aperture_v1_refit_data``), whose registry refits are a coin flip (fit seeds 0-5:
100 / 0 / 100 / 0 / 100 / 100 % over 30 tests, ``benchmarks/onpolicy_refit_seeds.py``; docs/changelog.md,
2026-12-24 and 2026-12-25)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bdi_ppl.envs import make_task
from bdi_ppl.loops.common import evaluate_policy
from bdi_ppl.methods import _nn, ensemble_heads, get_method
from bdi_ppl.models.ensemble import EnsemblePolicy
from benchmarks.onpolicy_refit_seeds import training_data

STUDY = Path(__file__).resolve().parents[2] / "studies" / "ch3_aperture_v1_refit_data"
PAIR = STUDY / "results" / "DP-OnIL_UCB" / "seed0"
#: the benchmark's test starts (its --test-seed) and fewer episodes: a failing fit fails on all of them
TESTS, TEST_SEED = 10, 123


@pytest.fixture(scope="module")
def data():
    cfg = json.loads((PAIR.parents[2] / "config.json").read_text())
    env = make_task(cfg["task"], **cfg.get("task_options", {}))
    return training_data(PAIR, 5, int(cfg["loop_config"]["pairs_per_iteration"])), env


def _successes(data, fit_seeds, **overrides) -> list[float]:
    demos, env = data
    params = get_method("onpolicy", "DP-OnIL_UCB").resolve(overrides)
    kw = {**_nn(params, np.random.default_rng(0)), **ensemble_heads(params)}
    out = []
    for s in fit_seeds:
        pi = EnsemblePolicy(**{**kw, "seed": s}).fit(demos.states, demos.actions, groups=demos.episode)
        out.append(evaluate_policy(env, pi, TESTS, np.random.default_rng(TEST_SEED)).success_rate)
    return out


@pytest.mark.xfail(strict=True, reason="the registry's fits of these data succeed or fail by their initialisation "
                   "(fit seed 0: 100 %, fit seed 1: 0 %); not yet fixed")
def test_the_registrys_refits_agree(data):
    rates = _successes(data, [0, 1])
    assert max(rates) - min(rates) <= 0.2, rates


def test_a_larger_learning_rate_makes_these_refits_agree(data):
    """Adam's learning rate 10⁻² (the registry's 10⁻³, Table A.1): 100 % on all six fit seeds of this pair and of
    seeds 1 and 2's (benchmarks/results/refit_noise/ap_DP-OnIL_UCB_s*_lr01.json); not the registry's default, as it
    lowers shaft reach v2's refits."""
    rates = _successes(data, [0, 1], lr=1e-2)
    assert min(rates) >= 0.9, rates
