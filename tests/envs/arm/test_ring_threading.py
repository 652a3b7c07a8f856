"""``ur5e_ring_threading``: the env contract, the registered id, the state layout and limits, the held ring, the
scene's 2 mm clearance, bumping either peg as a failure, success only when threaded, and the risk-sensitive
expert (success, the speed ratio near the pegs, noise ∝ speed, the HG-DAgger oracle); and its simulation version
``ur5e_ring_threading_sim`` (3.5.2: grasp first, 6-D action, the time limit the only failure)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.arm.grasp import WeldGrasp
from bdi_ppl.envs.arm.model import FINGER_STROKE, build_arm_spec
from bdi_ppl.envs.arm.ring_scene import (
    GOAL_RING,
    NEIGHBOUR_TOP,
    NEIGHBOUR_XY,
    PEG_RADIUS,
    RING_INNER,
    RING_OFFSET,
    SAFE_Z,
    SIM_GRASP_OFFSET,
    SIM_PEG_TOP,
    SIM_PEG_XY,
    SIM_RING_START,
    SIM_START_TCP,
    START_RING,
    TARGET_TOP,
    TARGET_XY,
    ring_clearance,
)
from bdi_ppl.envs.arm.ring_threading import (
    RingThreadingEnv,
    RingThreadingSimEnv,
    near_peg,
    near_sim,
    ring_from_state,
    sim_is_held,
)
from bdi_ppl.envs.arm.ring_threading_expert import RingThreadingExpert
from bdi_ppl.envs.arm.ring_threading_sim_expert import RingThreadingSimExpert
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.metrics import task_speed_ratio
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.testing import EnvContract, oracle_along_demonstration

NAME = "ur5e_ring_threading"


class TestRingThreadingContract(EnvContract):
    """The ring threading passes the package's env contract (the weld's relative pose replays)."""

    def make_env(self, **overrides: Any) -> RingThreadingEnv:
        return make_task(NAME, **overrides)


def test_registered_task_and_state_layout() -> None:
    spec = get_task(NAME)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert spec.env_id == "bdi_ppl/ur5e_ring_threading-v0" and inner.task_name == NAME
    assert env.observation_space.contains(obs) and info["termination"] is None and info["held"]
    assert obs.shape == (12,) and env.action_space.shape == (3,) and inner.max_steps == 200
    np.testing.assert_allclose(obs[:6], inner.joint_positions())
    np.testing.assert_allclose(obs[6:9], inner.tcp_position())
    np.testing.assert_allclose(obs[9:], [TARGET_XY[0], TARGET_XY[1], TARGET_TOP])
    assert spec.pos_dims == (6, 7, 8)
    rings = []
    for s in range(12):
        o, _ = inner.reset(seed=s)
        np.testing.assert_allclose(inner.ring_position(), ring_from_state(o), atol=1e-6)  # held at RING_OFFSET
        rings.append(inner.ring_position())
    rings = np.array(rings)
    assert np.all(np.abs(rings - START_RING) <= 0.02 + 1e-5) and np.all(np.ptp(rings, axis=0) > 0.015)


def test_bad_options_raise() -> None:
    with pytest.raises(ValueError, match="start_noise"):
        RingThreadingEnv(start_noise=0.05)
    with pytest.raises(ValueError, match="gripper"):
        RingThreadingEnv(gripper=True)
    with pytest.raises(ValueError, match="states"):
        ring_from_state(np.zeros(6))
    with pytest.raises(TypeError, match="RingThreadingEnv"):
        RingThreadingExpert(make_task("aperture"), np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(make_task(NAME), np.random.default_rng(0), fast_sped=0.1)
    env = RingThreadingEnv()
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="already held"):
        env.grasp.engage(env.data, 0)
    with pytest.raises(ValueError, match="object index"):
        WeldGrasp(env.model).engage(env.data, 3)
    for bad in (0.0, -0.001, 0.006, float("nan"), True):
        with pytest.raises(ValueError, match="clearance"):
            RingThreadingEnv(clearance=bad)


def _place_ring(env: RingThreadingEnv, ring: np.ndarray) -> tuple | None:
    """Put the arm (gripper open 5 mm) and the held ring at ``ring``; the contact, if any."""
    import mujoco

    from bdi_ppl.envs.arm.model import set_arm_pose

    set_arm_pose(env.model, env.data, env.arm_ik(ring - RING_OFFSET), opening=0.005)
    adr = env.model.jnt_qposadr[env.model.body_jntadr[env.ring_body]]
    env.data.qpos[adr:adr + 3] = ring
    mujoco.mj_forward(env.model, env.data)
    return env.current_collision()


def test_clearance_option_narrows_the_ring_and_the_expert_follows() -> None:
    """``clearance=0.001`` (the thesis's 2 mm read as diametral): the threaded ring is 1 mm from the peg and
    contact-free, 1.5 mm off-axis it touches the target peg; the expert's align_tol follows the clearance
    (0.75 ×: 1.5 mm at the default 2 mm, 0.75 mm at 1 mm) unless given; the default env is unchanged."""
    env = RingThreadingEnv(clearance=0.001)
    env.reset(seed=0, options={"noise": "none"})
    assert env.ring_inner == pytest.approx(PEG_RADIUS + 0.001)
    assert env.observation_space.shape == (12,)
    threaded = GOAL_RING.copy()
    assert float(ring_clearance(threaded, inner=env.ring_inner)) == pytest.approx(0.001)

    def place(ring: np.ndarray) -> tuple | None:
        return _place_ring(env, ring)

    assert place(threaded) is None
    hit = place(threaded + np.array([0.0, 0.0015, 0.0]))
    assert hit is not None and hit[1] == "obstacle_target_peg"
    rng = np.random.default_rng(0)
    assert make_expert(env, rng).config.align_tol == pytest.approx(0.00075)
    assert make_expert(env, rng, subject="subject_d").config.align_tol == pytest.approx(0.00075)
    assert make_expert(env, rng, align_tol=0.0009).config.align_tol == 0.0009
    assert make_expert(make_task(NAME), rng).config.align_tol == pytest.approx(0.0015)
    assert make_task(NAME, clearance=0.001).unwrapped.radial_clearance == 0.001  # a study's task_options


def test_ring_clearance_geometry() -> None:
    """2 mm radial clearance: the ring centred on the peg, below its top, is 2 mm from it and contact-free; 2.5 mm
    off-axis it touches the target peg (a collision); the analytic clearance says the same."""
    env = RingThreadingEnv()
    env.reset(seed=0, options={"noise": "none"})
    assert RING_INNER - PEG_RADIUS == pytest.approx(0.002)
    threaded = GOAL_RING.copy()
    assert float(ring_clearance(threaded)) == pytest.approx(0.002)
    assert float(ring_clearance(threaded + [0.0025, 0.0, 0.0])) == 0.0
    def place(ring: np.ndarray) -> tuple | None:
        return _place_ring(env, ring)

    assert place(threaded) is None
    hit = place(threaded + np.array([0.0, 0.0025, 0.0]))
    assert hit is not None and hit[1] == "obstacle_target_peg"
    hit = place(np.array([NEIGHBOUR_XY[0], NEIGHBOUR_XY[1] + 0.015, NEIGHBOUR_TOP - 0.02]))
    assert hit is not None and hit[1] == "obstacle_neighbour_peg"


def test_bumping_the_neighbour_fails() -> None:
    """Straight for the target at the start height (below the neighbour's top): the held ring hits the
    neighbouring peg and the episode ends as a collision."""
    env = RingThreadingEnv()
    env.reset(seed=0, options={"noise": "none"})
    for _ in range(env.max_steps):
        _, reward, term, trunc, info = env.step(np.array([0.0, -0.05, 0.0]))
        if term or trunc:
            break
    assert term and info["termination"] == "collision" and reward == -1.0
    assert info["contact"][1] == "obstacle_neighbour_peg"


def test_landing_on_the_peg_top_fails() -> None:
    """4 mm off the target's axis (more than the 2 mm clearance), descending: the ring lands on the peg's top, a
    collision, never a success."""
    env = RingThreadingEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = RingThreadingExpert(env, np.random.default_rng(0), noise_scale=0.0)
    ex.reset(obs)
    while env.ring_position()[2] > TARGET_TOP + 0.03:  # the expert brings it over the target peg
        obs, _, term, _, _ = env.step(ex.act(obs))
        assert not term
    assert np.linalg.norm(env.ring_position()[:2] - TARGET_XY) < 0.0005
    for _ in range(5):  # 4 mm sideways, then straight down
        env.step(np.array([0.016, 0.0, 0.0]))
    for _ in range(80):
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0, -0.02]))
        if term or trunc:
            break
    assert term and info["termination"] == "collision" and info["contact"][1] == "obstacle_target_peg"
    assert not info["is_success"]


@pytest.fixture(scope="module")
def expert_demos() -> Any:
    """20 seeded expert episodes; benchmarks/arm_experts.py measures 100."""
    env = make_task(NAME)
    return collect(env, make_expert(env, np.random.default_rng(0)), 20, np.random.default_rng(1))


def test_expert_succeeds(expert_demos) -> None:
    assert expert_demos.success.mean() == 1.0  # measured 100/100 (docs/tasks/)
    assert max(e["length"] for e in expert_demos.metadata["episodes"]) < 200


def test_expert_is_slow_near_the_pegs(expert_demos) -> None:
    assert task_speed_ratio(expert_demos, NAME) <= 0.3
    ring, ring_next = ring_from_state(expert_demos.states), ring_from_state(expert_demos.next_states)
    np.testing.assert_allclose(expert_demos.speeds, np.sum((ring_next - ring) ** 2, axis=1), rtol=1e-9, atol=1e-15)
    ends = ring_from_state(np.array([expert_demos.next_states[expert_demos.episode == e][-1]
                                     for e in range(expert_demos.num_episodes)]))
    assert np.all(np.linalg.norm(ends[:, :2] - TARGET_XY, axis=1) < 0.002)  # over the target peg
    assert np.all(ends[:, 2] <= TARGET_TOP - 0.03)


def test_motor_noise_grows_with_speed() -> None:
    env = RingThreadingEnv()
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = RingThreadingExpert(env, np.random.default_rng(0))
    ex.reset(obs)
    s_fast = obs.copy()
    s_fast[6:9] = np.array([-0.5, 0.03, SAFE_Z]) - RING_OFFSET  # over the neighbour, 3.5 cm above it
    s_slow = obs.copy()
    s_slow[6:9] = GOAL_RING + np.array([0.0, 0.0, 0.02]) - RING_OFFSET  # on the target peg
    kappa = ex.config.noise_scale
    for state in (s_fast, s_slow):
        u = ex.nominal_action(state)
        noise = np.array([ex.act(state) for _ in range(400)]) - u
        assert abs(noise.std() / (kappa * np.linalg.norm(u)) - 1.0) < 0.15
    assert ex.speed(s_fast) / ex.speed(s_slow) > 4


def test_oracle_quiet_on_the_path_and_alarmed_near_a_peg() -> None:
    env = RingThreadingEnv()
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    state = obs.copy()
    ex.reset(obs)
    state[6:9] = np.array([TARGET_XY[0] + 0.004, TARGET_XY[1], TARGET_TOP + 0.007]) - RING_OFFSET  # 4 mm off, above
    assert ex.would_intervene(state)
    ex.reset(obs)
    state[6:9] = np.array([-0.3, 0.2, 0.3]) - RING_OFFSET  # far off the path
    assert ex.would_intervene(state)


def test_near_hook() -> None:
    on_peg, high = np.zeros((2, 12))
    on_peg[6:9] = GOAL_RING - RING_OFFSET
    high[6:9] = np.array([-0.5, -0.06, 0.3]) - RING_OFFSET
    assert near_peg(NAME, np.array([on_peg, high])).tolist() == [True, False]


# ------------------------------------------------------------------------------------ ur5e_ring_threading_sim (3.5.2)
SIM = "ur5e_ring_threading_sim"


class TestRingThreadingSimContract(EnvContract):
    """The simulation version (grasp first, 6-D action) passes the env contract (the grasp state replays)."""

    def make_env(self, **overrides: Any) -> RingThreadingSimEnv:
        return make_task(SIM, **overrides)


def test_sim_registered_task_and_state_layout() -> None:
    spec = get_task(SIM)
    env = gym.make(spec.env_id)
    obs, info = env.reset(seed=0)
    inner = env.unwrapped
    assert spec.env_id == "bdi_ppl/ur5e_ring_threading_sim-v0" and inner.task_name == SIM
    assert env.observation_space.contains(obs) and not info["held"]
    assert obs.shape == (16,) and env.action_space.shape == (6,) and inner.max_steps == 200
    np.testing.assert_allclose(env.action_space.high, [0.2, 0.2, 0.2, 1.0, 1.0, 1.0])
    assert inner.rot_axes == (1, 2) and inner.has_gripper and spec.pos_dims == (6, 7, 8)
    np.testing.assert_allclose(obs[6:9], inner.tcp_position())
    assert obs[9] == pytest.approx(inner.gripper_opening()) and obs[9] > 0.04  # open at the start
    np.testing.assert_allclose(obs[10:13], inner.ring_position())
    np.testing.assert_allclose(obs[13:], [SIM_PEG_XY[0], SIM_PEG_XY[1], SIM_PEG_TOP])
    rings, tcps = [], []
    for s in range(12):
        inner.reset(seed=s)
        rings.append(inner.ring_position())
        tcps.append(inner.tcp_position())
    rings, tcps = np.array(rings), np.array(tcps)
    assert np.all(np.abs(rings[:, :2] - SIM_RING_START[:2]) <= 0.03) and np.all(np.ptp(rings[:, :2], axis=0) > 0.02)
    np.testing.assert_allclose(rings[:, 2], SIM_RING_START[2], atol=5e-4)  # lying on the table
    assert np.all(np.abs(tcps - SIM_START_TCP) <= 0.02 + 1e-5)
    with pytest.raises(ValueError, match="ring_noise"):
        RingThreadingSimEnv(ring_noise=0.1)
    with pytest.raises(TypeError, match="RingThreadingSimEnv"):
        RingThreadingSimExpert(make_task(NAME), np.random.default_rng(0))


def test_sim_grasp_engages_on_the_tab_and_contacts_are_not_failures() -> None:
    """Closing the fingers at the grasp point welds the ring (it then lifts with the tcp); closing in the air grasps
    nothing; pushing the ring around the table or onto the peg is physics, not a failure (time limit only)."""
    env = RingThreadingSimEnv()
    env.reset(seed=0, options={"noise": "none"})
    for _ in range(12):  # closing in the air: nothing held
        _, _, _, _, info = env.step(np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    assert not info["held"]
    env.reset(seed=0, options={"noise": "none"})
    ring0 = env.ring_position()
    for _ in range(80):  # down beside the ring and through it: contacts, no termination
        _, _, term, _, info = env.step(np.r_[0.0, -0.03, -0.05, 0.0, 0.0, -1.0])
        assert not term and info["termination"] is None
    assert np.linalg.norm(env.ring_position() - ring0) > 0.005  # the gripper pushed the ring
    obs, _ = env.reset(seed=0, options={"noise": "none"})
    ex = RingThreadingSimExpert(env, np.random.default_rng(0), noise_scale=0.0)
    ex.reset(obs)
    for _ in range(120):
        obs, _, term, _, info = env.step(ex.act(obs))
        if info["held"]:
            break
    assert info["held"] and sim_is_held(obs)
    z0 = env.ring_position()[2]
    for _ in range(10):
        obs, _, _, _, info = env.step(np.r_[0.0, 0.0, 0.1, 0.0, 0.0, 1.0])
    assert env.ring_position()[2] > z0 + 0.04 and info["held"]


#: the lying ring's resting centre height (m) on its segments', arm's and tab's own 72 floor contacts, measured before
#: the floor proxy (0.0049979: 2 µm into the floor); on the proxy alone, without ``_PROXY_SINK``, it was 4.948 mm
SIM_RING_REST_Z = 0.0049979


def test_sim_ring_rests_on_its_floor_proxy() -> None:
    """The lying ring meets the floor only through the massless cylinder ``ring_floor_proxy`` (≤ 4 contacts, not
    72): the ring's mass and inertia are those compiled without the proxy, it rests at the height it had (± 2 µm;
    the plain cylinder, without ``_PROXY_SINK``, rested 50 µm lower), and the contact bits leave every other pair as
    MuJoCo's defaults (every geom 1 / 1) had it — the segments, arm and tab against the peg, the fingers and the
    arm, the floor against everything but the ring's real geoms."""
    env = RingThreadingSimEnv()
    m, d = env.model, env.data
    proxy, floor, peg = m.geom("ring_floor_proxy").id, m.geom("floor").id, m.geom("peg").id
    ring = [g for g in np.flatnonzero(m.geom_bodyid == env.ring_body).tolist() if g != proxy]
    others = [g for g in range(m.ngeom) if m.geom_bodyid[g] != env.ring_body]
    spec = build_arm_spec()
    env.build_scene(spec)
    assert spec.geom("ring_floor_proxy").mass == 0.0
    spec.geom("ring_floor_proxy").delete()
    bare = spec.compile()
    assert m.body_mass[env.ring_body] == pytest.approx(0.095)  # 16 segments of 5 g, the arm 5 g, the tab 10 g
    for key in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        assert np.array_equal(getattr(m, key)[env.ring_body], getattr(bare, key)[bare.body("ring").id]), key

    def collide(a: int, b: int) -> bool:  # MuJoCo's contype/conaffinity test
        return bool(m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a])

    assert all(m.geom_contype[g] == m.geom_conaffinity[g] == 1 for g in others if g != floor)  # the defaults
    assert [g for g in range(m.ngeom) if collide(proxy, g)] == [floor]
    assert len(ring) == 18 and not any(collide(g, floor) for g in ring)
    assert all(collide(g, o) for g in ring for o in others if o != floor)  # the peg, the fingers, the arm links
    assert all(collide(floor, o) for o in others if o != floor)  # nothing else lost its floor
    tab = m.geom("ring_tab").id
    assert collide(ring[0], peg) and collide(tab, m.geom("finger_left").id) and collide(tab, m.geom("finger_right").id)
    for seed, noise in ((0, "none"), (3, "train")):
        env.reset(seed=seed, options={"noise": noise})
        most = 0
        for _ in range(40):  # the open gripper 12 cm above: the ring settles on the floor
            env.step(np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
            pairs = {tuple(sorted((int(a), int(b)))) for a, b in d.contact.geom[:d.ncon]}
            assert pairs == {tuple(sorted((floor, proxy)))}
            most = max(most, d.ncon)
        assert 1 <= most <= 4
        assert env.ring_position()[2] == pytest.approx(SIM_RING_REST_Z, abs=2e-6)


@pytest.fixture(scope="module")
def sim_demos() -> Any:
    """20 seeded expert episodes of the simulation version; benchmarks/arm_experts.py measures 100."""
    env = make_task(SIM)
    return collect(env, make_expert(env, np.random.default_rng(0)), 20, np.random.default_rng(1))


def test_sim_expert_succeeds_and_is_slow_in_both_precision_phases(sim_demos) -> None:
    assert sim_demos.success.mean() == 1.0  # measured 100/100 (docs/tasks/)
    assert max(e["length"] for e in sim_demos.metadata["episodes"]) < 200
    assert task_speed_ratio(sim_demos, SIM) <= 0.3
    near = near_sim(SIM, sim_demos.states)
    held = sim_is_held(sim_demos.states)
    assert (near & held).any() and (near & ~held).any()  # both precision phases are visited
    assert np.all(sim_demos.actions[:, 3:5] == 0.0)  # no rotation needed
    assert set(np.unique(sim_demos.actions[:, 5])) == {-1.0, 1.0}


def test_sim_oracle() -> None:
    env = RingThreadingSimEnv()
    ex = make_expert(env, np.random.default_rng(0))
    flags, term, _ = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    obs, _ = env.reset(seed=5)
    s = obs.copy()
    s[6:9] = s[10:13] + SIM_GRASP_OFFSET + np.array([0.0, 0.012, 0.01])  # above the tab, 12 mm off its column
    assert ex.would_intervene(s)
    s[6:9] = np.array([0.2, 0.5, 0.5])
    assert ex.would_intervene(s)


def test_sim_oracle_takes_over_off_the_path_and_when_closing_on_nothing_with_hysteresis() -> None:
    """3.5: the algorithmic expert's intervention timing "prevent[s] failure": it takes over where the fingers close
    short of the tab or the tcp strays from the path to it, and hands back only once it is clearly back on course."""
    env = RingThreadingSimEnv()
    ex = make_expert(env, np.random.default_rng(0))
    obs, _ = env.reset(seed=5)
    ex.reset(obs)
    start, pre, g = ex.grasp_path(obs)
    np.testing.assert_allclose(start, obs[6:9])
    np.testing.assert_allclose(g, obs[10:13] + SIM_GRASP_OFFSET)
    np.testing.assert_allclose(ex.nominal_path, [start, pre, g])
    s = obs.copy()
    s[6:9] = pre + np.array([0.0, 0.0, 0.007])  # on the column, 7 mm above the pre-grasp point
    assert not ex.would_intervene(s)
    s[9] = FINGER_STROKE - 0.01  # the fingers closing there: on nothing
    assert ex.would_intervene(s)
    s[9] = FINGER_STROKE - 0.0005  # open again (within 1 mm)
    assert not ex.would_intervene(s)
    at_g = obs.copy()
    at_g[6:9], at_g[9] = g + np.array([0.0, 0.0, 0.0015]), 0.02  # closing at the grasp point: the expert's own grasp
    assert not ex.would_intervene(at_g)
    short = at_g.copy()
    short[6:9] = g + np.array([0.0, 0.002, 0.002])  # 2.8 mm off it, the fingers half shut: hovering short of the tab
    assert ex.would_intervene(short)
    open_again = short.copy()
    open_again[9] = FINGER_STROKE
    assert ex.would_intervene(open_again)  # having stepped in there, it completes the grasp
    assert ex.would_intervene(at_g)
    ex.reset(obs)
    mid = 0.5 * (start + pre)
    s = obs.copy()
    s[6:9] = mid + np.array([0.0, 0.04, 0.0])  # 4 cm off the path (max_deviation 3 cm)
    assert ex.would_intervene(s)
    s[6:9] = mid + np.array([0.0, 0.02, 0.0])  # 2 cm: fine for a robot in control ...
    assert ex.would_intervene(s)  # ... but not yet back for the expert in control (hysteresis: 1.5 cm)
    s[6:9] = mid + np.array([0.0, 0.01, 0.0])
    assert not ex.would_intervene(s)
    assert not ex.would_intervene(s.copy() + np.r_[np.zeros(6), 0.0, 0.02, 0.0, np.zeros(7)])  # 2 cm, not in control
    ex.reset(obs)
    assert not ex._intervening


def test_sim_oracle_takes_over_a_stall_before_the_grasp_and_completes_the_grasp() -> None:
    """A policy that comes to rest short of the tab with the fingers open would time out: after ``stall_steps``
    steps with less than ``stall_distance`` of motion the oracle steps in, and (within 2 cm) keeps control until
    the ring is held. Motion of more than 1 mm over 5 steps, or closing fingers at the grasp point, is no stall."""
    env = RingThreadingSimEnv()
    ex = make_expert(env, np.random.default_rng(0))
    obs, _ = env.reset(seed=5)
    ex.reset(obs)
    g = ex.grasp_path(obs)[-1]
    rest = obs.copy()
    rest[6:9] = g + np.array([0.0, 0.0, 0.004])  # 4 mm above the grasp point, on the column, fingers open
    assert [ex.would_intervene(rest) for _ in range(6)] == [False] * 5 + [True]
    assert ex.would_intervene(rest + np.r_[np.zeros(8), 0.002, np.zeros(7)])  # moving again: it completes the grasp
    ex.reset(obs)
    creeping = [rest + np.r_[np.zeros(8), 0.00025 * k, np.zeros(7)] for k in range(8)]  # 1.25 mm per 5 steps
    assert not any(ex.would_intervene(s) for s in creeping)
    ex.reset(obs)
    closing = rest.copy()
    closing[6:9], closing[9] = g + np.array([0.0, 0.0, 0.0015]), 0.03  # the expert's own grasp: at rest, closing
    assert not any(ex.would_intervene(closing) for _ in range(8))
    with pytest.raises(ValueError, match="stall_steps"):
        make_expert(env, np.random.default_rng(0), stall_steps=0)
