"""``ur5e_shaft_reach_ch3_v2`` (the chapter-3 shaft reach through a gap between two posts): the env contract, the
registered id, the two posts as real MuJoCo obstacles either side of the target's row, the gap's clearance against
the geometry and MuJoCo's contacts, the ``near`` hook, and the gap-scene expert (it never touches a post, it goes
through the gap and reaches the target)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.model import set_arm_pose
from bdi_ppl.envs.arm.shaft_reach import ShaftReachEnv, near_clearance, tcp_from_state
from bdi_ppl.envs.arm.shaft_reach_expert import GapShaftReachExpert
from bdi_ppl.envs.arm.shaft_scene import (
    APPROACH_Z,
    GAP_CLEARANCE,
    GRASP_POINTS,
    POST_HALF,
    POST_HEIGHT,
    POST_SETBACK,
    SHAFT_X,
    SHAFT_Y,
    gap_posts,
    post_start,
    scene_clearance,
    scene_obstacles,
)
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.subjects import SUBJECTS
from bdi_ppl.envs.testing import EnvContract
from tests.envs.arm.shaft_helpers import FINGERS_HALF_Y, ch3_state

NAME = "ur5e_shaft_reach_ch3_v2"
class TestShaftReachGapContract(EnvContract):
    """The gap-scene variant passes the package's env contract."""

    def make_env(self, **overrides: Any) -> ShaftReachEnv:
        return make_task(NAME, **overrides)


def test_registered_variant() -> None:
    spec = get_task(NAME)
    assert spec.env_id == "bdi_ppl/ur5e_shaft_reach_ch3-v2" and spec.pos_dims == (6, 7, 8)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert env.observation_space.contains(obs) and info["termination"] is None
    assert (inner.task_name, inner.variant, inner.scene, inner.max_steps) == (NAME, "ch3_gap", "gap", 150)
    assert obs.shape == (12,) and env.action_space.shape == (3,)
    np.testing.assert_allclose(obs[9:], GRASP_POINTS[0])
    starts = np.array([tcp_from_state("ch3_gap", inner.reset(seed=s)[0]) for s in range(8)])
    assert np.all(np.abs(starts - post_start(0)) <= 0.05 + 1e-5)  # ±5 cm (IK tolerance)


@pytest.mark.parametrize("target", [0, 1])
def test_two_posts_either_side_of_the_target_row(target: int) -> None:
    env = ShaftReachEnv(variant="ch3_gap", target=target)
    names = {env.model.geom(i).name for i in range(env.model.ngeom)}
    assert {"obstacle_post_lo", "obstacle_post_hi", "shaft0", "shaft1"} <= names
    assert not names & {"obstacle_post", "obstacle_back", "obstacle_front", "obstacle_centre"}
    (lo0, hi0), (lo1, hi1) = gap_posts(target)
    for name, (lo, hi) in (("obstacle_post_lo", (lo0, hi0)), ("obstacle_post_hi", (lo1, hi1))):
        g = env.model.geom(name)
        np.testing.assert_allclose(g.size, [POST_HALF, POST_HALF, POST_HEIGHT / 2])
        np.testing.assert_allclose(env.data.geom_xpos[g.id], (lo + hi) / 2)
        assert abs((lo[0] + hi[0]) / 2 - (SHAFT_X + POST_SETBACK)) < 1e-12  # where the post scene has its post
    # the gap is centred on the target's row; its width is the fingers' box plus the clearance on each side
    assert abs((hi0[1] + lo1[1]) / 2 - SHAFT_Y[target]) < 1e-12
    assert abs((lo1[1] - hi0[1]) - 2 * (FINGERS_HALF_Y + GAP_CLEARANCE)) < 1e-12
    assert [n for n, *_ in scene_obstacles("gap", target)] == ["post_lo", "post_hi"]


def test_gap_clearance_agrees_with_the_geometry_and_the_contacts() -> None:
    x_post = SHAFT_X + POST_SETBACK
    on_row = np.array([x_post, SHAFT_Y[0], APPROACH_Z])
    np.testing.assert_allclose(scene_clearance("gap", on_row, 0), GAP_CLEARANCE, atol=1e-12)
    off = on_row + np.array([0.0, 0.01, 0.0])
    np.testing.assert_allclose(scene_clearance("gap", off, 0), GAP_CLEARANCE - 0.01, atol=1e-12)
    env = make_task(NAME)
    env.reset(seed=0, options={"noise": "none"})
    assert env.clearance() == pytest.approx(float(scene_clearance("gap", env.tcp_position(), 0)))
    # MuJoCo's geoms: on the row no contact; moved 2.5 cm towards the +y post (past its clearance), a contact
    set_arm_pose(env.model, env.data, env.arm_ik(on_row))
    assert env.current_collision() is None
    set_arm_pose(env.model, env.data, env.arm_ik(on_row + np.array([0.0, GAP_CLEARANCE + 0.0075, 0.0])))
    hit = env.current_collision()
    assert hit is not None and hit[1] == "obstacle_post_hi"
    # the near hook: in the gap (within 3 cm of a post) but not at the start
    assert near_clearance(NAME, np.array([ch3_state(on_row), ch3_state(post_start(0))])).tolist() == [True, False]


@pytest.mark.parametrize("subject", list(SUBJECTS))
def test_expert_goes_through_the_gap_without_touching_a_post(subject: str) -> None:
    """Three seeded episodes per subject: no collision in any, each passes the posts inside the gap, and most reach
    the target. Over 100 episodes the subjects succeed 90-100 % (the rest time out; docs/tasks/)."""
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(0), subject=subject)
    assert type(ex) is GapShaftReachExpert
    demos = collect(env, ex, 3, np.random.default_rng(1))
    terms = [e["termination"] for e in demos.metadata["episodes"]]
    assert "collision" not in terms and terms.count("success") >= 2
    x_post = SHAFT_X + POST_SETBACK
    for e in range(3):
        tcp = tcp_from_state("ch3_gap", demos.states[demos.episode == e])
        at_posts = np.abs(tcp[:, 0] - x_post) < POST_HALF
        assert at_posts.any() and np.all(np.abs(tcp[at_posts, 1] - SHAFT_Y[0]) < GAP_CLEARANCE)


def test_gap_expert_refuses_another_scene() -> None:
    with pytest.raises(TypeError, match="'gap' scene"):
        GapShaftReachExpert(make_task("ur5e_shaft_reach_ch3_v1"), np.random.default_rng(0))
