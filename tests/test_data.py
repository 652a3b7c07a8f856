"""Demonstrations: round trip, aggregation, selection and every validation error."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.data import Demonstrations, position_speed


def make(n: int = 5, q: int = 2, d: int = 2, episodes: int = 1, seed: int = 0) -> Demonstrations:
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, q))
    a = rng.normal(size=(n, d))
    return Demonstrations.from_arrays(
        s, a, next_states=s + 0.1, executed_actions=a + 0.01,
        episode=np.arange(n) % episodes, success=np.arange(episodes) % 2 == 0,
        expert_mode=np.arange(n) % 3 != 0, metadata={"task": "unit", "k": [1, 2]},
    )


def test_default_speed_is_squared_position_step():
    s = np.array([[0.0, 0.0, 5.0], [1.0, 1.0, 5.0]])
    s1 = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 9.0]])
    np.testing.assert_allclose(position_speed(s, s1), [25.0, 0.0])
    np.testing.assert_allclose(position_speed(s, s1, pos_dims=(2,)), [25.0, 16.0])
    d = Demonstrations.from_arrays(s, np.zeros((2, 1)), next_states=s1)
    np.testing.assert_allclose(d.speeds, [25.0, 0.0])


def test_save_load_round_trip_is_exact(tmp_path):
    d = make(n=7, episodes=3)
    path = d.save(tmp_path / "sub" / "demos")
    assert path.suffix == ".npz"
    back = Demonstrations.load(path)
    assert back == d
    for name in Demonstrations._ARRAYS:
        assert getattr(back, name).dtype == getattr(d, name).dtype
    assert back.metadata == {"task": "unit", "k": [1, 2]}


def test_frozen_and_read_only():
    d = make()
    with pytest.raises(AttributeError):
        d.states = np.zeros((5, 2))  # type: ignore[misc]
    with pytest.raises(ValueError):
        d.states[0, 0] = 1.0


def test_concat_offsets_episode_ids_and_keeps_success():
    a, b = make(n=4, episodes=2, seed=1), make(n=3, episodes=1, seed=2)
    c = a.concat(b)
    assert c.num_transitions == 7 and c.num_episodes == 3
    np.testing.assert_array_equal(c.episode, np.r_[a.episode, b.episode + 2])
    np.testing.assert_array_equal(c.success, np.r_[a.success, b.success])
    np.testing.assert_array_equal(c.states[4:], b.states)


def test_select_and_expert_only():
    d = make(n=6, episodes=2)
    e = d.expert_only()
    assert e.expert_mode.all() and e.num_transitions == int(d.expert_mode.sum())
    np.testing.assert_array_equal(e.success, d.success)
    with pytest.raises(ValueError, match="mask"):
        d.select(np.zeros(6, bool))
    with pytest.raises(ValueError, match="mask"):
        d.select(np.ones(5, bool))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"states": np.zeros((0, 2))}, "states is empty"),
        ({"actions": np.zeros((4, 2))}, "actions has 4 rows"),
        ({"next_states": np.zeros((5, 3))}, "next_states has 3 columns"),
        ({"executed_actions": np.zeros((5, 1))}, "executed_actions has 1 columns"),
        ({"states": np.zeros(5)}, "states must be a 2-D array"),
        ({"speeds": np.full(5, np.nan)}, "speeds contains NaN"),
        ({"actions": np.array([[0, 0]] * 4 + [[np.inf, 0]])}, r"actions contains NaN or inf \(first at row 4\)"),
        ({"speeds": -np.ones(5)}, "speeds must be non-negative"),
        ({"episode": np.array([0, 0, 0, 0, 3])}, "episode ids must lie in"),
        ({"episode": np.array([0.5] * 5)}, "episode must hold integer"),
        ({"expert_mode": np.full(5, 2)}, "expert_mode must be boolean"),
        ({"success": np.array([[True]])}, "success must be 1-D"),
        ({"metadata": []}, "metadata must be a dict"),
    ],
)
def test_validation_names_the_field(change, message):
    d = make()
    fields = {k: getattr(d, k) for k in Demonstrations._ARRAYS}
    fields["metadata"] = {}
    fields.update(change)
    with pytest.raises((ValueError, TypeError), match=message):
        Demonstrations(**fields)


def test_load_rejects_other_files(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a Demonstrations file"):
        Demonstrations.load(tmp_path / "x.npz")
    with pytest.raises(FileNotFoundError):
        Demonstrations.load(tmp_path / "missing.npz")


def test_concatenate_rejects_mismatch():
    with pytest.raises(ValueError, match="records is empty"):
        Demonstrations.concatenate([])
    with pytest.raises(ValueError, match="state/action dims"):
        make(q=2).concat(make(q=3))
    with pytest.raises(TypeError, match=r"records\[1\]"):
        Demonstrations.concatenate([make(), "x"])  # type: ignore[list-item]
