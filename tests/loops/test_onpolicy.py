"""Algorithm 1/2 bookkeeping: only expert-mode pairs are recorded, interventions and failures counted."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig, run_onpolicy_loop
from tests.loops.fakes import ExpertPolicy, GateMethod, ScriptedGate, WallPolicy


def test_only_expert_mode_pairs_are_recorded_and_cut_at_the_budget(aperture):
    env, expert = aperture
    method = GateMethod(lambda: ExpertPolicy(expert), lambda: ScriptedGate(period=10, on=3))
    cfg = OnPolicyLoopConfig(num_initial_demos=2, pairs_per_iteration=40, num_iterations=2, test_episodes=2)
    res = run_onpolicy_loop(env, expert, method, cfg, seed=1)
    init = res.iterations[0].cumulative_expert_actions
    assert method.fit_sizes == [init, init + 40, init + 80]  # exactly the budget per iteration
    assert res.demos.expert_mode.all()
    for it in res.iterations[1:]:
        assert it.expert_pairs == 40
        # 3 expert steps in every 10: each episode has one switch per started period
        assert it.interventions >= it.expert_pairs / 3 - it.episodes
    assert method.rollout_sizes[0] is None and method.rollout_sizes[2] > method.rollout_sizes[1]
    rollouts = res.rollouts
    assert (~rollouts.expert_mode).any() and rollouts.expert_mode.any()  # both modes are kept for Q-learning
    assert res.iterations[-1].test.success_rate == 1.0


def test_interventions_count_auto_to_expert_switches(aperture):
    env, expert = aperture
    method = GateMethod(lambda: ExpertPolicy(expert), lambda: ScriptedGate(period=20, on=5))
    cfg = OnPolicyLoopConfig(num_initial_demos=1, pairs_per_iteration=30, num_iterations=1, test_episodes=1)
    res = run_onpolicy_loop(env, expert, method, cfg, seed=2)
    it = res.iterations[1]
    eps = res.rollouts
    expected = 0
    for e in np.unique(eps.episode):
        m = eps.expert_mode[eps.episode == e]
        expected += int(m[0]) + int(np.sum(m[1:] & ~m[:-1]))
    assert it.interventions == expected > 0


def test_failed_episodes_are_counted_and_the_guard_stops(aperture):
    env, expert = aperture
    method = GateMethod(WallPolicy, lambda: ScriptedGate(period=1000, on=1))  # one expert step per episode
    cfg = OnPolicyLoopConfig(num_initial_demos=1, pairs_per_iteration=50, num_iterations=1, test_episodes=2,
                             max_episodes_per_iteration=4)
    res = run_onpolicy_loop(env, expert, method, cfg, seed=0)
    it = res.iterations[1]
    assert it.episodes == 4 and it.successes == 0 and it.expert_pairs == 4
    assert res.onpolicy_success == 0.0
    assert res.iterations[-1].test.success_rate == 0.0
    assert res.to_dict()["interventions"] == 4


def test_config_validation():
    with pytest.raises(ValueError, match="pairs_per_iteration"):
        OnPolicyLoopConfig(pairs_per_iteration=0)
