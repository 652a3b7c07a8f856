"""The task registry: every row builds its env and expert by name, reports its position dims, and the rollout's
recorded speed uses them (the metaworld hand's z too)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.config import resolve_config
from bdi_ppl.envs import TASK_NAMES, TASKS, get_task, make_task, task_id
from bdi_ppl.envs.experts import WaypointExpert, make_expert
from bdi_ppl.envs.registry import TaskSpec, near_clearance, position_dims, register_task, task_name_of
from bdi_ppl.envs.rollout import run_episode
from bdi_ppl.envs.wrappers import DisturbanceInjection


def test_rows() -> None:
    assert set(TASK_NAMES) <= set(TASKS) and "peg_insert_side" in TASKS
    for name, spec in TASKS.items():
        assert spec.env_id in gym.registry and task_id(name) == spec.env_id
        assert spec.layout == (name in TASK_NAMES)
    assert get_task("aperture_v1").env_id == "bdi_ppl/aperture-v1"
    with pytest.raises(ValueError, match="name"):
        get_task("nope")
    with pytest.raises(ValueError, match="entry point"):
        TaskSpec(name="x", env="no_colon", expert="a:b", pos_dims=(0,))
    with pytest.raises(ValueError, match="pos_dims"):
        TaskSpec(name="x", env="a:b", expert="a:b", pos_dims=())
    with pytest.raises(ValueError, match="already registered"):
        register_task(TaskSpec(name="aperture", env="a:b", expert="a:b", pos_dims=(0, 1)))


@pytest.mark.parametrize("name", TASK_NAMES)
def test_2d_rows_unchanged(name: str) -> None:
    env = make_task(name, max_steps=50)
    assert env.layout.max_steps == 50 and task_name_of(DisturbanceInjection(env, 0.0, np.random.default_rng(0))) == name
    assert isinstance(make_expert(env, np.random.default_rng(0)), WaypointExpert)
    assert isinstance(make_expert(name, np.random.default_rng(0)), WaypointExpert)
    assert position_dims(env) == (0, 1)
    demo, _ = run_episode(env, make_expert(env, np.random.default_rng(0)), seed=0)
    d = demo.next_states[:, :2] - demo.states[:, :2]
    np.testing.assert_array_equal(demo.speeds, np.sum(d * d, axis=1))


def test_metaworld_speed_uses_the_hands_xyz() -> None:
    env = make_task("peg_insert_side", max_steps=30)
    assert task_name_of(env) == "peg_insert_side" and position_dims(env) == (0, 1, 2)
    expert = make_expert(env, np.random.default_rng(0), noise_scale=0.0)
    assert type(expert).__name__ == "InsertionExpert" and expert.config.noise_scale == 0.0
    demo, summary = run_episode(env, expert, seed=0)
    d = demo.next_states[:, :3] - demo.states[:, :3]
    np.testing.assert_allclose(demo.speeds, np.sum(d * d, axis=1), rtol=1e-12)
    assert np.any(np.abs(d[:, 2]) > 1e-4)  # the hand moves in z, and that is in f_v now
    assert demo.metadata["task"] == "peg_insert_side"
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(env, np.random.default_rng(0), noise=0.1)
    env.close()


def test_near_hooks() -> None:
    s = np.array([[7.5, 10.0], [15.0, 17.0]])
    assert near_clearance("wall_wide", s).tolist() == [True, False]
    assert near_clearance("peg_insert_side", np.zeros((2, 10))).shape == (2,)


def test_config_names_a_registered_task() -> None:
    with pytest.raises(ValueError, match="task"):
        resolve_config({"name": "t", "loop": "disturbance", "task": "ur5e_nope", "seeds": [0], "methods": ["BC"]})
    cfg = resolve_config({"name": "t", "loop": "disturbance", "task": "ur5e_shaft_reach", "seeds": [0],
                          "methods": ["BC"]})
    assert cfg["task"] == "ur5e_shaft_reach"


@pytest.mark.parametrize("name", ["ur5e_shaft_reach", "ur5e_shaft_insertion"])
def test_route_hook_names_the_target_the_expert_went_to(name):
    """The chapter-4 two-target tasks' route hook: an expert episode on route j ends at target j; the start (far
    from both) is 'neither'."""

    spec = get_task(name)
    hook = spec.route_fn()
    assert hook is not None and spec.route == "bdi_ppl.envs.metrics:nearer_of_two_targets"
    env = make_task(name)
    for j in (0, 1):
        demo, _ = run_episode(env, make_expert(env, np.random.default_rng(0), route=j), seed=j)
        assert demo.success.all()
        assert hook(name, np.vstack([demo.states, demo.next_states[-1:]])) == f"target {j}"
        assert hook(name, demo.states[:1]) == "neither"
    with pytest.raises(ValueError, match="states"):
        hook(name, np.zeros((3, 12)))


def test_route_hook_is_optional_and_checked():
    assert get_task("ur5e_shaft_reach_ch3").route_fn() is None and get_task("aperture").route is None
    with pytest.raises(ValueError, match="route must be a 'module:attr'"):
        TaskSpec(name="x", env="a:b", expert="a:b", pos_dims=(0,), route="nocolon")
