"""``ur5e_shaft_reach_ch3_v1`` (the chapter-3 shaft reach on the post scene): the env contract, the registered id,
the post as a real MuJoCo obstacle, ``scene_clearance`` against the geometry, the ``near`` hook reading the target
from the state, the post-scene expert (every subject succeeds, the side it passes on, its oracle) and the errors."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.model import set_arm_pose
from bdi_ppl.envs.arm.shaft_reach import ShaftReachEnv, near_clearance, target_from_state, tcp_from_state
from bdi_ppl.envs.arm.shaft_reach_expert import (
    PostShaftReachExpert,
    PostShaftReachExpertConfig,
    ShaftReachExpert,
)
from bdi_ppl.envs.arm.shaft_scene import (
    APPROACH_Z,
    GRASP_POINTS,
    POST_HALF,
    POST_HEIGHT,
    SHAFT_Y,
    gripper_clearance,
    post_box,
    post_start,
    scene_clearance,
)
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.subjects import SUBJECTS
from bdi_ppl.envs.testing import EnvContract, mean_of_routes, oracle_along_demonstration, replay_actions
from tests.envs.arm.shaft_helpers import FINGERS_HALF_Y, ch3_state

NAME = "ur5e_shaft_reach_ch3_v1"
def _post_centre(target: int = 0) -> np.ndarray:
    lo, hi = post_box(target)
    return (lo + hi) / 2


class TestShaftReachPostContract(EnvContract):
    """The post-scene variant passes the package's env contract."""

    def make_env(self, **overrides: Any) -> ShaftReachEnv:
        return make_task(NAME, **overrides)


def test_registered_variant() -> None:
    spec = get_task(NAME)
    assert spec.env_id == "bdi_ppl/ur5e_shaft_reach_ch3-v1" and spec.pos_dims == (6, 7, 8)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert env.observation_space.contains(obs) and info["termination"] is None
    assert (inner.task_name, inner.variant, inner.scene, inner.max_steps) == (NAME, "ch3_post", "post", 150)
    assert obs.shape == (12,) and env.action_space.shape == (3,)
    np.testing.assert_allclose(obs[6:9], inner.tcp_position())
    np.testing.assert_allclose(obs[9:], GRASP_POINTS[0])
    starts = np.array([tcp_from_state("ch3_post", inner.reset(seed=s)[0]) for s in range(12)])
    assert np.all(np.abs(starts - post_start(0)) <= 0.05 + 1e-5)  # ±5 cm (IK tolerance)
    # the start is 12 cm in front of (+x) the post, in line with it
    np.testing.assert_allclose(post_start(0)[:2] - _post_centre(0)[:2], [0.12, 0.0], atol=1e-12)


@pytest.mark.parametrize("target", [0, 1])
def test_post_scene_has_the_post_and_no_blocks(target: int) -> None:
    env = ShaftReachEnv(variant="ch3_post", target=target)
    names = {env.model.geom(i).name for i in range(env.model.ngeom)}
    assert {"obstacle_post", "shaft0", "shaft1"} <= names
    assert not names & {"obstacle_back", "obstacle_front", "obstacle_centre"}  # the shafts stand free
    g = env.model.geom("obstacle_post")
    np.testing.assert_allclose(g.size, [POST_HALF, POST_HALF, POST_HEIGHT / 2])
    np.testing.assert_allclose(env.data.geom_xpos[g.id], _post_centre(target))
    assert abs(_post_centre(target)[1] - SHAFT_Y[target]) < 1e-12  # on the target shaft's row
    assert abs(env.model.geom("obstacle_post").size[0] * 2 - 0.024) < 1e-12 and POST_HEIGHT == 0.225


def test_mean_of_the_two_lanes_hits_the_post() -> None:
    """The post is in the way of the average: the time-step mean of the (noise-free) demonstrations from 2 mm left
    and 2 mm right of the post's line runs into the post, and the episode ends as a failure."""
    env = make_task(NAME)
    runs = []
    for dy in (0.002, -0.002):  # one start on each side of the post's line: one lane each
        env.start_tcp = post_start(0) + np.array([0.0, dy, 0.0])
        actions, (info,) = mean_of_routes(env, [PostShaftReachExpert(env, np.random.default_rng(0), noise_scale=0.0)])
        assert info["termination"] == "success"
        runs.append(actions)
    n = min(len(r) for r in runs)
    env.start_tcp = post_start(0)
    reward, term, info = replay_actions(env, 0.5 * (runs[0][:n] + runs[1][:n]))
    assert term and info["termination"] == "collision" and reward == -1.0 and not info["is_success"]
    assert info["contact"][1] == "obstacle_post"
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(3))


def test_scene_clearance_agrees_with_the_geometry() -> None:
    c = _post_centre(0)
    lane = np.array([c[0], c[1] + POST_HALF + FINGERS_HALF_Y + 0.02, APPROACH_Z])  # the expert's lane at the post
    above = np.array([c[0], c[1], POST_HEIGHT + 0.025 + 0.03])  # the fingers' bottom 3 cm above the post's top
    low = np.array([-0.2, 0.3, 0.025 + 0.01])  # far from the post, the fingers' bottom 1 cm above the table
    got = scene_clearance("post", np.array([lane, above, low]), 0)
    np.testing.assert_allclose(got, [0.02, 0.03, 0.01], atol=1e-12)
    # per-state targets: the fingers' box in post 0's lane is 12.6 cm along y from post 1 (28 cm between the posts)
    to_post_1 = SHAFT_Y[1] - lane[1] - POST_HALF - FINGERS_HALF_Y
    assert abs(to_post_1 - 0.126) < 1e-12
    np.testing.assert_allclose(scene_clearance("post", np.array([lane, lane]), np.array([0, 1])), [0.02, to_post_1],
                               atol=1e-12)
    # the pocket scene's is gripper_clearance; the env's clearance is its scene's
    np.testing.assert_array_equal(scene_clearance("pockets", np.array([lane, low])), gripper_clearance([lane, low]))
    env = make_task(NAME)
    env.reset(seed=0, options={"noise": "none"})
    assert env.clearance() == pytest.approx(float(scene_clearance("post", env.tcp_position(), 0)))
    # the box model against MuJoCo's geoms: in the lane no contact; 2.5 cm closer to the post, a contact with it
    set_arm_pose(env.model, env.data, env.arm_ik(lane))
    assert env.current_collision() is None
    set_arm_pose(env.model, env.data, env.arm_ik(lane - np.array([0.0, 0.025, 0.0])))
    hit = env.current_collision()
    assert hit is not None and hit[1] == "obstacle_post"


def test_near_hook_reads_the_target_from_the_state() -> None:
    c = _post_centre(1)
    by_post_1 = np.array([c[0], c[1] + POST_HALF + FINGERS_HALF_Y + 0.02, APPROACH_Z])
    states = np.array([ch3_state(by_post_1, 1), ch3_state(by_post_1, 0), ch3_state(post_start(1), 1)])
    np.testing.assert_array_equal(target_from_state("ch3_post", states), [1, 0, 1])
    assert near_clearance(NAME, states).tolist() == [True, False, False]


@pytest.mark.parametrize("subject", list(SUBJECTS))
def test_expert_succeeds_for_every_subject(subject: str) -> None:
    """Three seeded episodes per subject (measured over 100: every subject 100/100, docs/tasks/)."""
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(0), subject=subject)
    assert type(ex) is PostShaftReachExpert
    demos = collect(env, ex, 3, np.random.default_rng(1))
    assert demos.success.all()
    assert max(e["length"] for e in demos.metadata["episodes"]) < env.max_steps
    ends = tcp_from_state("ch3_post", np.array([demos.next_states[demos.episode == e][-1] for e in range(3)]))
    assert np.all(np.linalg.norm(ends - GRASP_POINTS[0], axis=1) < 0.01)  # the target's grasp point


def test_expert_passes_on_the_side_the_tcp_is_on() -> None:
    env = make_task(NAME)
    ex = PostShaftReachExpert(env, np.random.default_rng(0), noise_scale=0.0)
    start = post_start(0)
    left, right = (ch3_state(start + np.array([0.0, dy, 0.0])) for dy in (1e-4, -1e-4))
    u_left, u_right = ex.nominal_action(left), ex.nominal_action(right)
    assert u_left[1] > 0.05 and u_right[1] < -0.05  # the command jumps where the two lanes meet (0.07 m/s each way)
    sides = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        ex.reset(obs)
        y0, ys, term = obs[7] - SHAFT_Y[0], [], False
        while not term:
            obs, _, term, trunc, info = env.step(ex.act(obs))
            assert not trunc
            if abs(obs[6] - _post_centre(0)[0]) < POST_HALF:  # beside the post
                ys.append(obs[7] - SHAFT_Y[0])
        assert info["termination"] == "success" and ys
        assert np.all(np.sign(ys) == np.sign(y0)) and np.min(np.abs(ys)) > POST_HALF + FINGERS_HALF_Y + 0.015
        sides.append(np.sign(y0))
    assert set(sides) == {-1.0, 1.0}


def test_oracle_quiet_on_the_path_and_alarmed_near_the_post() -> None:
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    c = _post_centre(0)
    ex.reset(ch3_state(post_start(0)))
    assert ex.would_intervene(ch3_state(np.array([c[0] + 0.035, c[1], APPROACH_Z])))  # the fingers 3 mm from the post
    ex.reset(ch3_state(post_start(0)))
    assert ex.would_intervene(ch3_state(post_start(0) + np.array([-0.05, 0.0, -0.1])))  # 10 cm below its lane's start


def test_registry_picks_the_expert_by_scene() -> None:
    assert type(make_expert(make_task("ur5e_shaft_reach_ch3"), np.random.default_rng(0))) is ShaftReachExpert
    ex = make_expert(make_task(NAME, target=1), np.random.default_rng(0))
    assert isinstance(ex, PostShaftReachExpert) and ex.route == 1
    assert isinstance(ex.config, PostShaftReachExpertConfig)
    assert (ex.config.slow_clearance, ex.config.fast_clearance, ex.config.lane_gap) == (0.015, 0.04, 0.02)


def test_bad_options_name_the_argument() -> None:
    with pytest.raises(ValueError, match="target"):
        ShaftReachEnv(variant="ch3_post", target=2)
    with pytest.raises(ValueError, match="start_noise"):
        ShaftReachEnv(variant="ch3_post", start_noise=0.1)
    with pytest.raises(ValueError, match="variant"):
        ShaftReachEnv(variant="ch3_posts")
    with pytest.raises(TypeError, match="env must be a ShaftReachEnv on the 'post' scene"):
        PostShaftReachExpert(make_task("ur5e_shaft_reach_ch3"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="route"):
        PostShaftReachExpert(make_task(NAME), np.random.default_rng(0), route=1)
    with pytest.raises(ValueError, match="lane_gap"):
        PostShaftReachExpertConfig(lane_gap=0.0)
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task(NAME), np.random.default_rng(0), lane_gapp=0.01)
    with pytest.raises(ValueError, match="scene"):
        scene_clearance("posts", np.zeros(3))
    with pytest.raises(ValueError, match="target"):
        scene_clearance("post", np.zeros(3), 2)
    with pytest.raises(ValueError, match="tcp"):
        scene_clearance("post", np.zeros(2))
    with pytest.raises(ValueError, match="target"):
        post_box(True)
    with pytest.raises(ValueError, match="variant"):
        target_from_state("ch4", np.zeros(6))
    with pytest.raises(ValueError, match="states"):
        target_from_state("ch3_post", np.zeros(12))
    with pytest.raises(ValueError, match="name"):
        near_clearance("ur5e_table_sweep", np.zeros((1, 12)))
