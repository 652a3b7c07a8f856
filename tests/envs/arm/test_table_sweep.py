"""``ur5e_table_sweep``: the env contract, the registered id, the state layout and limits, the held tool height,
the train/test friction, pushing as the task (not a collision), success only with both gears off, the
mean-of-the-orders failure, and the risk-sensitive expert (success on train and test friction, the speed
ratio near a gear, both orders, noise ∝ speed, the HG-DAgger oracle)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.sweep_scene import GEAR_START, PUSH_DIR, START_TCP, SWEEP_Z, TABLE_Z, gear_clearance
from bdi_ppl.envs.arm.table_sweep import DEFAULT_FRICTION, TableSweepEnv, near_gear
from bdi_ppl.envs.arm.table_sweep_expert import TableSweepExpert
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.metrics import task_speed_ratio
from bdi_ppl.envs.registry import near_clearance
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.testing import EnvContract, mean_of_routes, oracle_along_demonstration, replay_actions

NAME = "ur5e_table_sweep"


class TestTableSweepContract(EnvContract):
    """The table sweep passes the package's env contract (gears' free joints and the friction mode replay)."""

    def make_env(self, **overrides: Any) -> TableSweepEnv:
        return make_task(NAME, **overrides)


def test_registered_task_and_state_layout() -> None:
    spec = get_task(NAME)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert spec.env_id == "bdi_ppl/ur5e_table_sweep-v0" and inner.task_name == NAME
    assert env.observation_space.contains(obs) and info["termination"] is None and info["gears_off"] == 0
    assert obs.shape == (4,) and env.action_space.shape == (2,) and inner.max_steps == 400
    np.testing.assert_allclose(env.action_space.high, [0.2, 0.2])
    gears = inner.gear_positions()
    np.testing.assert_allclose(gears[:, :2], GEAR_START, atol=1e-9)
    tool = inner.tcp_position()
    np.testing.assert_allclose(obs, np.r_[tool[:2] - gears[0, :2], tool[:2] - gears[1, :2]])
    assert spec.pos_dims == (0, 1, 2, 3)
    starts = []
    for s in range(12):
        inner.reset(seed=s)
        starts.append(inner.tcp_position())
    starts = np.array(starts)
    assert np.all(np.abs(starts[:, :2] - START_TCP[:2]) <= 0.05 + 1e-5)  # U(±5 cm) in x and y
    assert np.all(np.ptp(starts[:, :2], axis=0) > 0.04)
    np.testing.assert_allclose(starts[:, 2], SWEEP_Z, atol=1e-5)  # the height is not noised


def test_bad_options_raise() -> None:
    with pytest.raises(ValueError, match="friction"):
        TableSweepEnv(friction={"train": -0.1})
    with pytest.raises(ValueError, match="friction"):
        TableSweepEnv(friction={"eval": 0.3})
    with pytest.raises(ValueError, match="start_noise"):
        TableSweepEnv(start_noise=0.2)
    with pytest.raises(ValueError, match="translation_axes"):
        TableSweepEnv(translation_axes=(0, 1, 2))
    with pytest.raises(ValueError, match="states"):
        near_gear(NAME, np.zeros(6))
    with pytest.raises(TypeError, match="TableSweepEnv"):
        TableSweepExpert(make_task("aperture"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="first"):
        TableSweepExpert(make_task(NAME), np.random.default_rng(0), first=2)
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task(NAME), np.random.default_rng(0), fast_sped=0.1)


def test_tool_height_is_held() -> None:
    """The action is xy only: under random xy commands the tcp stays at the sweep height (the finger bottoms
    7 mm above the table), so the robot never touches the table."""
    env = TableSweepEnv()
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(60):
        _, _, term, _, info = env.step(rng.uniform(-0.1, 0.1, size=2))
        assert abs(env.tcp_position()[2] - SWEEP_Z) < 1e-3 and info["termination"] != "collision"
        if term:
            break


def test_friction_differs_between_train_and_test_and_replays() -> None:
    env = TableSweepEnv()
    env.reset(seed=0, options={"noise": "train"})
    assert env.gear_friction() == DEFAULT_FRICTION["train"] == 0.5
    env.reset(seed=0, options={"noise": "none"})
    assert env.gear_friction() == 0.5
    env.reset(seed=0, options={"noise": "test"})
    assert env.gear_friction() == DEFAULT_FRICTION["test"] == 0.15
    snap = env.get_state()
    env.reset(seed=0, options={"noise": "train"})
    env.reset_to(snap)
    assert env.gear_friction() == 0.15
    assert TableSweepEnv(friction={"test": 0.3}).friction == {"train": 0.5, "test": 0.3}


def _knock(noise: str) -> float:
    """Hit gear 0 at the top speed 0.2 m/s, stop the tool at once, return the gap (m) the gear then slid away
    from the tool."""
    env = TableSweepEnv()
    obs, _ = env.reset(seed=0, options={"noise": noise})
    while env.gear_positions()[0, 1] > GEAR_START[0, 1] - 0.002:
        obs, *_ = env.step(np.array([0.0, -0.2]))
    for _ in range(30):
        obs, *_ = env.step(np.zeros(2))
    return float(gear_clearance(obs[:2]))


def test_a_knocked_gear_slides_further_on_the_test_table() -> None:
    train, test = _knock("train"), _knock("test")
    assert test > 2.0 * train > 0.0  # measured 16.7 mm vs 5.6 mm


def test_pushing_is_the_task_and_success_needs_both_gears_off() -> None:
    """The tool pushes gear 0 off its edge through contact (no collision); one gear off is not a success; the
    table is an obstacle for the robot."""
    env = TableSweepEnv()
    env.reset(seed=0, options={"noise": "none"})
    for _ in range(env.max_steps):
        _, reward, term, trunc, info = env.step(np.array([0.0, -0.06]))
        assert info["termination"] is None
        if info["gears_off"] == 1:
            break
    assert env.gears_off_table().tolist() == [True, False] and reward == 0.0 and not info["is_success"]
    assert env.gear_positions()[0, 1] < -0.26 and env.gear_positions()[0, 2] < TABLE_Z
    from bdi_ppl.envs.arm.model import set_arm_pose

    set_arm_pose(env.model, env.data, env.arm_ik(np.array([-0.45, 0.0, TABLE_Z + 0.01])))
    hit = env.current_collision()
    assert hit is not None and hit[1] == "obstacle_table"


def test_mean_of_the_two_orders_sweeps_nothing() -> None:
    """Figure 4.8 (a), uni-modal failure: the time-step average of the two orders' (noise-free) demonstrations
    stays between the gears and sweeps neither; each order alone sweeps both."""
    env = TableSweepEnv()
    mean, infos = mean_of_routes(env, [TableSweepExpert(env, np.random.default_rng(0), first=j, noise_scale=0.0)
                                       for j in (0, 1)])
    assert all(info["termination"] == "success" and info["gears_off"] == 2 for info in infos)
    _, _, info = replay_actions(env, mean, hold=np.zeros(2))
    assert info["termination"] == "timeout" and info["gears_off"] == 0


@pytest.fixture(scope="module", params=["train", "test"])
def expert_demos(request) -> tuple[str, Any]:
    """10 seeded expert episodes per friction (alternating orders); benchmarks/arm_experts.py measures 100."""
    env = make_task(NAME)
    demos = collect(env, make_expert(env, np.random.default_rng(0)), 10, np.random.default_rng(1), noise=request.param)
    return request.param, demos


def test_expert_succeeds_on_train_and_test_friction(expert_demos) -> None:
    _, demos = expert_demos
    assert demos.success.mean() == 1.0  # measured 100/100 on both (docs/tasks/)
    assert max(e["length"] for e in demos.metadata["episodes"]) < 400


def test_expert_is_slow_near_a_gear(expert_demos) -> None:
    _, demos = expert_demos
    assert task_speed_ratio(demos, NAME) <= 0.3


def test_expert_sweeps_in_both_orders(expert_demos) -> None:
    """Alternating orders: in episode e the gear swept first is gear e mod 2 (it leaves the table first)."""
    _, demos = expert_demos
    for e in range(demos.num_episodes):
        s = demos.states[demos.episode == e]
        touch = [gear_clearance(s[:, 2 * k:2 * k + 2]) < 0.004 for k in range(2)]  # the tool at gear k (pushing)
        assert all(t.any() for t in touch)
        assert int(np.argmin([np.argmax(t) for t in touch])) == e % 2


def test_tool_speed_ratio_near_a_gear() -> None:
    """The tool's own (tcp) step length near a gear over elsewhere, ≤ 0.3 (the state-based ratio above counts a
    pushed gear's coordinates as still; this one does not)."""
    env = TableSweepEnv()
    ex = make_expert(env, np.random.default_rng(0))
    near, far = [], []
    for s in range(4):
        obs, _ = env.reset(seed=s)
        ex.reset(obs)
        term = trunc = False
        while not (term or trunc):
            p, is_near = env.tcp_position(), bool(near_clearance(NAME, obs[None])[0])
            obs, _, term, trunc, _ = env.step(ex.act(obs))
            (near if is_near else far).append(float(np.linalg.norm(env.tcp_position() - p)))
    assert np.mean(near) / np.mean(far) <= 0.3  # measured 0.254 / 0.247 over 100 episodes (docs/tasks/)


def test_random_order_uses_both_gears_first() -> None:
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(3), order_choice="random")
    firsts = []
    for s in range(12):
        obs, _ = env.reset(seed=s)
        ex.reset(obs)
        firsts.append(ex.order[0])
    assert set(firsts) == {0, 1}


def test_motor_noise_grows_with_speed() -> None:
    env = TableSweepEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = TableSweepExpert(env, np.random.default_rng(0), first=0)
    ex.reset(obs)
    # fast: 7 cm from gear 0's back; slow: touching it, about to push
    s_fast = np.r_[np.array([0.0, 0.12]), np.array([0.0, -0.12])]
    s_slow = np.r_[np.array([0.0, 0.043]), np.array([0.0, -0.197])]
    kappa = ex.config.noise_scale
    for state in (s_fast, s_slow):
        u = ex.nominal_action(state)
        noise = np.array([ex.act(state) for _ in range(400)]) - u
        assert abs(noise.std() / (kappa * np.linalg.norm(u)) - 1.0) < 0.15
    assert ex.speed(s_fast) / ex.speed(s_slow) > 5
    np.testing.assert_allclose(ex.nominal_action(s_slow) / ex.speed(s_slow), PUSH_DIR[0], atol=1e-9)


def test_oracle_quiet_on_the_expert_path_and_alarmed_when_risky() -> None:
    env = TableSweepEnv()
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, _ = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    obs, _ = env.reset(seed=5, options={"noise": "none"})
    ex.reset(obs)  # target gear 1 (the second episode alternates)
    assert ex.order == (1, 0)
    misaligned = np.r_[np.array([0.02, 0.2]), np.array([0.02, -0.043])]  # pushing gear 1, 2 cm off its centre
    assert ex.would_intervene(misaligned)
    ex.reset(obs)
    far = np.r_[np.array([0.6, 0.12]), np.array([0.6, -0.12])]
    assert ex.would_intervene(far)
    ex.reset(obs)
    assert not ex.would_intervene(obs)
    rush = obs + np.r_[0.0, -0.015, 0.0, -0.015] * 4  # 1.5 cm per step towards gear 1 (0.3 m/s)
    ex.would_intervene(rush - np.r_[0.0, -0.015, 0.0, -0.015])
    assert ex.would_intervene(rush)


def test_near_hook() -> None:
    touching, start = np.r_[0.0, 0.045, 0.0, -0.195], np.r_[0.0, 0.12, 0.0, -0.12]
    assert near_clearance(NAME, np.array([touching, start])).tolist() == [True, False]
