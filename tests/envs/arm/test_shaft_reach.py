"""``ur5e_shaft_reach`` (both variants): the env contract, the registered ids, the scene's geometry, collisions
as failures, and the risk-sensitive expert (success over 100 seeded episodes, the speed ratio near clearance,
both shafts, the HG-DAgger oracle)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.shaft_reach import ShaftReachEnv, near_clearance, tcp_from_state
from bdi_ppl.envs.arm.shaft_reach_expert import ShaftReachExpert
from bdi_ppl.envs.arm.shaft_scene import CENTRE_Y, GRASP_POINTS, SHAFT_X, START_TCP, gripper_clearance
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.metrics import task_speed_ratio
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.testing import EnvContract, mean_of_routes, oracle_along_demonstration, replay_actions

NAMES = ("ur5e_shaft_reach", "ur5e_shaft_reach_ch3")
VARIANT = {"ur5e_shaft_reach": "ch4", "ur5e_shaft_reach_ch3": "ch3"}


class TestShaftReachContract(EnvContract):
    """The chapter-4 variant passes the package's env contract."""

    def make_env(self, **overrides: Any) -> ShaftReachEnv:
        return make_task("ur5e_shaft_reach", **overrides)


class TestShaftReachCh3Contract(EnvContract):
    """…and so does the chapter-3 variant (12-D state, ±5 cm start noise)."""

    def make_env(self, **overrides: Any) -> ShaftReachEnv:
        return make_task("ur5e_shaft_reach_ch3", **overrides)


@pytest.mark.parametrize("name", NAMES)
def test_registered_variant(name: str) -> None:
    spec = get_task(name)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and info["termination"] is None
    inner = env.unwrapped
    assert inner.task_name == name and env.action_space.shape == (3,)
    ch4 = name == "ur5e_shaft_reach"
    assert obs.shape == ((6,) if ch4 else (12,))
    assert inner.max_steps == (400 if ch4 else 150)
    half = 0.005 if ch4 else 0.05
    np.testing.assert_allclose(tcp_from_state(inner.variant, obs), inner.tcp_position())
    if ch4:  # the relative coordinates to both shafts
        np.testing.assert_allclose(obs, np.r_[inner.tcp_position() - GRASP_POINTS[0],
                                              inner.tcp_position() - GRASP_POINTS[1]])
    else:  # joint angles, tcp, target
        np.testing.assert_allclose(obs[:6], inner.joint_positions())
        np.testing.assert_allclose(obs[9:], GRASP_POINTS[0])
    assert spec.pos_dims == ((0, 1, 2) if ch4 else (6, 7, 8))
    starts = np.array([tcp_from_state(inner.variant, inner.reset(seed=s)[0]) for s in range(12)])
    assert np.all(np.abs(starts - START_TCP) <= half + 1e-5)  # IK tolerance
    assert np.all(np.ptp(starts, axis=0) > 0.8 * half)


def test_bad_options_raise() -> None:
    with pytest.raises(ValueError, match="variant"):
        ShaftReachEnv(variant="ch5")
    with pytest.raises(ValueError, match="target"):
        ShaftReachEnv(variant="ch3", target=2)
    with pytest.raises(ValueError, match="rot_axes"):
        ShaftReachEnv(rot_axes=(2,))
    with pytest.raises(ValueError, match="start_noise"):
        ShaftReachEnv(start_noise=-0.01)
    with pytest.raises(ValueError, match="states"):
        tcp_from_state("ch4", np.zeros(12))
    with pytest.raises(TypeError, match="ShaftReachEnv"):
        ShaftReachExpert(make_task("aperture"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task("ur5e_shaft_reach"), np.random.default_rng(0), fast_sped=0.1)


def test_scene_clearances() -> None:
    """The grasp poses are contact-free and reachable; 16 mm further down or across they are not."""
    env = ShaftReachEnv()
    env.reset(seed=0, options={"noise": "none"})
    from bdi_ppl.envs.arm.model import set_arm_pose

    for g in GRASP_POINTS:
        assert abs(float(gripper_clearance(g)) - 0.015) < 1e-9  # the palm's 15 mm to the walls
        set_arm_pose(env.model, env.data, env.arm_ik(g))
        assert env.current_collision() is None
        for off in ([0.0, 0.0, -0.016], [0.016, 0.0, 0.0], [-0.016, 0.0, 0.0]):
            set_arm_pose(env.model, env.data, env.arm_ik(g + np.array(off)))
            hit = env.current_collision()
            assert hit is not None and hit[1].startswith("obstacle_")
    # the open fingers cannot straddle the centre block: the gripper lowered over it hits it
    set_arm_pose(env.model, env.data, env.arm_ik(np.array([SHAFT_X, CENTRE_Y, 0.14])))
    assert env.current_collision() is not None


def test_mean_of_the_two_routes_collides() -> None:
    """The uni-modal failure of Figure 4.8 (b): the time-step average of the two shafts' (noise-free)
    demonstrations runs into the obstacle between them, and the episode ends as a failure."""
    env = ShaftReachEnv()
    mean, infos = mean_of_routes(env, [ShaftReachExpert(env, np.random.default_rng(0), route=j, noise_scale=0.0)
                                       for j in (0, 1)])
    assert all(info["termination"] == "success" for info in infos)
    assert np.abs(mean[:, 1]).max() < 1e-3  # the routes mirror each other in y (to the arm tracking: < 0.1 mm/s)
    reward, term, info = replay_actions(env, mean)
    assert term and info["termination"] == "collision" and reward == -1.0 and not info["is_success"]
    assert info["contact"][1] == "obstacle_centre"
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(3))


def test_wall_contact_ends_the_episode_in_the_pocket() -> None:
    """Pushed sideways inside the pocket, the fingers hit a wall: a collision, not a success."""
    env = ShaftReachEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = ShaftReachExpert(env, np.random.default_rng(0), route=1, noise_scale=0.0)
    ex.reset(obs)
    while env.tcp_position()[2] > 0.10:  # into the pocket (the fingers' bottom 2.5 cm below the wall tops)
        obs, _, term, _, _ = env.step(ex.act(obs))
        assert not term
    for _ in range(40):
        obs, reward, term, trunc, info = env.step(np.array([0.05, 0.0, 0.0]))
        if term or trunc:
            break
    assert term and info["termination"] == "collision" and info["contact"][1] == "obstacle_front"


@pytest.fixture(scope="module", params=NAMES)
def expert_demos(request) -> tuple[str, Any]:
    """100 seeded expert episodes per variant (alternating shafts for chapter 4): the same episodes as
    `benchmarks/arm_experts.py` measures (docs/tasks/)."""
    env = make_task(request.param)
    return request.param, collect(env, make_expert(env, np.random.default_rng(0)), 100, np.random.default_rng(1))


def test_expert_succeeds(expert_demos) -> None:
    name, demos = expert_demos
    assert demos.success.mean() >= 0.98  # measured: 100/100 for both variants (docs/tasks/)
    lengths = [e["length"] for e in demos.metadata["episodes"]]
    assert max(lengths) < get_task(name).make_env().max_steps


def test_expert_is_slow_near_clearance(expert_demos) -> None:
    name, demos = expert_demos
    ratio = task_speed_ratio(demos, name)
    assert ratio <= 0.3  # measured 0.249 for both variants (docs/tasks/)
    # the recorded speed f_v is the tcp's (all three coordinates), from the registry's pos_dims
    tcp, tcp_next = (tcp_from_state(VARIANT[name], x) for x in (demos.states, demos.next_states))
    np.testing.assert_allclose(demos.speeds, np.sum((tcp_next - tcp) ** 2, axis=1), rtol=1e-12, atol=1e-15)


def test_expert_reaches_both_shafts_in_chapter_4(expert_demos) -> None:
    name, demos = expert_demos
    ends = np.array([tcp_from_state(VARIANT[name], demos.next_states[demos.episode == e][-1])
                     for e in range(demos.num_episodes)])
    reached = np.argmin(np.linalg.norm(ends[:, None, :] - GRASP_POINTS[None], axis=2), axis=1)
    if name == "ur5e_shaft_reach":
        assert np.array_equal(reached, np.arange(100) % 2)  # alternating, as the thesis's demonstrator
    else:
        assert np.all(reached == 0)  # the chapter-3 state names one target shaft


def test_random_route_choice_uses_both_shafts() -> None:
    env = make_task("ur5e_shaft_reach")
    ex = make_expert(env, np.random.default_rng(3), route_choice="random")
    routes = []
    for s in range(12):
        obs, _ = env.reset(seed=s)
        ex.reset(obs)
        routes.append(ex.route)
    assert set(routes) == {0, 1}


def test_motor_noise_grows_with_speed() -> None:
    env = ShaftReachEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = ShaftReachExpert(env, np.random.default_rng(0), route=0)
    ex.reset(obs)
    fast = np.array([ex.act(obs) for _ in range(400)]) - ex.nominal_action(obs)
    tcp_slow = GRASP_POINTS[0] + np.array([0.0, 0.0, 0.04])  # in the pocket
    s_slow = np.r_[tcp_slow - GRASP_POINTS[0], tcp_slow - GRASP_POINTS[1]]
    slow = np.array([ex.act(s_slow) for _ in range(400)]) - ex.nominal_action(s_slow)
    kappa = ex.config.noise_scale
    for noise, state in ((fast, obs), (slow, s_slow)):
        expected = kappa * np.linalg.norm(ex.nominal_action(state))
        assert abs(noise.std() / expected - 1.0) < 0.15
    assert ex.speed(obs) / ex.speed(s_slow) > 5


def test_oracle_quiet_on_the_path_and_alarmed_near_a_wall() -> None:
    env = ShaftReachEnv()
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    ex.reset(obs)
    near_wall = GRASP_POINTS[0] + np.array([0.012, 0.0, 0.02])  # palm 3 mm from the front wall
    assert ex.would_intervene(np.r_[near_wall - GRASP_POINTS[0], near_wall - GRASP_POINTS[1]])
    ex.reset(obs)
    off_path = START_TCP + np.array([0.0, 0.1, 0.0])
    assert ex.would_intervene(np.r_[off_path - GRASP_POINTS[0], off_path - GRASP_POINTS[1]])


def test_near_hook() -> None:
    pocket, start = GRASP_POINTS[1] + np.array([0.0, 0.0, 0.02]), START_TCP
    states = np.array([np.r_[p - GRASP_POINTS[0], p - GRASP_POINTS[1]] for p in (pocket, start)])
    assert near_clearance("ur5e_shaft_reach", states).tolist() == [True, False]
