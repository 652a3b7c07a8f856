"""``ur5e_shaft_insertion``: the env contract, the registered id, the state layout and limits, the held shaft, the
scene's 1 mm clearance, the impedance-style contact reaction (contact never ends the episode), the mean of the two
routes resting on the base (a time-out), success only when inserted, and the risk-sensitive expert (success, both
holes, the speed ratio near the holes, noise ∝ speed, the HG-DAgger oracle)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.insertion_scene import (
    BASE_HEIGHT,
    HOLE_HALF,
    HOLES,
    MOUTHS,
    SHAFT_LENGTH,
    SHAFT_RADIUS,
    START_TIP,
    approach_point,
    goal_point,
    mouth_clearance,
)
from bdi_ppl.envs.arm.model import set_arm_pose
from bdi_ppl.envs.arm.shaft_insertion import ShaftInsertionEnv, near_hole, tip_from_state
from bdi_ppl.envs.arm.shaft_insertion_expert import ShaftInsertionExpert
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.metrics import task_speed_ratio
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.testing import EnvContract, oracle_along_demonstration

NAME = "ur5e_shaft_insertion"


class TestShaftInsertionContract(EnvContract):
    """The shaft insertion passes the package's env contract (the weld and the contact reaction replay)."""

    def make_env(self, **overrides: Any) -> ShaftInsertionEnv:
        return make_task(NAME, **overrides)


def test_registered_task_and_state_layout() -> None:
    spec = get_task(NAME)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert spec.env_id == "bdi_ppl/ur5e_shaft_insertion-v0" and inner.task_name == NAME
    assert env.observation_space.contains(obs) and info["termination"] is None and info["held"]
    assert obs.shape == (6,) and env.action_space.shape == (3,) and inner.max_steps == 400
    assert inner.collision_response == "reverse" and spec.pos_dims == (0, 1, 2)
    tip = inner.tip_position()
    np.testing.assert_allclose(obs, np.r_[tip - MOUTHS[0], tip - MOUTHS[1]])
    np.testing.assert_allclose(tip_from_state(obs), tip)
    tips = []
    for s in range(12):
        inner.reset(seed=s)
        tips.append(inner.tip_position())
        np.testing.assert_allclose(inner.tip_position(), inner.tcp_position() + [0.0, 0.0, -0.085], atol=1e-5)
    tips = np.array(tips)
    assert np.all(np.abs(tips - START_TIP) <= 0.005 + 1e-5) and np.all(np.ptp(tips, axis=0) > 0.004)


def test_bad_options_raise() -> None:
    with pytest.raises(ValueError, match="start_noise"):
        ShaftInsertionEnv(start_noise=0.05)
    with pytest.raises(ValueError, match="collision_response"):
        ShaftInsertionEnv(collision_response="terminate")
    with pytest.raises(ValueError, match="reverse_speed"):
        ShaftInsertionEnv(reverse_speed=0.0)
    with pytest.raises(ValueError, match="states"):
        tip_from_state(np.zeros(3))
    with pytest.raises(TypeError, match="ShaftInsertionEnv"):
        ShaftInsertionExpert(make_task("ur5e_shaft_reach"), np.random.default_rng(0))
    with pytest.raises(TypeError, match="ShaftInsertionExpertConfig"):
        from bdi_ppl.envs.arm.shaft_reach_expert import ShaftReachExpertConfig

        ShaftInsertionExpert(make_task(NAME), np.random.default_rng(0), config=ShaftReachExpertConfig())
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task(NAME), np.random.default_rng(0), fast_sped=0.1)
    with pytest.raises(ValueError, match="route"):
        make_expert(make_task(NAME), np.random.default_rng(0), route=2)


def _place(env: ShaftInsertionEnv, tip: np.ndarray) -> tuple | None:
    """Put the arm so that the held shaft's tip is at ``tip`` and return the collision there, if any."""
    q = env.arm_ik(np.asarray(tip) + [0.0, 0.0, 0.085])
    set_arm_pose(env.model, env.data, q, opening=SHAFT_RADIUS + 0.0005)
    adr = env.model.jnt_qposadr[env.model.body_jntadr[env.shaft_body]]
    env.data.qpos[adr:adr + 3] = np.asarray(tip) + [0.0, 0.0, SHAFT_LENGTH / 2]
    env.data.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(env.model, env.data)
    return env.current_collision()


def test_one_millimetre_clearance() -> None:
    """The shaft centred in either hole, at the goal depth, is contact-free and inserted; 1.5 mm off the axis it
    touches the hole's face; 2 mm beside the hole, just below the top, it is in the base."""
    env = ShaftInsertionEnv()
    env.reset(seed=0, options={"noise": "none"})
    assert HOLE_HALF - SHAFT_RADIUS == pytest.approx(0.001)
    for j in (0, 1):
        g = goal_point(j)
        assert _place(env, g) is None and env.is_success() and env.inserted_hole() == j
        for d in ([0.0015, 0.0, 0.0], [0.0, -0.0015, 0.0]):
            hit = _place(env, g + d)
            assert hit is not None and hit[0] == "shaft" and hit[1].startswith("obstacle_base")
        hit = _place(env, MOUTHS[j] + [HOLE_HALF + SHAFT_RADIUS + 0.002, 0.0, -0.003])
        assert hit is not None and hit[1].startswith("obstacle_base") and not env.is_success()
    assert float(mouth_clearance(goal_point(0))) == 0.0
    assert float(mouth_clearance(approach_point(1))) == pytest.approx(0.04)


def test_contact_reverses_instead_of_ending() -> None:
    """Pressed down onto the base between the holes (where the mean of the two routes goes), the shaft touches it,
    the reaction pushes it back (it never sinks more than 2 mm into the top), the episode goes on, and it ends as a
    time-out, never a success."""
    env = ShaftInsertionEnv(max_steps=120)
    env.reset(seed=0, options={"noise": "none"})
    mid = np.r_[HOLES.mean(axis=0), BASE_HEIGHT]
    contacts, tips = 0, []
    for _ in range(env.max_steps):
        tip = env.tip_position()
        u = np.clip(4.0 * (mid - tip), -0.05, 0.05)
        u[2] = -0.05
        _, reward, term, trunc, info = env.step(u)
        contacts += info["contact"] is not None
        tips.append(env.tip_position())
        if term or trunc:
            break
    assert trunc and not term and info["termination"] == "timeout" and reward == 0.0
    assert contacts >= 10 and info["contact"] is not None and info["contact"][1].startswith("obstacle_base")
    tips = np.array(tips)
    assert tips[:, 2].min() > BASE_HEIGHT - 0.002
    assert np.linalg.norm(tips[-1, :2] - mid[:2]) < 0.01  # resting on the base between the holes


@pytest.fixture(scope="module")
def expert_demos() -> Any:
    """20 seeded expert episodes; benchmarks/arm_experts.py measures 100."""
    env = make_task(NAME)
    return collect(env, make_expert(env, np.random.default_rng(0)), 20, np.random.default_rng(1))


def test_expert_succeeds_in_both_holes(expert_demos) -> None:
    assert expert_demos.success.mean() == 1.0  # measured 100/100 (docs/tasks/)
    assert max(e["length"] for e in expert_demos.metadata["episodes"]) < 400
    ends = tip_from_state(np.array([expert_demos.next_states[expert_demos.episode == e][-1]
                                    for e in range(expert_demos.num_episodes)]))
    hole = np.argmin(np.linalg.norm(ends[:, None, :2] - HOLES, axis=2), axis=1)
    assert hole.tolist() == [e % 2 for e in range(expert_demos.num_episodes)]  # alternating holes
    assert np.all(np.linalg.norm(ends[:, :2] - HOLES[hole], axis=1) < 0.001)
    assert np.all(ends[:, 2] <= BASE_HEIGHT - 0.025)


def test_expert_is_slow_near_the_holes(expert_demos) -> None:
    assert task_speed_ratio(expert_demos, NAME) <= 0.3
    tip, tip_next = tip_from_state(expert_demos.states), tip_from_state(expert_demos.next_states)
    np.testing.assert_allclose(expert_demos.speeds, np.sum((tip_next - tip) ** 2, axis=1), rtol=1e-9, atol=1e-15)


def test_random_route_uses_both_holes() -> None:
    env = ShaftInsertionEnv()
    ex = ShaftInsertionExpert(env, np.random.default_rng(3), route_choice="random")
    routes = set()
    for s in range(8):
        obs, _ = env.reset(seed=s)
        ex.reset(obs)
        routes.add(ex.route)
    assert routes == {0, 1}


def test_motor_noise_grows_with_speed() -> None:
    env = ShaftInsertionEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = ShaftInsertionExpert(env, np.random.default_rng(0))
    ex.reset(obs)
    s_slow = np.r_[goal_point(0) + [0.0, 0.0, 0.02] - MOUTHS[0], goal_point(0) + [0.0, 0.0, 0.02] - MOUTHS[1]]
    kappa = ex.config.noise_scale
    for state in (obs, s_slow):
        u = ex.nominal_action(state)
        noise = np.array([ex.act(state) for _ in range(400)]) - u
        assert abs(noise.std() / (kappa * np.linalg.norm(u)) - 1.0) < 0.15
    assert ex.speed(obs) / ex.speed(s_slow) > 4


def test_oracle_quiet_on_the_path_and_alarmed_near_the_base() -> None:
    env = ShaftInsertionEnv()
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)

    def state(tip: np.ndarray) -> np.ndarray:
        return np.r_[tip - MOUTHS[0], tip - MOUTHS[1]]

    ex.reset(obs)
    assert ex.would_intervene(state(MOUTHS[ex.route] + [0.003, 0.0, 0.004]))  # 3 mm off the axis, 4 mm above
    ex.reset(obs)
    assert not ex.would_intervene(state(MOUTHS[ex.route] + [0.0, 0.0, 0.004]))  # aligned: fine
    ex.reset(obs)
    assert ex.would_intervene(state(np.array([-0.3, 0.2, 0.3])))  # far off the path


def test_near_hook() -> None:
    pts = np.array([MOUTHS[0] + [0.0, 0.0, 0.02], goal_point(1), START_TIP, MOUTHS[1] + [0.05, 0.0, 0.0]])
    states = np.c_[pts - MOUTHS[0], pts - MOUTHS[1]]
    assert near_hole(NAME, states).tolist() == [True, True, False, False]
