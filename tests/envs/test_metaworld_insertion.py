"""Tests for the metaworld peg-insertion adapter and its risk-sensitive expert (section 4.5.3 stand-in)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from bdi_ppl.data import position_speed
from bdi_ppl.envs.metaworld_insertion import (
    NOMINAL_TASK,
    PEG_HEAD_OFFSET,
    POS_DIMS,
    STATE_DIM,
    InsertionExpert,
    InsertionExpertConfig,
    MetaworldInsertionEnv,
    _RobustPegPolicy,
    full_observation_from_state,
    hole_mouth,
    peg_head,
)

HOLE = np.array([-0.3, 0.6, 0.13])  # a hand-made hole (metaworld target); its mouth is 6.6 cm further +x


@pytest.fixture(scope="module")
def env() -> MetaworldInsertionEnv:
    e = MetaworldInsertionEnv()
    yield e
    e.close()


def make_state(tip: np.ndarray, hole: np.ndarray = HOLE, gripper: float = 0.3) -> np.ndarray:
    """A state whose peg tip is at ``tip`` (m), hand 3 cm above the peg's grasp site."""
    peg = np.asarray(tip, dtype=np.float64) - PEG_HEAD_OFFSET
    return np.r_[peg + [0.0, 0.0, 0.03], gripper, peg, hole]


def rollout(env: MetaworldInsertionEnv, seed: int, noise: str, actions: np.ndarray) -> np.ndarray:
    obs, _ = env.reset(seed=seed, options={"noise": noise})
    out = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        out.append(obs)
        if terminated or truncated:
            break
    return np.array(out)


# ---------------------------------------------------------------------------------------------- env
def test_check_env(env: MetaworldInsertionEnv) -> None:
    check_env(env, skip_render_check=True)


def test_state_layout_matches_metaworld(env: MetaworldInsertionEnv) -> None:
    obs, info = env.reset(seed=1)
    assert obs.shape == (STATE_DIM,) and obs.dtype == np.float64 and env.observation_space.contains(obs)
    assert info["termination"] is None and info["is_success"] is False
    nxt, *_ = env.step(np.array([0.5, -0.5, 0.5, -1.0]))
    full = env.full_observation()
    np.testing.assert_array_equal(nxt[0:3], full[0:3])  # hand
    np.testing.assert_array_equal(nxt[4:7], full[4:7])  # peg
    np.testing.assert_array_equal(nxt[7:10], full[36:39])  # hole / goal
    speed = position_speed(obs[None], nxt[None], pos_dims=POS_DIMS)
    assert speed[0] == pytest.approx(np.sum((nxt[:3] - obs[:3]) ** 2))
    assert 0 < np.sqrt(speed[0]) <= 0.02  # ≤ ~1 cm/step per axis (action_scale)


def test_seeded_determinism_and_noise_modes(env: MetaworldInsertionEnv) -> None:
    actions = np.random.default_rng(0).uniform(-1, 1, size=(25, 4))
    a, b = rollout(env, 7, "train", actions), rollout(env, 7, "train", actions)
    np.testing.assert_array_equal(a, b)
    env.reset(seed=7, options={"noise": "train"})
    train7 = env.task
    env.reset(seed=7, options={"noise": "test"})
    test7 = env.task
    env.reset(seed=8, options={"noise": "train"})
    train8 = env.task
    assert not np.allclose(train7, test7) and not np.allclose(train7, train8)  # disjoint streams
    assert np.all(env.task_space.low <= train7) and np.all(train7 <= env.task_space.high)
    env.reset()  # no seed: the train stream continues
    assert not np.allclose(env.task, train8)
    env.reset(seed=123, options={"noise": "none"})
    np.testing.assert_array_equal(env.task, NOMINAL_TASK)


def test_bad_input_raises(env: MetaworldInsertionEnv) -> None:
    with pytest.raises(ValueError, match="noise"):
        env.reset(options={"noise": "loud"})
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"nosie": "train"})
    with pytest.raises(ValueError, match="task"):
        env.reset(options={"task": [0.0, 0.6, 0.02, 0.0, 0.6, 0.0]})  # peg on the box
    with pytest.raises(ValueError, match="max_steps"):
        MetaworldInsertionEnv(max_steps=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))


def test_timeout_and_out_of_bounds() -> None:
    short = MetaworldInsertionEnv(max_steps=3)
    short.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, info = short.step(np.zeros(4))
    assert truncated and not terminated and info["termination"] == "timeout"
    with pytest.raises(RuntimeError):
        short.step(np.zeros(4))
    short.reset(options={"task": [0.7, 0.6, 0.02, -0.3, 0.6, 0.0]})  # peg placed outside the workspace
    _, _, terminated, _, info = short.step(np.zeros(4))
    assert terminated and info["termination"] == "out_of_bounds" and not info["is_success"]
    short.close()


def test_get_state_reset_to_replays(env: MetaworldInsertionEnv) -> None:
    expert = InsertionExpert(np.random.default_rng(0))
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        obs, *_ = env.step(expert.act(obs))
    saved = env.get_state()
    actions = np.random.default_rng(1).uniform(-1, 1, size=(20, 4))
    original = np.array([env.step(a)[0] for a in actions])
    other = MetaworldInsertionEnv()
    other.reset(seed=99)  # a different task first: reset_to must reinstall the saved one
    np.testing.assert_array_equal(other.reset_to(saved), obs)
    replay1 = np.array([other.step(a)[0] for a in actions])
    env.reset_to(saved)
    replay2 = np.array([env.step(a)[0] for a in actions])
    np.testing.assert_array_equal(replay1, replay2)  # restored replays are bit-identical
    np.testing.assert_allclose(replay1, original, rtol=0, atol=1e-9)  # and match the original run
    with pytest.raises(ValueError, match="missing"):
        other.reset_to({"task": saved["task"]})
    other.close()


# ------------------------------------------------------------------------------------------- expert
def test_expert_succeeds_and_slows_near_hole(env: MetaworldInsertionEnv) -> None:
    """20 seeded train tasks: ≥ 90 % success (measured 20/20, 60–167 steps) and mean hand speed
    within 3 cm of the hole mouth ≤ 50 % of that beyond 10 cm (measured ratio ≈ 0.26)."""
    successes, near, far = 0, [], []
    for seed in range(20):
        expert = InsertionExpert(np.random.default_rng(seed))
        obs, _ = env.reset(seed=seed, options={"noise": "train"})
        expert.reset(obs)
        while True:
            d = expert.mouth_distance(obs)
            nxt, _, terminated, truncated, info = env.step(expert.act(obs))
            speed = float(np.linalg.norm(nxt[:3] - obs[:3]))
            if d < 0.03:
                near.append(speed)
            elif d > 0.10:
                far.append(speed)
            obs = nxt
            if terminated or truncated:
                break
        successes += info["is_success"]
    assert successes >= 18, f"expert succeeded in {successes}/20"
    assert len(near) > 20 and len(far) > 200
    ratio = np.mean(near) / np.mean(far)
    assert ratio <= 0.5, f"near/far speed ratio {ratio:.3f}"


@pytest.mark.filterwarnings("ignore:Constant:UserWarning")
def test_expert_reads_only_the_compact_state(env: MetaworldInsertionEnv) -> None:
    expert = InsertionExpert(np.random.default_rng(0), InsertionExpertConfig(slow_factor=1.0, noise_scale=0.0))
    policy = _RobustPegPolicy()
    obs, _ = env.reset(seed=5)
    for _ in range(60):
        ref = np.asarray(policy.get_action(env.full_observation()), dtype=np.float64)
        a = expert.act(obs)
        np.testing.assert_allclose(a, np.clip(ref, -1, 1), atol=1e-6)
        obs, *_ = env.step(a)
    full = full_observation_from_state(obs)
    assert full.shape == (39,) and np.array_equal(full[36:39], obs[7:10])


def test_speed_factor_and_signal_dependent_noise() -> None:
    cfg = InsertionExpertConfig()
    expert = InsertionExpert(np.random.default_rng(0), cfg)
    mouth = HOLE + [0.066, 0.0, 0.0]
    at_mouth, mid, far = (make_state(mouth + [dx, 0.0, 0.0]) for dx in (0.0, 0.06, 0.3))
    np.testing.assert_allclose(hole_mouth(at_mouth), mouth)
    np.testing.assert_allclose(peg_head(at_mouth), mouth)
    assert expert.speed_factor(at_mouth) == pytest.approx(cfg.slow_factor)
    assert cfg.slow_factor < expert.speed_factor(mid) < 1.0
    assert expert.speed_factor(far) == pytest.approx(1.0)
    stds = []
    for state in (at_mouth, mid):  # std of a − u is κ‖u‖ per axis (10 % tolerance, 4000 draws)
        u = expert.nominal_action(state)
        draws = np.array([expert.act(state) for _ in range(4000)])
        assert np.all(draws[:, 3] == u[3])  # gripper is noise-free
        inner = np.all(np.abs(draws[:, :3]) < 1.0, axis=1)  # ignore clipped draws
        std = (draws[inner, :3] - u[:3]).std(axis=0)
        np.testing.assert_allclose(std, cfg.noise_scale * np.linalg.norm(u[:3]), rtol=0.1)
        stds.append(std.mean())
    assert stds[0] < 0.5 * stds[1]  # slower near the hole ⇒ less motor noise


@pytest.mark.parametrize(
    ("offset", "expected"),
    [
        ((0.0, 0.0, 0.0), False),  # at the mouth, aligned
        ((0.02, 0.005, -0.005), False),  # near, within the 1.5 cm tolerance
        ((0.02, 0.02, 0.0), True),  # near, 2 cm off in y
        ((0.01, 0.0, -0.02), True),  # near, 2 cm low
        ((0.03, 0.012, 0.012), True),  # near, 1.7 cm off diagonally
        ((0.15, 0.03, 0.0), False),  # misaligned but far from the hole: no take-over
    ],
    ids=["aligned", "within-tol", "off-y", "off-z", "off-diag", "far"],
)
def test_would_intervene(offset: tuple[float, float, float], expected: bool) -> None:
    expert = InsertionExpert(np.random.default_rng(0))
    state = make_state(HOLE + [0.066, 0.0, 0.0] + np.asarray(offset))
    expert.reset(state)
    assert expert.would_intervene(state) is expected


def test_expert_bad_input() -> None:
    with pytest.raises(TypeError, match="rng"):
        InsertionExpert(0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="slow_factor"):
        InsertionExpertConfig(slow_factor=0.0)
    with pytest.raises(ValueError, match="fast_radius"):
        InsertionExpertConfig(slow_radius=0.1, fast_radius=0.05)
    with pytest.raises(ValueError, match="noise_scale"):
        InsertionExpertConfig(noise_scale=-1.0)
    with pytest.raises(ValueError, match="state"):
        InsertionExpert(np.random.default_rng(0)).act(np.zeros(9))


def test_render_size_camera_and_upright_corner_view() -> None:
    """``render_width``/``render_height`` are metaworld's image size; the default ``corner4`` camera's image "up"
    points downwards in the world, so its frame is turned by 180° (docs/tasks_arm.png shows it upright); a camera
    looking straight down (``topview``) is returned as metaworld renders it."""
    env = MetaworldInsertionEnv(render_mode="rgb_array", render_width=64, render_height=48)
    try:
        env.reset(seed=0)
        img = env.render()
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 5
        assert env._upside_down and np.array_equal(img, env._mw.render()[::-1, ::-1])
    finally:
        env.close()
    top = MetaworldInsertionEnv(render_mode="rgb_array", camera_name="topview", render_width=32, render_height=32)
    try:
        top.reset(seed=0)
        assert not top._upside_down and np.array_equal(top.render(), top._mw.render())
    finally:
        top.close()
    with pytest.raises(ValueError, match="camera_name"):
        MetaworldInsertionEnv(render_mode="rgb_array", camera_name="nope")
    with pytest.raises(ValueError, match="render_width"):
        MetaworldInsertionEnv(render_width=0)
    assert MetaworldInsertionEnv().render() is None
