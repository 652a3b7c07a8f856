"""The risk-sensitive waypoint experts (bdi_ppl/envs/experts.py): success, the speed–accuracy
trade-off, multi-modal route choice, recovery and the HG-DAgger oracle."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.data import Demonstrations
from bdi_ppl.envs import TASK_NAMES, get_layout, make_task
from bdi_ppl.envs.experts import WaypointExpert, make_expert
from bdi_ppl.envs.metrics import episode_stats
from bdi_ppl.envs.rollout import collect, run_episode
from bdi_ppl.protocols import Expert

N_EPISODES = 200  # seeded, from the perturbed (train-noise) starts


@pytest.fixture(scope="module", params=TASK_NAMES)
def rollouts(request: pytest.FixtureRequest) -> tuple[str, Demonstrations]:
    env = make_task(request.param)
    expert = make_expert(env, np.random.default_rng(1000))
    return request.param, collect(env, expert, N_EPISODES, np.random.default_rng(2000))


def test_expert_succeeds_at_least_99_percent(rollouts: tuple[str, Demonstrations]) -> None:
    name, demos = rollouts
    assert demos.num_episodes == N_EPISODES
    assert demos.success.mean() >= 0.99, f"{name}: {demos.success.mean():.3f}"


def test_expert_slows_down_near_apertures(rollouts: tuple[str, Demonstrations]) -> None:
    name, demos = rollouts
    stats = episode_stats(demos, get_layout(name))
    assert stats["speed_ratio"] <= 0.30, f"{name}: {stats}"


def test_expert_is_an_expert() -> None:
    ex = make_expert("aperture", np.random.default_rng(0))
    assert isinstance(ex, Expert) and isinstance(ex, WaypointExpert)


def test_routes_alternate_and_random_is_seeded() -> None:
    env = make_task("wall_complex")
    ex = make_expert(env, np.random.default_rng(0), route_choice="alternate")
    obs, _ = env.reset(seed=0)
    chosen = []
    for _ in range(8):
        ex.reset(obs)
        chosen.append(ex.route_index)
    assert chosen == [0, 1, 2, 3, 0, 1, 2, 3]
    picks = []
    for _ in range(2):
        rnd = make_expert(env, np.random.default_rng(5), route_choice="random")
        seq = []
        for _ in range(20):
            rnd.reset(obs)
            seq.append(rnd.route_index)
        picks.append(seq)
    assert picks[0] == picks[1] and len(set(picks[0])) == 4
    with pytest.raises(ValueError, match="route_choice"):
        make_expert(env, np.random.default_rng(0), route_choice="greedy")


def test_demonstrations_are_multimodal_on_the_wide_task() -> None:
    env = make_task("wall_wide")
    ex = make_expert(env, np.random.default_rng(0))
    demos = collect(env, ex, 4, np.random.default_rng(1))
    first = np.array([demos.actions[demos.episode == e][5] for e in range(4)])
    # from (nearly) the same start the x-action points left, then right, alternately
    assert np.all(np.sign(first[:, 0]) == [-1, 1, -1, 1])


def test_expert_is_deterministic_given_its_generator() -> None:
    env = make_task("aperture")
    a = run_episode(env, make_expert(env, np.random.default_rng(3)), seed=9)[0]
    b = run_episode(env, make_expert(env, np.random.default_rng(3)), seed=9)[0]
    c = run_episode(env, make_expert(env, np.random.default_rng(4)), seed=9)[0]
    assert a == b
    assert not np.array_equal(a.actions[:10], c.actions[:10])


def test_motor_noise_grows_with_speed() -> None:
    ex = make_expert("wall_wide", np.random.default_rng(0))
    ex.reset(np.array([15.0, 17.0]))
    fast, slow = np.array([15.0, 17.0]), np.array([7.5, 11.4])
    assert ex.speed(fast) == pytest.approx(ex.config.fast_speed)
    assert ex.speed(slow) == pytest.approx(ex.config.slow_speed)
    spread = [np.std([ex.act(s) - ex.nominal_action(s) for _ in range(400)]) for s in (fast, slow)]
    assert spread[0] == pytest.approx(ex.config.noise_scale * ex.config.fast_speed, rel=0.15)
    assert spread[1] == pytest.approx(ex.config.noise_scale * ex.config.slow_speed, rel=0.15)
    quiet = make_expert("wall_wide", np.random.default_rng(0), noise_scale=0.0)
    quiet.reset(fast)
    assert np.array_equal(quiet.act(fast), quiet.nominal_action(fast))


def test_velocity_feedback_tracks_the_desired_velocity_through_inertia() -> None:
    """g = 1: each executed velocity is the desired one (when the command stays within bounds)."""
    env = make_task("aperture", inertia_alpha=0.25)
    ex = make_expert(env, np.random.default_rng(0), velocity_gain=1.0, noise_scale=0.0)
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex.reset(obs)
    tracked = 0
    for _ in range(60):
        desired, u = ex.nominal_action(obs), ex.act(obs)
        obs, *_ = env.step(u)
        if np.all(np.abs(env.velocity - desired) < 1e-12):
            tracked += 1
        elif np.all(np.abs(u) < env.layout.max_action):
            raise AssertionError(f"unclipped command {u} did not reach the desired velocity {desired}")
    assert tracked >= 40  # the first steps are clipped while the agent speeds up from rest


def test_velocity_feedback_is_neutral_without_inertia_and_off_by_default() -> None:
    env = make_task("aperture")
    a = run_episode(env, make_expert(env, np.random.default_rng(3)), seed=9)[0]
    b = run_episode(env, make_expert(env, np.random.default_rng(3), velocity_gain=1.0), seed=9)[0]
    np.testing.assert_allclose(a.actions, b.actions, atol=1e-12)
    assert make_expert("aperture", np.random.default_rng(0)).config.velocity_gain == 0.0


def test_velocity_feedback_lets_the_expert_handle_strong_inertia() -> None:
    """A position-only command overshoots with α = 0.15; seeing the motion, the expert succeeds."""
    env = make_task("aperture", inertia_alpha=0.15)
    rng = np.random.default_rng(0)
    blind = collect(env, make_expert(env, np.random.default_rng(1)), 20, rng, noise="test")
    seeing = collect(env, make_expert(env, np.random.default_rng(1), velocity_gain=1.0), 20, rng, noise="test")
    assert seeing.success.mean() == 1.0 and blind.success.mean() < 0.5


def test_velocity_estimate_ignores_jumps_between_unrelated_queries() -> None:
    env = make_task("aperture", inertia_alpha=0.5)
    ex = make_expert(env, np.random.default_rng(0), velocity_gain=1.0, noise_scale=0.0)
    ex.reset(np.array([5.0, 19.5]))
    far = np.array([16.0, 16.0])  # 11 cm away: not one step's motion, so taken as at rest
    np.testing.assert_allclose(ex.act(far), np.clip(2.0 * ex.nominal_action(far), -1, 1))


@pytest.mark.parametrize("name, state, route", [
    ("wall_wide", (11.0, 13.5), 0),       # pushed 3.5 cm sideways towards the middle wall
    ("wall_wide", (27.0, 12.5), 1),       # off to the far right, just above the wall
    ("wall_complex", (14.0, 14.0), 0),    # between the layers, far from route 0's lower gap
    ("wall_complex", (7.9, 19.6), 1),     # above the left upper gap but committed to the 2nd route
    ("aperture", (9.0, 14.0), 0),         # below the first gap, near the vertical wall
    ("aperture", (16.0, 16.0), 0),        # in the second room, off the nominal path
])
def test_expert_recovers_from_a_displaced_state(name: str, state: tuple[float, float], route: int) -> None:
    env = make_task(name)
    ex = make_expert(env, np.random.default_rng(0), route=route)
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex.reset(obs)  # nominal route from the start ...
    obs = env.reset_to({"position": np.array(state), "velocity": np.zeros(2), "step": 0})  # ... then displaced
    crossed = set()
    for _ in range(env.layout.max_steps):
        obs, _, term, trunc, info = env.step(ex.act(obs))
        for i, ap in enumerate(env.layout.apertures):
            if ap.box.contains(obs):
                crossed.add(i)
        if term or trunc:
            break
    assert info["termination"] == "success", info
    lay = env.layout
    chosen = set(lay.routes[route])
    still_ahead = {i for i in chosen if lay.apertures[i].direction * (state[lay.apertures[i].axis]
                   - lay.apertures[i].box.center[lay.apertures[i].axis]) < 0}
    assert still_ahead <= crossed and crossed <= chosen


def test_would_intervene_rule() -> None:
    lay = get_layout("wall_complex")
    ex = make_expert(lay, np.random.default_rng(0), route=0)
    s0 = np.asarray(lay.start, dtype=np.float64)
    ex.reset(s0)
    assert not ex.would_intervene(s0)
    assert ex.would_intervene(s0 + np.array([3.0, 0.0]))  # far off the nominal path
    ap = lay.apertures[0]
    centre = np.array(ap.center)
    assert not ex.would_intervene(centre)  # on the centre line: 0.25 cm clearance
    assert ex.would_intervene(centre + np.array([0.2, 0.0]))  # 0.05 cm from the aperture side
    assert ex.path_deviation(ex.nominal_path[2]) == pytest.approx(0.0)


def test_bad_inputs() -> None:
    with pytest.raises(TypeError, match="rng"):
        WaypointExpert("aperture", 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert("aperture", np.random.default_rng(0), gain=2.0)
    with pytest.raises(ValueError, match="state"):
        make_expert("aperture", np.random.default_rng(0)).act(np.zeros(3))
    with pytest.raises(TypeError, match="task"):
        make_expert(3.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="route"):
        make_expert("wall_wide", np.random.default_rng(0), route=7)
    with pytest.raises(ValueError, match="velocity_gain"):
        make_expert("aperture", np.random.default_rng(0), velocity_gain=1.5)


def test_would_intervene_uses_heading_and_hysteresis() -> None:
    lay = get_layout("wall_wide")
    # heading alone (path deviation switched off): 0.15 cm of the footprint overhangs the wall
    # beside the left gap; the footprint is 1.3 cm above the wall top
    ex = make_expert(lay, np.random.default_rng(0), route=0, max_deviation=100.0)
    ex.reset(np.array([7.5, 16.0]))
    assert not ex.would_intervene(np.array([9.6, 12.5]))
    assert not ex.would_intervene(np.array([9.6, 12.45]))  # slow: Δ/α = 0.1 cm down, still clear
    assert ex.would_intervene(np.array([9.6, 11.85]))  # fast: Δ/α = 1.2 cm down reaches the wall
    # hysteresis: the nominal path is the vertical line x = 7.5 (max_deviation = 1 cm)
    ex = make_expert(lay, np.random.default_rng(0), route=0)
    ex.reset(np.array([7.5, 16.0]))
    assert not ex.would_intervene(np.array([8.2, 13.0]))  # 0.7 cm off: fine
    ex.reset(np.array([7.5, 16.0]))
    assert ex.would_intervene(np.array([8.8, 13.0]))  # 1.3 cm off: take over
    assert ex.would_intervene(np.array([8.2, 13.0]))  # 0.7 cm: not risky, but not back within 0.5
    assert not ex.would_intervene(np.array([7.9, 13.0]))  # 0.4 cm: hand back


@pytest.mark.parametrize("name", TASK_NAMES)
def test_oracle_gate_rescues_a_naive_robot(name: str) -> None:
    """HG-DAgger's expert intervenes in time (section 3.5): a goal-seeking robot that would crash
    on its own succeeds under the oracle gate."""
    from bdi_ppl.envs.wrappers import Intervention

    class Seeker:
        def reset(self, rng=None) -> None: ...

        def act(self, s: np.ndarray) -> np.ndarray:
            d = np.asarray(env.layout.goal) - s[:2]
            return ex.config.fast_speed * d / np.linalg.norm(d)

        def predict(self, states):
            raise NotImplementedError

    class Oracle:
        def reset(self) -> None: ...

        def __call__(self, s: np.ndarray) -> bool:
            return ex.would_intervene(s)

    env = make_task(name)
    ex = make_expert(env, np.random.default_rng(0))
    alone = [run_episode(env, Seeker(), seed=s)[1]["success"] for s in range(5)]
    meta = Intervention(env, Seeker(), ex, Oracle(), np.random.default_rng(1))
    runs = [run_episode(meta, None, seed=s) for s in range(30)]
    assert not any(alone)
    assert np.mean([r[1]["success"] for r in runs]) >= 0.95
    modes = np.concatenate([r[0].expert_mode for r in runs])
    assert 0.05 < modes.mean() < 0.95  # both modes are used
