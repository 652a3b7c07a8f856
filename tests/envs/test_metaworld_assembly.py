"""Metaworld ``assembly-v3`` (a ring onto a peg) behind the package's contract: the env contract, the state layout
against metaworld, the 9 mm clearance, contact with the peg as a failure, and the risk-sensitive expert (success,
the speed ratio near the peg, noise ∝ speed, the HG-DAgger oracle)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import get_task, make_task
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.metaworld_assembly import (
    DEFAULT_CLEARANCE,
    NARROW_PEG_RADIUS,
    NOMINAL_TASK,
    PEG_RADIUS,
    RANDOM_RING_RANGE,
    RING_INNER_RADIUS,
    STATE_DIM,
    AssemblyExpert,
    AssemblyExpertConfig,
    MetaworldAssemblyEnv,
    near_peg,
    ring_offset,
)
from bdi_ppl.envs.metrics import task_speed_ratio
from bdi_ppl.envs.rollout import collect
from bdi_ppl.envs.testing import EnvContract, oracle_along_demonstration

NAME = "assembly"


class TestAssemblyContract(EnvContract):
    """The env contract; metaworld's replay matches the *original* continuation to ~1e-9, not bit for bit (solver
    internals outside MuJoCo's state, as for ``peg_insert_side``), so that one check is relaxed."""

    replay_atol = 1e-9

    def make_env(self, **overrides: Any) -> MetaworldAssemblyEnv:
        return make_task(NAME, **overrides)


@pytest.fixture(scope="module")
def env() -> MetaworldAssemblyEnv:
    e = MetaworldAssemblyEnv()
    yield e
    e.close()


def test_registered_task_and_state_layout(env: MetaworldAssemblyEnv) -> None:
    spec = get_task(NAME)
    assert spec.env_id == "bdi_ppl/assembly-v0" and spec.pos_dims == (0, 1, 2)
    wrapped = gym.make(spec.env_id)
    obs, info = wrapped.reset(seed=0)
    assert wrapped.unwrapped.task_name == NAME and obs.shape == (STATE_DIM,) and obs.dtype == np.float64
    assert wrapped.observation_space.contains(obs) and info["termination"] is None
    obs, _ = env.reset(seed=1)
    nxt, *_ = env.step(np.array([0.3, -0.3, 0.3, -1.0]))
    full, mw = env.full_observation(), env._mw
    np.testing.assert_array_equal(nxt[0:3], full[0:3])  # hand
    np.testing.assert_array_equal(nxt[4:7], full[4:7])  # the handle (metaworld's object position)
    np.testing.assert_allclose(nxt[7:10], mw.data.site("RoundNut").xpos)  # the ring's centre
    np.testing.assert_array_equal(nxt[10:13], full[36:39])  # the peg's top
    np.testing.assert_allclose(nxt[10:13], mw.data.body("peg").xpos + [0.0, 0.0, 0.05], atol=1e-9)  # its top
    assert np.linalg.norm(nxt[4:7] - nxt[7:10]) == pytest.approx(0.13, abs=1e-3)  # the handle is 13 cm out
    env.reset(seed=0, options={"noise": "none"})
    np.testing.assert_array_equal(env.task, NOMINAL_TASK)


def test_clearance_geometry(env: MetaworldAssemblyEnv) -> None:
    """The ring's 8 collision capsules (radius 1.9 cm, tangential) sit 4.8 cm (on the axes) and 5.1 cm (diagonal) from
    its centre: the hole's smallest radius is 2.9 cm, 9 mm around the 2 cm peg."""
    m = env._mw.model
    ring = m.body("asmbly_peg").id  # the ring's geoms (a child body of RoundNut, at its frame)
    caps = [g for g in np.flatnonzero(m.geom_bodyid == ring) if m.geom_type[g] == 3]  # mjGEOM_CAPSULE
    assert len(caps) == 8
    np.testing.assert_allclose(m.geom_size[caps][:, 0], 0.019)
    inner = np.linalg.norm(m.geom_pos[caps][:, :2], axis=1) - m.geom_size[caps][:, 0]
    assert inner.min() == pytest.approx(RING_INNER_RADIUS) and inner.max() < 0.033
    peg = np.flatnonzero(m.geom_bodyid == m.body("peg").id)
    assert m.geom_size[peg[0]][0] == pytest.approx(PEG_RADIUS)
    assert RING_INNER_RADIUS - PEG_RADIUS == pytest.approx(0.009)


def test_bad_input_raises(env: MetaworldAssemblyEnv) -> None:
    with pytest.raises(ValueError, match="noise"):
        env.reset(options={"noise": "loud"})
    with pytest.raises(ValueError, match="task"):
        env.reset(options={"task": [0.0, 0.6, 0.02, 0.0, 0.62, 0.1]})  # peg on the ring
    with pytest.raises(ValueError, match="state"):
        ring_offset(np.zeros(10))
    with pytest.raises(ValueError, match="unknown expert option"):
        make_expert(env, np.random.default_rng(0), slow_factr=0.2)
    with pytest.raises(TypeError, match="AssemblyExpertConfig"):
        make_expert(env, np.random.default_rng(0), config=object())
    with pytest.raises(ValueError, match="slow_factor"):
        AssemblyExpertConfig(slow_factor=0.0)
    with pytest.raises(ValueError, match="state"):
        AssemblyExpert(np.random.default_rng(0)).act(np.zeros(10))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3))


def _over_the_peg(env: MetaworldAssemblyEnv, seed: int) -> np.ndarray:
    """Run the noise-free expert until the lifted ring is 2.5 cm above the peg's top, centred over it."""
    ex = AssemblyExpert(np.random.default_rng(0), AssemblyExpertConfig(noise_scale=0.0))
    obs, _ = env.reset(seed=seed)
    for _ in range(env.max_steps):
        off = ring_offset(obs)
        if np.linalg.norm(off[:2]) < 0.001 and off[2] < 0.025:
            return obs
        obs, _, term, _, _ = env.step(ex.act(obs))
        assert not term
    raise AssertionError("the expert never brought the ring over the peg")


def test_landing_on_the_peg_fails_by_contact(env: MetaworldAssemblyEnv) -> None:
    """1.5 cm off the peg's axis (more than the 9 mm clearance), lowered: the ring lands on the peg's top — a
    collision (terminated, reward −1, the contact named), never a success."""
    obs = _over_the_peg(env, seed=3)
    for _ in range(6):
        obs, *_ = env.step(np.array([0.5, 0.0, 0.0, 0.6]))  # along +x
    assert np.linalg.norm(ring_offset(obs)[:2]) > 0.012
    for _ in range(40):
        obs, reward, term, trunc, info = env.step(np.array([0.0, 0.0, -0.3, 0.6]))
        if term or trunc:
            break
    assert term and info["termination"] == "collision" and reward == -1.0 and not info["is_success"]
    assert info["contact"] is not None


def test_centred_descent_succeeds_without_contact(env: MetaworldAssemblyEnv) -> None:
    obs = _over_the_peg(env, seed=3)
    for _ in range(40):
        obs, reward, term, trunc, info = env.step(np.array([0.0, 0.0, -0.3, 0.6]))
        if term or trunc:
            break
    assert term and info["termination"] == "success" and info["contact"] is None and ring_offset(obs)[2] < 0


@pytest.fixture(scope="module")
def expert_demos() -> Any:
    """20 seeded expert episodes; benchmarks/arm_experts.py --tasks assembly measures 100."""
    e = make_task(NAME)
    return collect(e, make_expert(e, np.random.default_rng(0)), 20, np.random.default_rng(1))


def test_expert_succeeds_and_is_slow_near_the_peg(expert_demos) -> None:
    assert expert_demos.success.mean() == 1.0  # measured 100/100 (docs/tasks/)
    assert task_speed_ratio(expert_demos, NAME) <= 0.3
    hand, hand_next = expert_demos.states[:, :3], expert_demos.next_states[:, :3]
    np.testing.assert_allclose(expert_demos.speeds, np.sum((hand_next - hand) ** 2, axis=1), rtol=1e-9, atol=1e-15)


def test_motor_noise_grows_with_speed(env: MetaworldAssemblyEnv) -> None:
    far, _ = env.reset(seed=0)
    near = _over_the_peg(env, seed=0)
    ex = AssemblyExpert(np.random.default_rng(0))
    kappa = ex.config.noise_scale
    for state in (far, near):
        u = ex.nominal_action(state)[:3]
        noise = np.array([ex.act(state)[:3] for _ in range(400)]) - u
        assert abs(noise.std() / (kappa * np.linalg.norm(u)) - 1.0) < 0.15
    assert ex.speed_factor(far) == 1.0 and ex.speed_factor(near) == pytest.approx(0.2)


def test_oracle(env: MetaworldAssemblyEnv) -> None:
    ex = AssemblyExpert(np.random.default_rng(0))
    flags, term, obs = oracle_along_demonstration(env, ex, seed=5)
    assert term and not any(flags)
    s = obs.copy()
    s[7:10] = s[10:13] + [0.01, 0.0, 0.02]  # 1 cm off the axis, 2 cm above the top
    assert ex.would_intervene(s)
    s[7:10] = s[10:13] + [0.002, 0.0, 0.02]  # aligned
    assert not ex.would_intervene(s)


def test_near_hook() -> None:
    s = np.zeros((2, STATE_DIM))
    s[:, 10:13] = [0.0, 0.8, 0.1]
    s[0, 7:10] = [0.0, 0.8, 0.12]
    s[1, 7:10] = [0.0, 0.6, 0.02]
    assert near_peg(NAME, s).tolist() == [True, False]


def test_assembly_v1_draws_the_ring_start_and_its_expert_succeeds() -> None:
    """``assembly_v1`` (3.5.2's "random initial positions" of the ring): the train and test tasks draw the ring's
    start from ``RANDOM_RING_RANGE`` (the peg's as metaworld's), the ring lies there at reset, and the expert
    succeeds from the drawn starts (benchmarks/arm_experts.py-style seeding: 100/100 measured, docs/tasks/)."""
    env = make_task("assembly_v1")
    lo, hi = RANDOM_RING_RANGE
    np.testing.assert_array_equal(env.task_space.low[:3], lo)
    np.testing.assert_array_equal(env.task_space.high[:3], hi)
    np.testing.assert_array_equal(env.task_space.low[3:], MetaworldAssemblyEnv().task_space.low[3:])
    starts = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed, options={"noise": "test" if seed % 2 else "train"})
        assert np.all(env.task[:3] >= lo) and np.all(env.task[:3] <= hi)
        np.testing.assert_allclose(obs[7:9], env.task[:2], atol=2e-3)  # the ring's centre lies at its start
        starts.append(env.task[:2])
    assert np.ptp(np.array(starts), axis=0).min() > 0.01  # the start varies in x and y
    demos = collect(env, make_expert(env, np.random.default_rng(0)), 5, np.random.default_rng(1))
    assert demos.success.all()
    env.reset(seed=0, options={"noise": "none"})
    np.testing.assert_array_equal(env.task, NOMINAL_TASK)  # the nominal task is metaworld's default
    for bad in ("uniform", ((0.0, 0.6), (0.1, 0.7)), ((0.1, 0.6, 0.02), (0.0, 0.7, 0.02)),
                ((0.0, 0.6, 0.02), (0.0, 5.0, 0.02))):
        with pytest.raises(ValueError, match="ring_range|object_range"):
            MetaworldAssemblyEnv(ring_range=bad)


def _ring_around_the_peg_touches(env: MetaworldAssemblyEnv, off_x: float) -> bool:
    """Whether the ring, placed (its free joint set, unrotated) around the peg at half its height with its centre
    ``off_x`` (m) along +x from the axis, touches the peg; the state is restored after."""
    import mujoco

    m, d = env._mw.model, env._mw.data
    qa = m.jnt_qposadr[m.body_jntadr[m.body("RoundNut").id]]
    saved = d.qpos.copy()
    d.qpos[qa:qa + 3] = d.xpos[m.body("peg").id] + np.array([off_x, 0.0, 0.0])
    d.qpos[qa + 3:qa + 7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_forward(m, d)
    touching = env.peg_contact() is not None
    d.qpos[:] = saved
    mujoco.mj_forward(m, d)
    return touching


def test_assembly_v2_narrows_the_peg_and_its_expert_lowers_only_closer() -> None:
    """``assembly_v2``: the peg's cylinder is resized in the compiled model (its contacts too: lowered further off the
    axis than the narrow clearance but within metaworld's 9 mm, the ring lands on the narrow peg and passes the
    default one), the expert's clearance-relative tolerances scale with it, and it succeeds from drawn starts."""
    env = make_task("assembly_v2")
    r = get_task("assembly_v2").env_kwargs["peg_radius"]
    assert r == NARROW_PEG_RADIUS and env.clearance == pytest.approx(RING_INNER_RADIUS - r)
    m = env._mw.model
    peg = np.flatnonzero(m.geom_bodyid == m.body("peg").id)
    assert m.geom_size[peg[0]][0] == pytest.approx(r) and m.geom_rbound[peg[0]] >= r
    np.testing.assert_array_equal(env.task_space.low[:3], RANDOM_RING_RANGE[0])  # assembly_v1's ring starts
    assert MetaworldAssemblyEnv().clearance == pytest.approx(DEFAULT_CLEARANCE)
    ex = make_expert(env, np.random.default_rng(0))
    base = AssemblyExpertConfig()
    scale = env.clearance / DEFAULT_CLEARANCE
    assert ex.config.descent_tol == pytest.approx(base.descent_tol * scale) and ex.config.descent_tol < env.clearance
    assert ex.config.align_tol == pytest.approx(base.align_tol * scale) and ex.config.align_tol < env.clearance
    assert make_expert(env, np.random.default_rng(0), descent_tol=0.001).config.descent_tol == 0.001
    default_ex = make_expert(make_task("assembly_v1"), np.random.default_rng(0))
    assert (default_ex.config.descent_tol, default_ex.config.align_tol) == (base.descent_tol, base.align_tol)
    # the ring placed around the peg, its centre off the axis: 3 mm touches neither peg, 6 mm (within metaworld's
    # 9 mm) touches only the narrow one, 12 mm both
    wide = MetaworldAssemblyEnv(ring_range="random")
    assert (env.clearance, wide.clearance) == (pytest.approx(0.004), pytest.approx(0.009))
    for e, expected in ((env, [False, True, True]), (wide, [False, False, True])):
        e.reset(seed=0)
        assert [_ring_around_the_peg_touches(e, off) for off in (0.003, 0.006, 0.012)] == expected
    demos = collect(env, ex, 3, np.random.default_rng(1))
    assert demos.success.all()
    with pytest.raises(ValueError, match="peg_radius"):
        MetaworldAssemblyEnv(peg_radius=RING_INNER_RADIUS)
    with pytest.raises(ValueError, match="peg_radius"):
        MetaworldAssemblyEnv(peg_radius="wide")
