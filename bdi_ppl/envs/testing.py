"""Shared contract tests for task environments (DESIGN.md example 6, like GPyTorch's
``base_kernel_test_case``). Subclass a contract in a test module (the subclass's name must start with
``Test``):

* :class:`EnvContract` — for any package env (2-D, UR5e, metaworld, …): Gymnasium's ``check_env``, seeded
  determinism, bit-exact ``get_state``/``reset_to`` replay (or within ``replay_atol``), timeout as truncation,
  bad actions raising, out-of-Box actions clipped, unknown noise modes raising. Hooks: ``make_env(**overrides)``
  (must accept ``max_steps``), ``_random_actions``, ``has_start_noise``, ``replay_atol``.
* :class:`TaskEnvContract` — the 2-D clearance tasks (set ``task_name``): the above plus the layout checks
  (spaces, reset noise modes, wall contact, leaving the task space, ...).

Uses plain ``assert`` only, so the package does not depend on pytest.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

__all__ = ["EnvContract", "TaskEnvContract", "mean_of_routes", "oracle_along_demonstration", "replay_actions",
           "states_equal"]


def states_equal(a: Any, b: Any) -> bool:
    """Exact (bit-for-bit) equality of two ``get_state()`` values: nested dicts / lists / arrays / scalars."""
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(states_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(states_equal, a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and np.array_equal(a, b)
    return a == b


class EnvContract:
    """Base class of ``test_*`` methods any package env passes (a contract test case); subclasses implement
    ``make_env``."""

    #: whether ``reset(seed=s)`` with the default ("train") noise gives different starts for different seeds
    has_start_noise: bool = True
    #: None: a replay from ``get_state`` must equal the original continuation bit for bit; a number: replays must
    #: equal each other bit for bit and the original within this absolute tolerance (metaworld: solver internals
    #: outside MuJoCo's state)
    replay_atol: float | None = None

    # ------------------------------------------------------------------ hooks
    def make_env(self, **overrides: Any) -> Any:
        raise NotImplementedError("a contract subclass must implement make_env(**overrides)")

    def _random_actions(self, env: Any, n: int, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low, env.action_space.high
        return rng.uniform(0.3 * low, 0.3 * high, size=(n, *env.action_space.shape))

    def _roll(self, env: Any, actions: np.ndarray) -> tuple[list[np.ndarray], list[dict]]:
        obs_list, infos = [], []
        for a in actions:
            obs, _, term, trunc, info = env.step(a)
            obs_list.append(obs)
            infos.append(info)
            if term or trunc:
                break
        return obs_list, infos

    # ------------------------------------------------------------------ contract
    def test_check_env(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(self.make_env(), skip_render_check=True)

    def test_seeded_determinism(self) -> None:
        env_a, env_b = self.make_env(), self.make_env()
        acts = self._random_actions(env_a, 60, seed=11)
        env_a.reset(seed=7)
        env_b.reset(seed=7)
        oa, ia = self._roll(env_a, acts)
        ob, ib = self._roll(env_b, acts)
        assert len(oa) == len(ob) and all(np.array_equal(x, y) for x, y in zip(oa, ob, strict=True))
        assert [i["termination"] for i in ia] == [i["termination"] for i in ib]
        if self.has_start_noise:
            assert not np.array_equal(env_a.reset(seed=7)[0], env_a.reset(seed=8)[0])

    def test_replay_is_bit_identical(self) -> None:
        env = self.make_env()
        env.reset(seed=2)
        acts = self._random_actions(env, 40, seed=4)
        self._roll(env, acts[:10])
        snap = env.get_state()
        first, _ = self._roll(env, acts[10:])
        after = env.get_state()
        env.reset(seed=99)  # scramble
        env.reset_to(snap)
        assert self.replay_atol is not None or states_equal(env.get_state(), snap)
        second, _ = self._roll(env, acts[10:])
        if self.replay_atol is not None:
            env.reset_to(snap)
            third, _ = self._roll(env, acts[10:])
            assert len(first) == len(second) == len(third)
            assert all(np.array_equal(x, y) for x, y in zip(second, third, strict=True))
            assert np.max(np.abs(np.array(second) - np.array(first))) <= self.replay_atol
            return
        assert len(first) == len(second) and all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))
        assert states_equal(env.get_state(), after)

    def test_timeout_is_truncation(self) -> None:
        env = self.make_env(max_steps=5)
        env.reset(seed=0, options={"noise": "none"})
        zero = np.zeros(env.action_space.shape)
        for t in range(5):
            _, _, term, trunc, info = env.step(zero)
            assert not term
            assert trunc == (t == 4)
        assert info["termination"] == "timeout" and info["is_success"] is False
        try:
            env.step(zero)
        except RuntimeError:
            pass
        else:
            raise AssertionError("stepping an ended episode must raise RuntimeError")

    def test_bad_actions_raise(self) -> None:
        env = self.make_env()
        env.reset(seed=0)
        (dim,) = env.action_space.shape
        nan = np.zeros(dim)
        nan[0] = np.nan
        inf = np.zeros(dim)
        inf[-1] = np.inf
        for bad in (np.zeros(dim + 1), np.zeros((1, dim)), nan, inf):
            try:
                env.step(bad)
            except ValueError as e:
                assert "action" in str(e)
            else:
                raise AssertionError(f"action {bad} must raise ValueError")

    def test_out_of_box_actions_are_clipped(self) -> None:
        env_a, env_b = self.make_env(), self.make_env()
        high = env_a.action_space.high
        for sign in (1.0, -1.0):
            env_a.reset(seed=3)
            env_b.reset(seed=3)
            oa, ra, *_ = env_a.step(10.0 * sign * high)
            ob, rb, *_ = env_b.step(sign * high)
            assert np.array_equal(oa, ob) and ra == rb

    def test_unknown_noise_mode_raises(self) -> None:
        try:
            self.make_env().reset(seed=0, options={"noise": "loud"})
        except ValueError as e:
            assert "noise" in str(e)
        else:
            raise AssertionError("an unknown noise mode must raise ValueError")


def oracle_along_demonstration(env: Any, expert: Any, seed: int) -> tuple[list[bool], bool, np.ndarray]:
    """One episode of ``expert`` on ``env`` (``reset(seed=seed)``), querying ``expert.would_intervene`` once per
    step before acting: ``(flags, terminated, last observation)``. An oracle should stay quiet (all False) along
    its own successful demonstration."""
    obs, _ = env.reset(seed=seed)
    expert.reset(obs)
    flags, term = [], False
    for _ in range(env.max_steps):
        flags.append(bool(expert.would_intervene(obs)))
        obs, _, term, trunc, _ = env.step(expert.act(obs))
        if term or trunc:
            break
    return flags, bool(term), obs


def mean_of_routes(env: Any, experts: list[Any], seed: int = 0) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """The time-step mean of the noise-free demonstrations of ``experts`` (one per route) from the same start
    (``reset(seed=seed, options={"noise": "none"})`` for each): ``(mean actions [n, D], last infos)``, ``n`` the
    shortest episode's length. Each demonstration must end by termination (``AssertionError`` on truncation):
    what a uni-modal policy would average the routes to (Figures 4.2 a, 4.8 b)."""
    runs, infos = [], []
    for expert in experts:
        obs, _ = env.reset(seed=seed, options={"noise": "none"})
        expert.reset(obs)
        actions, term, info = [], False, {}
        while not term:
            actions.append(expert.act(obs))
            obs, _, term, trunc, info = env.step(actions[-1])
            assert not trunc, "a route's demonstration was truncated"
        runs.append(np.array(actions))
        infos.append(info)
    n = min(len(r) for r in runs)
    return np.mean([r[:n] for r in runs], axis=0), infos


def replay_actions(env: Any, actions: np.ndarray, hold: np.ndarray | None = None, seed: int = 0
                   ) -> tuple[float, bool, dict[str, Any]]:
    """Open-loop replay of ``actions`` [n, D] from ``reset(seed=seed, options={"noise": "none"})``, then ``hold``
    [D] (default the last action) until the episode ends: ``(last reward, terminated, last info)``."""
    env.reset(seed=seed, options={"noise": "none"})
    hold = actions[-1] if hold is None else hold
    reward, term, info = 0.0, False, {}
    for a in np.vstack([actions, np.tile(hold, (env.max_steps, 1))]):
        _, reward, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return float(reward), bool(term), info


class TaskEnvContract(EnvContract):
    """Base class of ``test_*`` methods for one 2-D clearance task; subclasses set ``task_name``."""

    task_name: str = ""

    # ------------------------------------------------------------------ hooks
    def make_env(self, **overrides: Any) -> Any:
        from bdi_ppl.envs import make_task

        return make_task(self.task_name, **overrides)

    def _random_actions(self, env: Any, n: int, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        m = env.layout.max_action
        return rng.uniform(-0.3 * m, 0.3 * m, size=(n, 2))

    # ------------------------------------------------------------------ contract
    def test_registered_id(self) -> None:
        from bdi_ppl.envs import task_id

        env = gym.make(task_id(self.task_name))
        assert env.unwrapped.layout.name == self.task_name
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)

    def test_spaces_and_dtypes(self) -> None:
        env = self.make_env()
        obs, info = env.reset(seed=1)
        assert obs.dtype == np.float64 and obs.shape == ((4,) if env.layout.observe_velocity else (2,))
        assert env.observation_space.dtype == np.float64 and env.action_space.shape == (2,)
        assert env.observation_space.contains(obs)
        assert info["termination"] is None and info["is_success"] is False

    def test_reset_noise_modes(self) -> None:
        env = self.make_env()
        lay = env.layout
        obs, _ = env.reset(seed=3, options={"noise": "none"})
        assert np.array_equal(obs[:2], np.asarray(lay.start)) and np.all(obs[2:] == 0)  # at rest
        for mode, half in (("train", lay.train_noise), ("test", lay.test_noise)):
            starts = np.array([env.reset(seed=s, options={"noise": mode})[0][:2] for s in range(30)])
            assert np.all(np.abs(starts - np.asarray(lay.start)) <= half + 1e-12)
            if half > 0:
                assert np.ptp(starts[:, 0]) > 0.5 * half
        obs_default = env.reset(seed=5)[0]
        assert np.array_equal(obs_default, env.reset(seed=5, options={"noise": "train"})[0])
        try:
            env.reset(seed=0, options={"noise": "loud"})
        except ValueError as e:
            assert "noise" in str(e)
        else:
            raise AssertionError("an unknown noise mode must raise ValueError")

    def test_seeded_determinism(self) -> None:
        env_a, env_b = self.make_env(), self.make_env()
        acts = self._random_actions(env_a, 60, seed=11)
        env_a.reset(seed=7)
        env_b.reset(seed=7)
        oa, ia = self._roll(env_a, acts)
        ob, ib = self._roll(env_b, acts)
        assert len(oa) == len(ob) and all(np.array_equal(x, y) for x, y in zip(oa, ob, strict=True))
        assert [i["termination"] for i in ia] == [i["termination"] for i in ib]
        assert not np.array_equal(env_a.reset(seed=7)[0], env_a.reset(seed=8)[0]) or env_a.layout.train_noise == 0

    def test_get_state_reset_to_replay_is_exact(self) -> None:
        env = self.make_env()
        env.reset(seed=2)
        acts = self._random_actions(env, 40, seed=4)
        self._roll(env, acts[:10])
        snap = env.get_state()
        assert set(snap) >= {"position", "velocity", "step"}
        first, _ = self._roll(env, acts[10:])
        after = env.get_state()
        env.reset(seed=99)  # scramble
        obs = env.reset_to(snap)
        assert np.array_equal(obs[:2], snap["position"])
        second, _ = self._roll(env, acts[10:])
        assert len(first) == len(second) and all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))
        end = env.get_state()
        assert np.array_equal(end["velocity"], after["velocity"]) and end["step"] == after["step"]

    def test_timeout_is_truncation(self) -> None:
        env = self.make_env(max_steps=5)
        env.reset(seed=0, options={"noise": "none"})
        for t in range(5):
            _, _, term, trunc, info = env.step(np.zeros(2))
            assert not term
            assert trunc == (t == 4)
        assert info["termination"] == "timeout" and info["is_success"] is False
        try:
            env.step(np.zeros(2))
        except RuntimeError:
            pass
        else:
            raise AssertionError("stepping an ended episode must raise RuntimeError")

    def test_wall_contact_terminates(self) -> None:
        env = self.make_env()
        lay = env.layout
        # drive straight at the first aperture's wall, 0.5 cm beside the gap
        ap = lay.apertures[0]
        start = np.array(lay.start, dtype=np.float64)
        lo = ap.box.xmin if ap.lateral_axis == 0 else ap.box.ymin
        start[ap.lateral_axis] = lo - lay.half_extents[ap.lateral_axis] - 0.5
        env.reset(seed=0, options={"noise": "none", "start": start})
        direction = np.zeros(2)
        direction[ap.axis] = ap.direction * 0.5 * lay.max_action
        for _ in range(lay.max_steps):
            obs, reward, term, trunc, info = env.step(direction)
            if term or trunc:
                break
        assert term and info["termination"] == "collision" and reward < 0
        assert lay.clearance(obs[:2])[0] < 1e-9  # stopped at the contact point
        assert not lay.in_contact(obs[:2] - 1e-6 * direction / np.linalg.norm(direction))

    def test_leaving_the_task_space(self) -> None:
        env = self.make_env()
        env.reset(seed=0, options={"noise": "none"})
        lay = env.layout
        # move away from every wall: towards the bound the start is nearest to
        c, s = lay.center_bounds, np.asarray(lay.start)
        gaps = {(0, -1): s[0] - c.xmin, (0, 1): c.xmax - s[0], (1, -1): s[1] - c.ymin, (1, 1): c.ymax - s[1]}
        (axis, sign), _ = min(gaps.items(), key=lambda kv: kv[1])
        u = np.zeros(2)
        u[axis] = sign * lay.max_action
        for _ in range(lay.max_steps):
            obs, _, term, trunc, info = env.step(u)
            if term or trunc:
                break
        assert info["termination"] == "out_of_bounds"
        assert env.observation_space.contains(obs)

    def test_bad_actions_raise(self) -> None:
        env = self.make_env()
        env.reset(seed=0)
        for bad in (np.zeros(3), np.array([np.nan, 0.0])):
            try:
                env.step(bad)
            except ValueError as e:
                assert "action" in str(e)
            else:
                raise AssertionError(f"action {bad} must raise ValueError")

    def test_layout_is_consistent(self) -> None:
        lay = self.make_env().layout
        assert not lay.in_contact(lay.start) and lay.center_bounds.contains(lay.start)
        assert not lay.in_contact(lay.goal)
        for a in lay.apertures:  # the footprint fits through every aperture's centre line
            assert lay.clearance(np.array(a.center))[0] > 0
        assert lay.routes
