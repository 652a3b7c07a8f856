"""Report tables: mean ± std over seeds, learning failures excluded from task performance, Welch t-tests."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.report import mean_std, summary_table, welch_p


def test_welch_p_is_scipys_welch_test_without_its_constant_group_warning():
    """The same p as ``scipy.stats.ttest_ind(equal_var=False)``, including a group with no spread (a method at 100 %
    on every seed), where scipy warns of a precision loss and the test is still defined (here: no warning at all,
    the suite runs bdi_ppl's warnings as errors)."""
    import warnings

    from scipy.stats import ttest_ind

    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.normal(size=rng.integers(2, 8)), rng.normal(1.0, 2.0, size=rng.integers(2, 8))
        assert welch_p(list(a), list(b)) == pytest.approx(ttest_ind(a, b, equal_var=False).pvalue, rel=1e-9, abs=1e-15)
    constant, spread = [1.0, 1.0, 1.0], [0.5, 0.6, 0.7]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # scipy's own precision warning on the constant group
        expected = ttest_ind(constant, spread, equal_var=False).pvalue
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert welch_p(constant, spread) == pytest.approx(expected, rel=1e-12)


def test_mean_std_and_welch():
    assert mean_std([0.5, 1.0]) == "75.0 ± 35.4"
    assert mean_std([None, float("nan")]) == "n/a"
    assert welch_p([0.1, 0.2, 0.15], [0.9, 0.95, 0.85]) < 1e-3
    assert np.isnan(welch_p([1.0, 1.0], [1.0, 1.0]))


def _dist(label, seed, fail, perf, demo):
    its = [{"successes": 2, "attempts": 2, "fit_seconds": 1.0}]
    return {"label": label, "method": label, "seed": seed, "learning_failure": fail, "test_performance": perf,
            "final_demo_success": demo, "num_trajectories": 4, "iterations": its}


def test_disturbance_table_excludes_learning_failures_from_performance():
    cfg = {"name": "t", "task": "wall_wide", "seeds": [0, 1], "loop": "disturbance",
           "runs": [{"label": "A"}, {"label": "B"}]}
    rows = [_dist("A", 0, False, 1.0, 1.0), _dist("A", 1, True, None, float("nan")),
            _dist("B", 0, False, 0.2, 1.0), _dist("B", 1, False, 0.4, 0.8)]
    table = summary_table(cfg, rows)
    assert "| A | 2 | 100.0 ± 0.0 | 100.0 ± 0.0 | 100.0 ± 0.0 | 1/2 |" in table
    assert "| B | 2 | 90.0 ± 14.1 | 100.0 ± 0.0 | 30.0 ± 14.1 | 0/2 |" in table


def test_onpolicy_table_tests_against_dp_onil_ucb():
    cfg = {"name": "t", "task": "aperture", "seeds": [0, 1, 2], "loop": "onpolicy",
           "runs": [{"label": "BC"}, {"label": "DAgger"}, {"label": "DP-OnIL_UCB"}]}
    rows = []
    for label, demo in (("BC", [1, 1, 1]), ("DAgger", [0.5, 0.55, 0.45]), ("DP-OnIL_UCB", [0.95, 0.97, 0.99])):
        for s, d in enumerate(demo):
            rows.append({"label": label, "method": label, "seed": s, "onpolicy_success": d,
                         "autonomous_success": 0.9, "interventions": 3, "expert_actions": 800})
    table = summary_table(cfg, rows)
    assert "p vs DP-OnIL_UCB" in table
    assert "| BC | 3 | n/a (expert only) | 90.0 ± 0.0 | 3.0 | 800 | — / nan |" in table
    dagger = next(line for line in table.splitlines() if line.startswith("| DAgger"))
    assert "50.0 ± 5.0" in dagger and "0.0013**" in dagger
