"""Pieces both loops share: evaluation of a learned policy, per-iteration records, callbacks."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from bdi_ppl.checks import check_int
from bdi_ppl.protocols import Policy
from bdi_ppl.seeding import child_seed

__all__ = ["EvalResult", "evaluate_policy", "Callback", "Timer", "check_positive_int"]

#: ``callback(event, payload)``; events are ``"fit"`` (after every refit) and ``"iteration"``.
Callback = Callable[[str, dict[str, Any]], None]


def check_positive_int(name: str, value: Any, minimum: int = 1) -> int:
    """``value`` as an int ≥ ``minimum``, or a ValueError naming ``name`` (:func:`bdi_ppl.checks.check_int`)."""
    return check_int(name, value, minimum)


@dataclass
class EvalResult:
    """Robot-autonomous test performance: ``num_success / num_episodes`` from the task's test starts;
    ``outcomes`` keeps each episode's success in order, so a table can also give the rate over the first few
    (the thesis's robot tables used 10 or 20 executions: :meth:`success_rate_of_first`)."""

    success_rate: float
    num_episodes: int
    terminations: dict[str, int] = field(default_factory=dict)
    mean_length: float = 0.0
    trajectories: list[np.ndarray] = field(default_factory=list, repr=False)
    outcomes: list[bool] = field(default_factory=list, repr=False)

    def success_rate_of_first(self, n: int) -> float:
        """The success rate over the first ``n`` test episodes (all of them if there are fewer)."""
        n = check_positive_int("n", n)
        if not self.outcomes:
            raise ValueError("this EvalResult keeps no per-episode outcomes")
        return float(np.mean(self.outcomes[:n]))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("trajectories")
        return d


def evaluate_policy(
    env: gym.Env,
    policy: Policy,
    num_episodes: int,
    rng: np.random.Generator,
    *,
    noise: str = "test",
    keep_trajectories: int = 0,
) -> EvalResult:
    """Run ``num_episodes`` test episodes of ``policy`` alone (no expert) and count successes.

    :param env: an unwrapped task env (``bdi_ppl.envs.make_task``).
    :param keep_trajectories: keep the state sequences of the first few episodes (for figures).
    """
    from bdi_ppl.envs.rollout import run_episode

    num_episodes = check_positive_int("num_episodes", num_episodes)
    lengths, term, outcomes = [], {}, []
    trajs: list[np.ndarray] = []
    for i in range(num_episodes):
        demo, summary = run_episode(env, policy, seed=child_seed(rng), noise=noise)
        outcomes.append(bool(demo.success[0]))
        lengths.append(demo.num_transitions)
        key = str(summary.get("termination"))
        term[key] = term.get(key, 0) + 1
        if i < keep_trajectories:
            trajs.append(np.vstack([demo.states, demo.next_states[-1:]]))
    return EvalResult(sum(outcomes) / num_episodes, num_episodes, term, float(np.mean(lengths)), trajs, outcomes)


@contextmanager
def Timer() -> Iterator[list[float]]:
    """``with Timer() as t: ...`` then ``t[0]`` is the elapsed wall time in seconds."""
    out = [0.0]
    start = time.perf_counter()
    try:
        yield out
    finally:
        out[0] = time.perf_counter() - start
