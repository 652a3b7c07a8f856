"""``ur5e_ring_threading_v1`` (the held-ring threading of 3.6 on the ``"round"`` scene): the env contract, the
registered id, the neighbouring peg in line between the start and the target, ``scene_clearance`` against the
geometry (and MuJoCo's contacts), the ``near`` hook, the round-scene expert (every subject succeeds, the side it
passes on, the command jumping across the peg's line, its oracle) and the errors."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.model import set_arm_pose
from bdi_ppl.envs.arm.ring_scene import (
    PEG_RADIUS,
    RING_INNER,
    RING_OFFSET,
    ROUND_APPROACH_Z,
    ROUND_GOAL_RING,
    ROUND_NEIGHBOUR_TOP,
    ROUND_NEIGHBOUR_XY,
    ROUND_START_RING,
    ROUND_TARGET_XY,
    TARGET_TOP,
    gripper_peg_clearance,
    ring_clearance,
    scene_clearance,
    scene_pegs,
)
from bdi_ppl.envs.arm.ring_threading import RingThreadingEnv, near_peg, ring_from_state
from bdi_ppl.envs.arm.ring_threading_expert import (
    RingThreadingExpert,
    RoundRingThreadingExpert,
    RoundRingThreadingExpertConfig,
)
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.subjects import SUBJECTS
from bdi_ppl.envs.testing import EnvContract, mean_of_routes, oracle_along_demonstration, replay_actions

NAME = "ur5e_ring_threading_v1"
PALM_HALF_Y = 0.055  # the gripper boxes' half width along y (m): the palm's
LANE_Y = PEG_RADIUS + PALM_HALF_Y + 0.02  # the default lane's distance from the neighbour's axis (m)


def _state(ring: np.ndarray) -> np.ndarray:
    """A state with the ring's centre at ``ring`` (the joint angles do not matter to the expert or the hook)."""
    return np.r_[np.zeros(6), np.asarray(ring) - RING_OFFSET, ROUND_TARGET_XY, TARGET_TOP]


def _beside(dy: float = LANE_Y) -> np.ndarray:
    """The ring centre with the tcp level with the neighbour's axis along x, ``dy`` beside it, at the approach
    height."""
    return np.array([ROUND_NEIGHBOUR_XY[0] + RING_OFFSET[0], ROUND_NEIGHBOUR_XY[1] + dy, ROUND_APPROACH_Z])


class TestRingThreadingRoundContract(EnvContract):
    """The round-scene variant passes the package's env contract (the weld's relative pose replays)."""

    def make_env(self, **overrides: Any) -> RingThreadingEnv:
        return make_task(NAME, **overrides)


def test_registered_variant_and_start() -> None:
    spec = get_task(NAME)
    assert spec.env_id == "bdi_ppl/ur5e_ring_threading-v1" and spec.pos_dims == (6, 7, 8)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert env.observation_space.contains(obs) and info["termination"] is None and info["held"]
    assert (inner.task_name, inner.variant, inner.scene, inner.max_steps) == (NAME, "round", "round", 200)
    assert obs.shape == (12,) and env.action_space.shape == (3,) and inner.radial_clearance == 0.002
    np.testing.assert_allclose(obs[9:], [*ROUND_TARGET_XY, TARGET_TOP])
    starts = np.array([ring_from_state(inner.reset(seed=s)[0]) for s in range(12)])
    assert np.all(np.abs(starts - ROUND_START_RING) <= 0.02 + 1e-4)  # ±2 cm (IK tolerance)
    assert len({np.sign(s[1] - ROUND_NEIGHBOUR_XY[1]) for s in starts}) == 2  # starts on both sides of the line
    np.testing.assert_allclose(ring_from_state(inner.reset(seed=0, options={"noise": "none"})[0]), ROUND_START_RING,
                               atol=2e-4)


def test_the_neighbour_stands_in_the_straight_path() -> None:
    env = make_task(NAME)
    g_n, g_t = env.model.geom("obstacle_neighbour_peg"), env.model.geom("obstacle_target_peg")
    np.testing.assert_allclose(env.data.geom_xpos[g_n.id], [*ROUND_NEIGHBOUR_XY, ROUND_NEIGHBOUR_TOP / 2])
    np.testing.assert_allclose(env.data.geom_xpos[g_t.id], [*ROUND_TARGET_XY, TARGET_TOP / 2])
    np.testing.assert_allclose(g_n.size[:2], [PEG_RADIUS, ROUND_NEIGHBOUR_TOP / 2])
    # start, neighbour and target on one line along x, the neighbour between: 12 cm ahead of it, 14 cm behind it
    assert ROUND_START_RING[1] == ROUND_NEIGHBOUR_XY[1] == ROUND_TARGET_XY[1]
    assert ROUND_TARGET_XY[0] < ROUND_NEIGHBOUR_XY[0] < ROUND_START_RING[0]
    ahead, behind = ROUND_START_RING[0] - ROUND_NEIGHBOUR_XY[0], ROUND_NEIGHBOUR_XY[0] - ROUND_TARGET_XY[0]
    np.testing.assert_allclose([ahead, behind], [0.12, 0.14], atol=1e-12)
    # tall enough to go round: 8 cm above the ring's centre at the approach height (above the palm, tcp + 5 cm)
    assert ROUND_NEIGHBOUR_TOP - ROUND_APPROACH_Z == pytest.approx(0.08) and ROUND_NEIGHBOUR_TOP == 0.20
    # the straight line from the start to the approach point runs through the neighbour
    line = np.linspace(ROUND_START_RING, np.r_[ROUND_TARGET_XY, ROUND_APPROACH_Z], 200)
    assert float(ring_clearance(line, scene_pegs("round")).min()) == 0.0


def test_mean_of_the_two_ways_round_hits_the_neighbour() -> None:
    """The time-step mean of the noise-free demonstrations from 2 mm either side of the peg's line runs into it."""
    env = make_task(NAME)
    runs = []
    for dy in (0.002, -0.002):
        env.start_tcp = ROUND_START_RING - RING_OFFSET + np.array([0.0, dy, 0.0])
        actions, (info,) = mean_of_routes(env, [RoundRingThreadingExpert(env, np.random.default_rng(0),
                                                                         noise_scale=0.0)])
        assert info["termination"] == "success"
        runs.append(actions)
    n = min(len(r) for r in runs)
    env.start_tcp = ROUND_START_RING - RING_OFFSET
    reward, term, info = replay_actions(env, 0.5 * (runs[0][:n] + runs[1][:n]))
    assert term and info["termination"] == "collision" and reward == -1.0 and not info["is_success"]
    assert "obstacle_neighbour_peg" in info["contact"]


def test_scene_clearance_at_known_distances_and_against_mujoco() -> None:
    lane = _beside()
    above = np.array([ROUND_NEIGHBOUR_XY[0] + RING_OFFSET[0], ROUND_NEIGHBOUR_XY[1], ROUND_NEIGHBOUR_TOP + 0.055])
    far = np.array([-0.30, 0.30, 0.30])
    # in the lane the palm is 2 cm from the peg's side (the ring 6.6 cm); 2.5 cm above the fingers' bottom is 3 cm
    np.testing.assert_allclose(gripper_peg_clearance(np.array([lane, above]) - RING_OFFSET), [0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(ring_clearance(lane, scene_pegs("round")),
                               np.hypot(RING_OFFSET[0], LANE_Y) - 0.02 - PEG_RADIUS, atol=1e-12)
    got = scene_clearance("round", np.array([lane, above, far, ROUND_GOAL_RING]))
    np.testing.assert_allclose(got[:2], [0.02, 0.03], atol=1e-12)
    assert got[2] > 0.15 and got[3] == pytest.approx(0.002)  # threaded, centred: the 2 mm radial clearance
    # the old scene's clearance is ring_clearance, exactly
    pts = np.array([lane, above, far, ROUND_START_RING])
    np.testing.assert_array_equal(scene_clearance("over", pts), ring_clearance(pts))
    env = make_task(NAME)
    env.reset(seed=0, options={"noise": "none"})
    assert env.clearance() == pytest.approx(float(scene_clearance("round", env.ring_position())))
    # the box model against MuJoCo's geoms: in the lane no contact; 2.5 cm closer, the palm touches the peg
    set_arm_pose(env.model, env.data, env.arm_ik(lane - RING_OFFSET))
    assert env.current_collision() is None
    set_arm_pose(env.model, env.data, env.arm_ik(lane - RING_OFFSET - np.array([0.0, 0.025, 0.0])))
    hit = env.current_collision()
    assert hit is not None and "obstacle_neighbour_peg" in hit


def test_touching_the_neighbour_is_a_collision() -> None:
    """Driving the ring straight at the neighbour (−x, no sidestep) ends the episode as a collision with it."""
    env = make_task(NAME)
    env.reset(seed=0, options={"noise": "none"})
    for _ in range(env.max_steps):
        _, reward, term, trunc, info = env.step(np.array([-0.1, 0.0, 0.0]))
        if term or trunc:
            break
    assert term and info["termination"] == "collision" and reward == -1.0
    assert "obstacle_neighbour_peg" in info["contact"]


def test_near_hook() -> None:
    states = np.array([_state(_beside()), _state(ROUND_GOAL_RING), _state(ROUND_START_RING)])
    assert near_peg(NAME, states).tolist() == [True, True, False]  # the round scene: 3 cm of its clearance


@pytest.mark.parametrize("subject", list(SUBJECTS))
def test_expert_succeeds_for_every_subject(subject: str) -> None:
    """Three seeded episodes per subject (measured over 100: every subject 100/100, docs/tasks/)."""
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(0), subject=subject)
    assert type(ex) is RoundRingThreadingExpert
    demos = collect(env, ex, 3, np.random.default_rng(1))
    assert demos.success.all()
    assert max(e["length"] for e in demos.metadata["episodes"]) < env.max_steps


def test_expert_passes_on_the_ring_side_and_the_command_jumps_across_the_line() -> None:
    env = make_task(NAME)
    ex = RoundRingThreadingExpert(env, np.random.default_rng(0), noise_scale=0.0)
    assert ex.lane_offset == pytest.approx(LANE_Y)
    left, right = (_state(ROUND_START_RING + np.array([0.0, dy, 0.0])) for dy in (1e-4, -1e-4))
    u_left, u_right = ex.nominal_action(left), ex.nominal_action(right)
    assert u_left[1] > 0.1 and u_right[1] < -0.1  # the command jumps where the two ways round meet
    sides = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        ex.reset(obs)
        y0, ys, term = ring_from_state(obs)[1] - ROUND_NEIGHBOUR_XY[1], [], False
        while not term:
            obs, _, term, trunc, info = env.step(ex.act(obs))
            assert not trunc
            if abs(obs[6] - ROUND_NEIGHBOUR_XY[0]) < PEG_RADIUS:  # the tcp level with the neighbour
                ys.append(obs[7] - ROUND_NEIGHBOUR_XY[1])
        assert info["termination"] == "success" and ys
        assert np.all(np.sign(ys) == np.sign(y0)) and np.min(np.abs(ys)) > LANE_Y - 0.005
        sides.append(np.sign(y0))
    assert set(sides) == {-1.0, 1.0}


def test_oracle_quiet_on_the_path_and_alarmed_near_the_neighbour() -> None:
    env = make_task(NAME)
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    ex.reset(_state(ROUND_START_RING))
    assert ex.would_intervene(_state(_beside(PEG_RADIUS + PALM_HALF_Y + 0.003)))  # the palm 3 mm from the peg
    ex.reset(_state(ROUND_START_RING))
    assert ex.would_intervene(_state(ROUND_START_RING + np.array([0.0, 0.0, 0.1])))  # 10 cm above its path


def test_registry_picks_the_expert_by_scene() -> None:
    assert type(make_expert(make_task("ur5e_ring_threading"), np.random.default_rng(0))) is RingThreadingExpert
    ex = make_expert(make_task(NAME), np.random.default_rng(0))
    assert type(ex) is RoundRingThreadingExpert and isinstance(ex.config, RoundRingThreadingExpertConfig)
    c = ex.config
    assert (c.fast_speed, c.slow_speed, c.slow_clearance, c.fast_clearance, c.lane_gap) == (0.18, 0.015, 0.005, 0.04,
                                                                                              0.02)


def test_bad_options_name_the_argument() -> None:
    with pytest.raises(ValueError, match="variant"):
        RingThreadingEnv(variant="rounds")
    with pytest.raises(ValueError, match="start_noise"):
        RingThreadingEnv(variant="round", start_noise=0.05)
    with pytest.raises(TypeError, match="'round' scene"):
        RoundRingThreadingExpert(make_task("ur5e_ring_threading"), np.random.default_rng(0))
    with pytest.raises(TypeError, match="'over' scene"):
        RingThreadingExpert(make_task(NAME), np.random.default_rng(0))
    with pytest.raises(ValueError, match="lane_gap"):
        RoundRingThreadingExpertConfig(lane_gap=0.0)
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task(NAME), np.random.default_rng(0), lane_gapp=0.01)
    with pytest.raises(ValueError, match="scene"):
        scene_clearance("under", np.zeros(3))
    with pytest.raises(ValueError, match="scene"):
        scene_pegs("under")
    with pytest.raises(ValueError, match="ring"):
        scene_clearance("round", np.zeros(2))
    with pytest.raises(ValueError, match="inner"):
        scene_clearance("round", np.zeros(3), inner=PEG_RADIUS)
    assert float(scene_clearance("round", ROUND_GOAL_RING, inner=RING_INNER + 0.001)) == pytest.approx(0.003)
    with pytest.raises(ValueError, match="name"):
        near_peg("ur5e_ring_threading_sim", np.zeros((1, 12)))
    with pytest.raises(ValueError, match="states"):
        near_peg(NAME, np.zeros((1, 11)))
