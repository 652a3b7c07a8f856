"""The on-policy loop: Algorithm 1 (DAgger) / Algorithm 2 (DP-OnIL) and their gated relatives.

1. Collect ``num_initial_demos`` expert demonstrations; fit the policy (and, per method, the precision
   estimator or the Q-function) on them (Algorithm 2, lines 1–2).
2. For ``k = 1..K``: run episodes of the meta-policy (2.5) in which the gate ``g(s)`` hands control to the
   expert (expert mode: the expert acts and ``(s, a*, v*)`` is recorded) or leaves it to the learned policy
   (auto mode: nothing is recorded for training). An episode that collides, leaves the task space or times
   out is a failed on-policy demonstration. Stop once ``pairs_per_iteration`` expert-mode pairs are
   collected (the last episode is cut there, section 3.5.1), aggregate ``D ← D ∪ D_k`` (3.6), refit.
3. After the initial fit and after every iteration, test the learned policy alone (robot-autonomous
   performance) and record the cumulative number of expert actions.

BC (expert-only data topped up to the same number of expert actions) is this loop with a gate that is
always in expert mode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from bdi_ppl.data import Demonstrations
from bdi_ppl.loops.common import Callback, EvalResult, Timer, check_positive_int, evaluate_policy
from bdi_ppl.protocols import Expert, Gate, Policy
from bdi_ppl.seeding import child_seed, spawn

__all__ = ["OnPolicyMethod", "OnPolicyLoopConfig", "OnPolicyResult", "run_onpolicy_loop"]


class OnPolicyMethod(Protocol):
    """What a chapter-3 method plugs into the loop."""

    def fit(self, demos: Demonstrations, robot_rollouts: Demonstrations | None,
            rng: np.random.Generator) -> Policy:
        """Fit on the expert-mode data ``demos``; ``robot_rollouts`` holds every on-policy transition
        so far (auto and expert mode, with episode outcomes) for methods that learn from the robot's own
        episodes (ThriftyDAgger's Q-function)."""

    def gate(self, iteration: int, policy: Policy, demos: Demonstrations, expert: Expert,
             rng: np.random.Generator) -> Gate:
        """The gate ``g(s)`` of iteration ``k`` (e.g. χ calibrated on the current training states)."""


@dataclass(frozen=True)
class OnPolicyLoopConfig:
    """:param num_initial_demos: expert trajectories before the loop (3 in section 3.5.1).
    :param pairs_per_iteration: expert-mode pairs per iteration (100).
    :param num_iterations: ``K`` (5). :param test_episodes: autonomous test episodes per evaluation (100).
    :param max_episodes_per_iteration: guard against a gate that never asks for the expert.
    """

    num_initial_demos: int = 3
    pairs_per_iteration: int = 100
    num_iterations: int = 5
    test_episodes: int = 100
    max_episodes_per_iteration: int = 100
    keep_test_trajectories: int = 10

    def __post_init__(self) -> None:
        check_positive_int("num_initial_demos", self.num_initial_demos)
        check_positive_int("pairs_per_iteration", self.pairs_per_iteration)
        check_positive_int("num_iterations", self.num_iterations)
        check_positive_int("test_episodes", self.test_episodes, minimum=0)
        check_positive_int("max_episodes_per_iteration", self.max_episodes_per_iteration)
        check_positive_int("keep_test_trajectories", self.keep_test_trajectories, minimum=0)


@dataclass
class OnPolicyIteration:
    iteration: int
    episodes: int = 0
    successes: int = 0
    interventions: int = 0
    expert_pairs: int = 0
    cumulative_expert_actions: int = 0
    fit_seconds: float = float("nan")
    test: EvalResult | None = None
    gate: dict[str, float] | None = None  # a threshold gate's χ and its place among the training risks

    def to_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration, "episodes": self.episodes, "successes": self.successes, "gate": self.gate,
            "demo_success": self.successes / self.episodes if self.episodes else float("nan"),
            "interventions": self.interventions, "expert_pairs": self.expert_pairs,
            "cumulative_expert_actions": self.cumulative_expert_actions, "fit_seconds": self.fit_seconds,
            "test": None if self.test is None else self.test.to_dict(),
        }


@dataclass
class OnPolicyResult:
    iterations: list[OnPolicyIteration] = field(default_factory=list)
    demos: Demonstrations | None = None
    rollouts: Demonstrations | None = None
    policy: Policy | None = None

    @property
    def onpolicy_success(self) -> float:
        """Success probability over all on-policy training episodes (section 3.5)."""
        eps = sum(it.episodes for it in self.iterations[1:])
        return sum(it.successes for it in self.iterations[1:]) / eps if eps else float("nan")

    def to_dict(self) -> dict[str, Any]:
        final = self.iterations[-1].test if self.iterations else None
        return {
            "onpolicy_success": self.onpolicy_success,
            "autonomous_success": None if final is None else final.success_rate,
            "interventions": sum(it.interventions for it in self.iterations[1:]),
            "expert_actions": self.iterations[-1].cumulative_expert_actions if self.iterations else 0,
            "iterations": [it.to_dict() for it in self.iterations],
        }


def _expert_episodes(env: gym.Env, expert: Expert, n: int, rng: np.random.Generator) -> Demonstrations:
    from bdi_ppl.envs.rollout import run_episode

    return Demonstrations.concatenate(
        [run_episode(env, expert, seed=child_seed(rng), noise="train")[0] for _ in range(n)])


def _cut(demo: Demonstrations, budget: int) -> Demonstrations:
    """The transitions up to and including the ``budget``-th expert-mode pair."""
    idx = np.flatnonzero(demo.expert_mode)
    if len(idx) <= budget:
        return demo
    keep = np.zeros(demo.num_transitions, bool)
    keep[: idx[budget - 1] + 1] = True
    return demo.select(keep)


def run_onpolicy_loop(
    env: gym.Env,
    expert: Expert,
    method: OnPolicyMethod,
    config: OnPolicyLoopConfig,
    seed: int,
    *,
    callback: Callback | None = None,
) -> OnPolicyResult:
    """Algorithm 2 (and 1) for one method and one seed; see the module docstring."""
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.envs.wrappers import Intervention

    rng_init, rng_ep, rng_fit, rng_test, rng_gate = spawn(seed, 5)
    result = OnPolicyResult()
    demos = _expert_episodes(env, expert, config.num_initial_demos, rng_init)
    rollouts: Demonstrations | None = None
    it0 = OnPolicyIteration(0, cumulative_expert_actions=demos.num_transitions)
    with Timer() as t:
        policy = method.fit(demos, None, rng_fit)
    it0.fit_seconds = t[0]
    result.iterations.append(it0)
    if callback is not None:
        callback("fit", {"iteration": 0, "policy": policy, "demos": demos, "method": method})
    if config.test_episodes:
        it0.test = evaluate_policy(env, policy, config.test_episodes, rng_test,
                                   keep_trajectories=config.keep_test_trajectories)
    for k in range(1, config.num_iterations + 1):
        gate = method.gate(k, policy, demos, expert, rng_gate)
        meta = Intervention(env, policy, expert, gate, rng_ep)
        rec = OnPolicyIteration(k, gate=dict(getattr(gate, "calibration", {})) or None)
        new: list[Demonstrations] = []
        episodes: list[Demonstrations] = []
        while rec.expert_pairs < config.pairs_per_iteration and rec.episodes < config.max_episodes_per_iteration:
            demo, summary = run_episode(meta, None, seed=child_seed(rng_ep), noise="train")
            rec.episodes += 1
            rec.successes += bool(demo.success[0])
            rec.interventions += int(summary.get("interventions", 0))
            episodes.append(demo)
            cut = _cut(demo, config.pairs_per_iteration - rec.expert_pairs)
            if cut.expert_mode.any():
                new.append(cut.expert_only())
                rec.expert_pairs += int(cut.expert_mode.sum())
        if new:
            demos = demos.concat(*new)
        batch = Demonstrations.concatenate(episodes)
        rollouts = batch if rollouts is None else rollouts.concat(batch)
        rec.cumulative_expert_actions = demos.num_transitions
        with Timer() as t:
            policy = method.fit(demos, rollouts, rng_fit)
        rec.fit_seconds = t[0]
        result.iterations.append(rec)
        if callback is not None:
            callback("fit", {"iteration": k, "policy": policy, "demos": demos, "method": method,
                             "episodes": batch})
        if config.test_episodes:
            rec.test = evaluate_policy(env, policy, config.test_episodes, rng_test,
                                       keep_trajectories=config.keep_test_trajectories)
    result.demos, result.rollouts, result.policy = demos, rollouts, policy
    return result
