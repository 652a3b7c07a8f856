"""Bookkeeping of DisturbanceInjection (section 2.3) and Intervention (eq. 2.5)."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.envs import make_task
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.rollout import run_episode
from bdi_ppl.envs.wrappers import DisturbanceInjection, Intervention


class ConstantPolicy:
    """Auto mode: always the same action; counts resets."""

    def __init__(self, action: tuple[float, float]) -> None:
        self.action, self.resets, self.rngs = np.asarray(action, float), 0, []

    def reset(self, rng: np.random.Generator | None = None) -> None:
        self.resets += 1
        self.rngs.append(rng)

    def act(self, state: np.ndarray) -> np.ndarray:
        return self.action.copy()

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(states)
        return np.tile(self.action, (n, 1)), np.zeros((n, 2))


class ScriptedGate:
    """Expert mode exactly at the listed step indices."""

    def __init__(self, expert_steps: set[int]) -> None:
        self.expert_steps, self.t, self.resets = expert_steps, 0, 0

    def reset(self) -> None:
        self.t, self.resets = 0, self.resets + 1

    def __call__(self, state: np.ndarray) -> bool:
        out = self.t in self.expert_steps
        self.t += 1
        return out


class CountingExpert:
    """Wraps a real expert and counts calls."""

    def __init__(self, inner) -> None:
        self.inner, self.resets, self.acts = inner, 0, 0

    def reset(self, state: np.ndarray) -> None:
        self.resets += 1
        self.inner.reset(state)

    def act(self, state: np.ndarray) -> np.ndarray:
        self.acts += 1
        return self.inner.act(state)

    def would_intervene(self, state: np.ndarray) -> bool:
        return self.inner.would_intervene(state)


# ---------------------------------------------------------------------- DisturbanceInjection
def _rollout(env, expert, n=60):
    obs, _ = env.reset(seed=0)
    expert.reset(obs)
    out = []
    for _ in range(n):
        a = expert.act(obs)
        obs, _, term, trunc, info = env.step(a)
        out.append((a, info))
        if term or trunc:
            break
    return out


def test_labels_are_intended_and_noise_is_exact() -> None:
    env = DisturbanceInjection(make_task("aperture"), 0.01, np.random.default_rng(0))
    steps = _rollout(env, make_expert("aperture", np.random.default_rng(1)))
    for a, info in steps:
        assert np.array_equal(info["label"], a)
        assert np.array_equal(info["executed_action"] - info["label"], info["disturbance"])
        assert np.array_equal(info["disturbance_variance"], [0.01, 0.01])
    assert np.any(np.abs(np.array([i["disturbance"] for _, i in steps])) > 0)


def test_zero_variance_executes_the_label() -> None:
    env = DisturbanceInjection(make_task("wall_wide"), 0.0, np.random.default_rng(0))
    for a, info in _rollout(env, make_expert("wall_wide", np.random.default_rng(1))):
        assert np.array_equal(info["executed_action"], a)
        assert np.all(info["disturbance"] == 0.0)


def test_executed_action_is_what_the_env_applied() -> None:
    base = make_task("wall_wide")
    env = DisturbanceInjection(base, np.array([0.02, 0.005]), np.random.default_rng(3))
    steps = _rollout(env, make_expert("wall_wide", np.random.default_rng(1)), n=30)
    replay = make_task("wall_wide")
    replay.reset(seed=0)
    for _, info in steps:
        obs, *_ = replay.step(info["executed_action"])
    assert np.array_equal(obs, base.position)


def test_state_dependent_variance_and_its_statistics() -> None:
    # no disturbance left of x = 12 (the first room), variance 0.04 elsewhere
    def vfn(s: np.ndarray) -> np.ndarray:
        return np.array([0.0, 0.0]) if s[0] < 12.0 else np.array([0.04, 0.01])

    env = DisturbanceInjection(make_task("aperture", max_steps=10_000), vfn, np.random.default_rng(0))
    env.reset(seed=0, options={"noise": "none", "start": (18.0, 22.0)})
    eps = []
    for _ in range(3000):  # stand still in the open top-right room, collecting ε
        env.reset_to({"position": np.array([18.0, 22.0]), "velocity": np.zeros(2), "step": 0})
        _, _, _, _, info = env.step(np.zeros(2))
        eps.append(info["disturbance"])
    eps = np.array(eps)
    assert eps.std(axis=0) == pytest.approx([0.2, 0.1], rel=0.06)  # 3000 draws: sd of sd ≈ 1.3 %
    assert np.abs(eps.mean(axis=0)).max() < 0.02
    env.reset(seed=0, options={"noise": "none"})
    _, _, _, _, info = env.step(np.array([0.5, 0.0]))
    assert np.all(info["disturbance"] == 0.0)  # the start (5, 19.5) is in the quiet region


def test_disturbance_model_object_is_accepted() -> None:
    class Model:
        def variance(self, states: np.ndarray) -> np.ndarray:
            return np.full((len(states), 2), 0.25)

    env = DisturbanceInjection(make_task("aperture"), Model(), np.random.default_rng(0))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2))
    assert np.array_equal(info["disturbance_variance"], [0.25, 0.25])


def test_bad_variances_raise() -> None:
    with pytest.raises(ValueError, match="variance"):
        DisturbanceInjection(make_task("aperture"), -1.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="variance"):
        DisturbanceInjection(make_task("aperture"), np.ones(3), np.random.default_rng(0))
    env = DisturbanceInjection(make_task("aperture"), lambda s: np.nan, np.random.default_rng(0))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="variance"):
        env.step(np.zeros(2))
    with pytest.raises(TypeError, match="rng"):
        DisturbanceInjection(make_task("aperture"), 0.0, 0)


# ---------------------------------------------------------------------- Intervention
def _meta(expert_steps: set[int]):
    env = make_task("wall_wide")
    policy = ConstantPolicy((0.0, -0.05))
    expert = CountingExpert(make_expert(env, np.random.default_rng(0)))
    gate = ScriptedGate(expert_steps)
    return Intervention(env, policy, expert, gate, np.random.default_rng(1)), policy, expert, gate


def test_mode_flags_labels_and_switch_counts() -> None:
    expert_steps = {0, 1, 2, 6, 7, 12}
    meta, policy, expert, gate = _meta(expert_steps)
    obs, _ = meta.reset(seed=0)
    counts = []
    for t in range(15):
        s = obs.copy()
        obs, _, term, trunc, info = meta.step(np.array([9.0, 9.0]))  # ignored
        assert info["expert_mode"] == (t in expert_steps)
        if info["expert_mode"]:
            assert np.array_equal(info["executed_action"], info["label"])
        else:
            assert np.array_equal(info["executed_action"], policy.action)
        assert info["label"].shape == (2,) and not np.array_equal(info["label"], policy.action)
        counts.append(info["interventions"])
        assert not (term or trunc), s
    # switches auto→expert at t = 0 (episode starts in auto mode), 6 and 12
    assert counts == [1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2, 3, 3, 3]
    assert expert.acts == 15  # the label is computed at every state


def test_reset_resets_gate_expert_and_policy() -> None:
    meta, policy, expert, gate = _meta({3})
    for k in range(1, 3):
        meta.reset(seed=k)
        assert (gate.resets, expert.resets, policy.resets) == (k, k, k)
        assert isinstance(policy.rngs[-1], np.random.Generator)
        for _ in range(5):
            _, _, _, _, info = meta.step()
        assert info["interventions"] == 1


def test_run_episode_through_intervention() -> None:
    meta, policy, expert, gate = _meta(set(range(0, 400, 2)))  # alternate modes
    demo, summary = run_episode(meta, None, seed=0, max_steps=40)
    assert demo.num_transitions == 40 and summary["cut"] and summary["termination"] is None
    assert demo.expert_mode.tolist() == [t % 2 == 0 for t in range(40)]
    assert summary["interventions"] == 20
    auto = ~demo.expert_mode
    assert np.all(demo.executed_actions[auto] == policy.action)
    assert np.array_equal(demo.executed_actions[demo.expert_mode], demo.actions[demo.expert_mode])
    assert demo.expert_only().num_transitions == 20


def test_intervention_rejects_bad_parts() -> None:
    env = make_task("aperture")
    with pytest.raises(TypeError, match="robot_policy"):
        Intervention(env, object(), make_expert(env, np.random.default_rng(0)), lambda s: True,
                     np.random.default_rng(0))
    with pytest.raises(TypeError, match="gate"):
        Intervention(env, ConstantPolicy((0, 0)), make_expert(env, np.random.default_rng(0)), 3,
                     np.random.default_rng(0))
