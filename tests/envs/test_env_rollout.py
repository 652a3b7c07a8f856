"""run_episode / collect output consistency (bdi_ppl/envs/rollout.py)."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.data import Demonstrations, position_speed
from bdi_ppl.envs import TASK_NAMES, make_task
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.rollout import collect, run_episode
from bdi_ppl.envs.wrappers import DisturbanceInjection


class GoalSeeker:
    """A hand-made Policy: straight at the goal at 0.4 cm/step (crashes into walls)."""

    def __init__(self, goal) -> None:
        self.goal, self.resets = np.asarray(goal, float), []

    def reset(self, rng: np.random.Generator | None = None) -> None:
        self.resets.append(rng)

    def act(self, state: np.ndarray) -> np.ndarray:
        d = self.goal - state
        return 0.4 * d / max(np.linalg.norm(d), 1e-9)

    def predict(self, states):
        raise NotImplementedError


@pytest.mark.parametrize("name", TASK_NAMES)
def test_expert_episode_record_is_consistent(name: str) -> None:
    env = make_task(name)
    demo, summary = run_episode(env, make_expert(env, np.random.default_rng(0)), seed=3)
    assert isinstance(demo, Demonstrations) and demo.num_episodes == 1
    assert summary["length"] == demo.num_transitions and summary["interventions"] == 0
    assert summary["termination"] == "success" and summary["success"] and demo.success.tolist() == [True]
    assert np.array_equal(demo.states[1:], demo.next_states[:-1])  # one contiguous path
    assert np.array_equal(demo.speeds, position_speed(demo.states, demo.next_states))
    assert np.array_equal(demo.actions, demo.executed_actions)  # no disturbance
    assert demo.expert_mode.all() and np.all(demo.episode == 0)
    env2 = make_task(name)
    first, _ = env2.reset(seed=3, options={"noise": "train"})
    assert np.array_equal(demo.states[0], first)
    assert demo.metadata["task"] == name


def test_disturbed_record_replays_exactly() -> None:
    env = DisturbanceInjection(make_task("wall_wide"), 0.01, np.random.default_rng(5))
    demo, summary = run_episode(env, make_expert(env, np.random.default_rng(0)), seed=1)
    assert not np.array_equal(demo.actions, demo.executed_actions)
    replay = make_task("wall_wide")
    obs, _ = replay.reset(seed=1)
    for t, a in enumerate(demo.executed_actions):
        assert np.array_equal(obs, demo.states[t])
        obs, *_ = replay.step(a)
    assert np.array_equal(obs, demo.next_states[-1])


def test_failure_and_policy_actor() -> None:
    env = make_task("wall_wide")
    pol = GoalSeeker(env.layout.goal)
    demo, summary = run_episode(env, pol, seed=0)
    assert summary["termination"] == "collision" and not summary["success"] and demo.success.tolist() == [False]
    assert len(pol.resets) == 1 and isinstance(pol.resets[0], np.random.Generator)
    assert summary["return"] == -1.0


def test_max_steps_cuts_the_episode() -> None:
    env = make_task("aperture")
    demo, summary = run_episode(env, make_expert(env, np.random.default_rng(0)), seed=0, max_steps=7)
    assert demo.num_transitions == 7 and summary["cut"] and summary["termination"] is None
    with pytest.raises(ValueError, match="max_steps"):
        run_episode(env, None, seed=0, max_steps=0)


def test_none_actor_needs_an_intervention_env() -> None:
    with pytest.raises(ValueError, match="Intervention"):
        run_episode(make_task("aperture"), None, seed=0)
    with pytest.raises(TypeError, match="actor"):
        run_episode(make_task("aperture"), object(), seed=0)
    from bdi_ppl.envs.wrappers import Intervention

    env = make_task("aperture")
    ex = make_expert(env, np.random.default_rng(0))
    meta = Intervention(env, GoalSeeker(env.layout.goal), ex, lambda s: True, np.random.default_rng(0))
    with pytest.raises(ValueError, match="Intervention"):
        run_episode(meta, ex, seed=0)  # would reset the expert twice


def test_collect_concatenates_and_is_seeded() -> None:
    env = make_task("wall_wide")
    a = collect(env, make_expert(env, np.random.default_rng(0)), 3, np.random.default_rng(7), noise="test")
    b = collect(env, make_expert(env, np.random.default_rng(0)), 3, np.random.default_rng(7), noise="test")
    assert a == b
    assert a.num_episodes == 3 and sorted(set(a.episode.tolist())) == [0, 1, 2]
    eps = a.metadata["episodes"]
    assert [e["length"] for e in eps] == np.bincount(a.episode).tolist()
    assert all(e["termination"] == "success" for e in eps) and a.success.all()
    with pytest.raises(ValueError, match="num_episodes"):
        collect(env, make_expert(env, np.random.default_rng(0)), 0, np.random.default_rng(0))
