"""Algorithm 3/4 bookkeeping: σ²_1 = 0, labels are the intended actions, the >5 failure rule."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.loops.disturbance import DisturbanceLoopConfig, run_disturbance_loop
from tests.loops.fakes import ConstantDisturbance, ExpertPolicy


def _run(env, expert, variance, *, k=2, per=2, tests=2, callback=None):
    method = ConstantDisturbance(lambda: ExpertPolicy(expert), variance)
    cfg = DisturbanceLoopConfig(num_iterations=k, demos_per_iteration=per, final_attempts=2, test_episodes=tests)
    return method, run_disturbance_loop(env, expert, method, cfg, seed=3, callback=callback)


def test_first_iteration_is_clean_then_disturbance_is_injected(aperture):
    env, expert = aperture
    seen = {}
    _, res = _run(env, expert, 0.04, callback=lambda e, p: seen.setdefault(p["iteration"], p))
    first, second = seen[1]["new_demos"], seen[2]["new_demos"]
    np.testing.assert_array_equal(first.executed_actions, first.actions)  # σ²_1 = 0
    assert np.all(seen[1]["injected_variance"] == 0)
    eps = second.executed_actions - second.actions
    assert np.abs(eps).max() > 0
    # labels are the intended actions: the executed ones differ by N(0, 0.04) noise (std 0.2), clipped
    assert 0.12 < eps.std() < 0.28
    np.testing.assert_allclose(seen[2]["injected_variance"], 0.04)
    assert res.iterations[1].mean_disturbance == pytest.approx(0.04)
    assert [it.num_trajectories for it in res.iterations] == [2, 4]
    assert res.demos.num_episodes == 4 and res.demos.success.all()


def test_aggregation_and_metrics(aperture):
    env, expert = aperture
    method, res = _run(env, expert, 0.0, k=3, per=1, tests=3)
    assert len(method.fits) == 3 and method.fits == sorted(method.fits)  # D grows: D ← D ∪ D_k
    assert method.fits[-1] == res.demos.num_transitions
    assert not res.learning_failure
    assert res.final_test.success_rate == 1.0 and res.final_test.num_episodes == 3
    assert res.final_demo_success == 1.0
    d = res.to_dict()
    assert d["num_trajectories"] == 3 and d["test_performance"] == 1.0
    assert all(it["test"]["num_episodes"] == 3 for it in d["iterations"])
    # each test episode's outcome is kept in order (Table 4.4's 10-execution rate beside the 100)
    assert d["final_test"]["outcomes"] == [True, True, True]
    assert res.final_test.success_rate_of_first(2) == 1.0


def test_first_n_success_rate():
    from bdi_ppl.loops.common import EvalResult

    r = EvalResult(0.5, 4, outcomes=[True, False, False, True])
    assert r.success_rate_of_first(1) == 1.0 and r.success_rate_of_first(3) == pytest.approx(1 / 3)
    assert r.success_rate_of_first(10) == 0.5
    with pytest.raises(ValueError, match="n"):
        r.success_rate_of_first(0)
    with pytest.raises(ValueError, match="outcomes"):
        EvalResult(1.0, 1).success_rate_of_first(1)


def test_more_than_five_failures_is_a_learning_failure(aperture):
    env, expert = aperture
    # a huge disturbance from iteration 2 on: every demonstration collides
    method, res = _run(env, expert, 25.0, k=4)
    assert res.learning_failure
    assert len(res.iterations) == 2 and len(method.fits) == 1  # stopped in iteration 2, no refit
    it = res.iterations[1]
    assert it.failures == 6 and it.attempts == 6 and it.successes == 0  # the 6th failure (> 5) stops it
    assert res.final_test is None and np.isnan(res.final_demo_success)
    assert res.to_dict()["learning_failure"] is True


def test_a_failing_iterations_demonstrations_reach_the_callback(aperture, tmp_path):
    """The successful demonstrations of the iteration that ends in a learning failure, with their injected
    level, are reported (event "failed") and saved by the study's ArtifactSaver; no policy is fitted on them."""
    from bdi_ppl.artifacts import ArtifactSaver

    env, expert = aperture
    events = []
    saver = ArtifactSaver(tmp_path, env, "disturbance")

    def callback(event, payload):
        events.append((event, payload["iteration"], payload["new_demos"].num_episodes))
        saver(event, payload)

    method, res = _run(env, expert, 0.04, k=3, per=8, tests=0, callback=callback)
    k = len(res.iterations)
    assert res.learning_failure and len(method.fits) == k - 1
    it = res.iterations[-1]
    assert it.failures == 6 and it.successes > 0, "this seed's failing iteration must have demonstrated something"
    assert events == [*[("fit", j, 8) for j in range(1, k)], ("failed", k, it.successes)]
    var = np.load(tmp_path / f"iter{k}_injected_variance.npy")
    assert var.shape[0] == np.load(tmp_path / f"iter{k}_demos.npz")["states"].shape[0] and np.allclose(var, 0.04)


def test_config_validation():
    with pytest.raises(ValueError, match="num_iterations"):
        DisturbanceLoopConfig(num_iterations=0)
    with pytest.raises(ValueError, match="demos_per_iteration"):
        DisturbanceLoopConfig(demos_per_iteration=1.5)
