"""The disturbance-injection loop: Algorithm 3 (BDI) / Algorithm 4 (MHGP-BDI), and DART (section 2.3).

Per iteration ``k = 1..K``:

1. collect ``N_k`` *successful* demonstrations from the expert through
   :class:`~bdi_ppl.envs.wrappers.DisturbanceInjection` with the current disturbance ``σ²_k(s)``
   (``σ²_1 = 0``: the first iteration is clean, section 4.4). A demonstration that fails (wall contact,
   leaving the task space, time limit) is discarded and retried; more than ``max_failures`` (5) failed
   demonstrations in one iteration is a *learning failure*: the method stops there (section 4.4.1);
2. aggregate ``D ← D ∪ D_k`` (labels are the intended expert actions ``a*``);
3. refit the policy (and the disturbance model) on ``D`` and set ``σ²_{k+1}`` from it.

The loop only knows the :class:`DisturbanceMethod` protocol below, the ``Policy`` protocol and a
``variance_fn``; what a method is (BC, DART, MHGP-BDI, ...) lives in :mod:`bdi_ppl.methods`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from bdi_ppl.checks import check_bool
from bdi_ppl.data import Demonstrations
from bdi_ppl.loops.common import Callback, EvalResult, Timer, check_positive_int, evaluate_policy
from bdi_ppl.protocols import Expert, Policy
from bdi_ppl.seeding import child_seed, spawn

__all__ = ["DisturbanceMethod", "DisturbanceLoopConfig", "DisturbanceResult", "run_disturbance_loop",
           "VarianceFn", "collect_demonstrations"]

#: ``σ²(s)``: state ``[Q]`` → per-dimension variance ``[D]``; ``None`` means no disturbance.
VarianceFn = Callable[[np.ndarray], np.ndarray]


class DisturbanceMethod(Protocol):
    """What a chapter-4 method plugs into the loop."""

    def fit(self, demos: Demonstrations, rng: np.random.Generator) -> Policy:
        """Fit the policy (and any disturbance model) on all demonstrations so far."""

    def next_disturbance(
        self, policy: Policy, previous: Policy | None, new_demos: Demonstrations
    ) -> VarianceFn | None:
        """``σ²_{k+1}`` after the refit: ``None`` for no injection (BC-type methods)."""


@dataclass(frozen=True)
class DisturbanceLoopConfig:
    """:param num_iterations: ``K``. :param demos_per_iteration: ``N_k`` successful trajectories.
    :param max_failures: failed demonstrations allowed per iteration (more ⇒ learning failure).
    :param final_attempts: demonstration attempts with the final disturbance, no data kept (Fig 4.7 a/c).
    :param test_episodes: robot-autonomous test episodes per evaluation (test start noise).
    :param test_every_iteration: evaluate after every iteration (Fig 4.7 b/d) or only at the end.
    :param keep_test_trajectories: state sequences of the first test episodes kept for figures.
    """

    num_iterations: int = 6
    demos_per_iteration: int = 2
    max_failures: int = 5
    final_attempts: int = 10
    test_episodes: int = 100
    test_every_iteration: bool = True
    keep_test_trajectories: int = 10

    def __post_init__(self) -> None:
        check_positive_int("num_iterations", self.num_iterations)
        check_positive_int("demos_per_iteration", self.demos_per_iteration)
        check_positive_int("max_failures", self.max_failures, minimum=0)
        check_positive_int("final_attempts", self.final_attempts, minimum=0)
        check_positive_int("test_episodes", self.test_episodes, minimum=0)
        check_bool("test_every_iteration", self.test_every_iteration)
        check_positive_int("keep_test_trajectories", self.keep_test_trajectories, minimum=0)


@dataclass
class IterationRecord:
    iteration: int
    attempts: int
    successes: int
    failures: int
    num_trajectories: int
    num_transitions: int
    fit_seconds: float = float("nan")
    mean_disturbance: float = 0.0
    test: EvalResult | None = None

    @property
    def demo_success(self) -> float:
        return self.successes / self.attempts if self.attempts else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration, "attempts": self.attempts, "successes": self.successes,
            "failures": self.failures, "demo_success": self.demo_success,
            "num_trajectories": self.num_trajectories, "num_transitions": self.num_transitions,
            "fit_seconds": self.fit_seconds, "mean_disturbance": self.mean_disturbance,
            "test": None if self.test is None else self.test.to_dict(),
        }


@dataclass
class DisturbanceResult:
    """Everything one (method, seed) run of the loop measured."""

    iterations: list[IterationRecord] = field(default_factory=list)
    learning_failure: bool = False
    final_demo_success: float = float("nan")
    final_test: EvalResult | None = None
    demos: Demonstrations | None = None
    policy: Policy | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "learning_failure": self.learning_failure,
            "final_demo_success": self.final_demo_success,
            "test_performance": None if self.final_test is None else self.final_test.success_rate,
            "num_trajectories": self.iterations[-1].num_trajectories if self.iterations else 0,
            "iterations": [it.to_dict() for it in self.iterations],
            "final_test": None if self.final_test is None else self.final_test.to_dict(),
        }


def collect_demonstrations(
    env: gym.Env,
    expert: Expert,
    variance_fn: VarianceFn | None,
    num_success: int,
    rng: np.random.Generator,
    *,
    max_failures: int | None = None,
    max_attempts: int | None = None,
) -> tuple[list[Demonstrations], int, int, np.ndarray]:
    """Demonstrate through ``DisturbanceInjection(env, variance_fn)`` until ``num_success`` successes.

    Stops early once failures exceed ``max_failures`` (the learning-failure rule) or attempts reach
    ``max_attempts``. :returns: (successful episodes, attempts, failures, injected variance ``[n, D]``
    at every state of the successful episodes).
    """
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.envs.wrappers import DisturbanceInjection

    action_dim = int(np.prod(env.action_space.shape))
    zero = np.zeros(action_dim)
    vfn = variance_fn if variance_fn is not None else (lambda s: zero)
    wrapped = DisturbanceInjection(env, vfn, rng)
    kept: list[Demonstrations] = []
    variances: list[np.ndarray] = []
    attempts = failures = 0
    while len(kept) < num_success:
        if max_failures is not None and failures > max_failures:
            break
        if max_attempts is not None and attempts >= max_attempts:
            break
        attempts += 1
        demo, _ = run_episode(wrapped, expert, seed=child_seed(rng), noise="train")
        if demo.success[0]:
            kept.append(demo)
            variances.append(np.stack([np.broadcast_to(vfn(s), (action_dim,)) for s in demo.states]))
        else:
            failures += 1
    var = np.concatenate(variances) if variances else np.zeros((0, action_dim))
    return kept, attempts, failures, var


def run_disturbance_loop(
    env: gym.Env,
    expert: Expert,
    method: DisturbanceMethod,
    config: DisturbanceLoopConfig,
    seed: int,
    *,
    callback: Callback | None = None,
) -> DisturbanceResult:
    """Algorithm 3/4 for one method and one seed. See the module docstring.

    :param env: the (unwrapped) task env; it is wrapped for disturbance injection here.
    :param expert: the algorithmic demonstrator.
    :param callback: called as ``callback("fit", {...})`` after every refit (the study saves artifacts), and
        as ``callback("failed", {"iteration", "new_demos", "injected_variance"})`` with the successful
        demonstrations of an iteration that ends in a learning failure (if it has any).
    """
    rng_demo, rng_fit, rng_test, rng_final = spawn(seed, 4)
    result = DisturbanceResult()
    variance_fn: VarianceFn | None = None  # σ²_1 = 0
    policy: Policy | None = None
    demos: Demonstrations | None = None
    for k in range(1, config.num_iterations + 1):
        kept, attempts, failures, injected = collect_demonstrations(
            env, expert, variance_fn, config.demos_per_iteration, rng_demo,
            max_failures=config.max_failures,
        )
        n_traj = (result.iterations[-1].num_trajectories if result.iterations else 0) + len(kept)
        record = IterationRecord(k, attempts, len(kept), failures, n_traj,
                                 demos.num_transitions if demos is not None else 0,
                                 mean_disturbance=float(injected.mean()) if injected.size else 0.0)
        result.iterations.append(record)
        if failures > config.max_failures:
            result.learning_failure = True
            if callback is not None and kept:  # what the failing iteration did demonstrate, under what level
                callback("failed", {"iteration": k, "new_demos": Demonstrations.concatenate(kept),
                                    "injected_variance": injected})
            break
        new = Demonstrations.concatenate(kept)
        demos = new if demos is None else demos.concat(new)
        record.num_transitions = demos.num_transitions
        with Timer() as t:
            previous, policy = policy, method.fit(demos, rng_fit)
            variance_fn = method.next_disturbance(policy, previous, new)
        record.fit_seconds = t[0]
        if callback is not None:
            callback("fit", {"iteration": k, "policy": policy, "demos": demos, "new_demos": new,
                             "injected_variance": injected, "variance_fn": variance_fn})
        if config.test_episodes and (config.test_every_iteration or k == config.num_iterations):
            record.test = evaluate_policy(env, policy, config.test_episodes, rng_test,
                                          keep_trajectories=config.keep_test_trajectories)
    result.demos, result.policy = demos, policy
    if result.learning_failure or policy is None:
        return result
    result.final_test = result.iterations[-1].test
    if config.final_attempts:
        kept, attempts, _, _ = collect_demonstrations(
            env, expert, variance_fn, config.final_attempts, rng_final, max_attempts=config.final_attempts)
        result.final_demo_success = len(kept) / attempts
    return result
