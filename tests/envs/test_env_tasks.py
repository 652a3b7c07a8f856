"""Every task inherits the env contract (bdi_ppl.envs.testing.TaskEnvContract) plus its own numbers
from the thesis (sections 3.5.1 and 4.4.1)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from bdi_ppl.envs import TASK_IDS, TASK_NAMES, get_layout, make_task
from bdi_ppl.envs.task import ClearanceTaskEnv
from bdi_ppl.envs.testing import TaskEnvContract


class _ThesisNumbers(TaskEnvContract):
    max_steps: int
    widths: list[float]
    agent_shape: str
    agent_size: tuple[float, float]
    test_noise: float
    n_routes: int

    def test_thesis_numbers(self) -> None:
        lay = get_layout(self.task_name)
        assert lay.max_steps == self.max_steps
        assert [round(a.width, 9) for a in lay.apertures] == self.widths
        assert lay.agent_shape == self.agent_shape and lay.agent_size == self.agent_size
        assert lay.test_noise == self.test_noise
        assert len(lay.routes) == self.n_routes


class TestAperture(_ThesisNumbers):
    task_name = "aperture"
    max_steps, widths, agent_shape, agent_size, test_noise, n_routes = 200, [3.0, 1.5], "disc", (0.5, 0.5), 2.0, 1

    def test_route_is_clockwise(self) -> None:
        lay = get_layout("aperture")
        first, second = (lay.apertures[i] for i in lay.routes[0])
        # right through a vertical wall, then down through a horizontal one: clockwise
        assert (first.axis, first.direction, second.axis, second.direction) == (0, 1, 1, -1)
        assert lay.inertia_alpha == 1.0


class TestApertureV1(_ThesisNumbers):
    """The aperture geometry with inertia (issue 12's calibrated variant)."""

    task_name = "aperture_v1"
    max_steps, widths, agent_shape, agent_size, test_noise, n_routes = 200, [3.0, 1.5], "disc", (0.5, 0.5), 2.0, 1

    def test_is_the_aperture_geometry_with_inertia(self) -> None:
        v0, v1 = get_layout("aperture"), get_layout("aperture_v1")
        assert (v1.walls, v1.apertures, v1.start, v1.goal, v1.routes) == (v0.walls, v0.apertures, v0.start,
                                                                           v0.goal, v0.routes)
        assert v0.inertia_alpha == 1.0 and v1.inertia_alpha < 1.0
        env = gym.make("bdi_ppl/aperture-v1")
        env.reset(seed=0, options={"noise": "none"})
        obs, *_ = env.step(np.array([1.0, 0.0]))
        assert obs[0] - v0.start[0] == pytest.approx(v1.inertia_alpha)  # the hidden velocity lags the command


class TestWallWide(_ThesisNumbers):
    task_name = "wall_wide"
    max_steps, widths, agent_shape, agent_size, test_noise, n_routes = 400, [5.0, 5.0], "rect", (1.5, 1.4), 0.05, 2

    def test_inertia_lags_the_command(self) -> None:
        env = make_task("wall_wide")
        env.reset(seed=0, options={"noise": "none"})
        obs, *_ = env.step(np.array([0.4, 0.0]))
        a = env.layout.inertia_alpha
        assert np.allclose(obs - np.asarray(env.layout.start), [a * 0.4, 0.0])
        assert np.allclose(env.velocity, [a * 0.4, 0.0])


class TestWallComplex(_ThesisNumbers):
    task_name = "wall_complex"
    max_steps, widths, agent_shape, agent_size, test_noise, n_routes = 1500, [2.0] * 6, "rect", (1.5, 1.4), 0.1, 4

    def test_clearance_is_half_a_centimetre(self) -> None:
        lay = get_layout("wall_complex")
        for a in lay.apertures:
            assert a.width - lay.agent_size[a.lateral_axis] == pytest.approx(0.5)
            assert lay.clearance(np.array(a.center))[0] == pytest.approx(0.25)
        assert len({a.box.ymin for a in lay.apertures}) == 2  # two layers


def test_ids_and_names() -> None:
    assert TASK_NAMES == ("aperture", "wall_wide", "wall_complex", "aperture_v1")
    assert TASK_IDS["wall_wide"] == "bdi_ppl/wall_wide-v0"
    assert TASK_IDS["aperture_v1"] == "bdi_ppl/aperture-v1"


def test_bad_names_and_overrides_raise() -> None:
    with pytest.raises(ValueError, match="name"):
        make_task("maze")
    with pytest.raises(ValueError, match="unknown layout field"):
        make_task("aperture", wall_colour="red")
    with pytest.raises(ValueError, match="inertia_alpha"):
        make_task("wall_wide", inertia_alpha=0.0)
    with pytest.raises(ValueError, match="options"):
        make_task("aperture").reset(seed=0, options={"nois": "train"})
    with pytest.raises(ValueError, match="contact"):
        make_task("aperture").reset(seed=0, options={"start": (12.0, 15.0)})
    with pytest.raises(TypeError, match="state"):
        make_task("aperture").reset_to([1.0, 2.0])


def test_success_when_reaching_the_goal() -> None:
    env = make_task("aperture")
    lay = env.layout
    env.reset(seed=0, options={"noise": "none", "start": (lay.goal[0], lay.goal[1] + 1.5)})
    obs, reward, term, trunc, info = env.step(np.array([0.0, -0.6]))
    assert term and not trunc and info["termination"] == "success" and info["is_success"] and reward == 1.0


def test_rgb_render() -> None:
    env = make_task("wall_wide", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3


def test_execution_noise_is_signal_dependent_and_seeded() -> None:
    """ε ~ N(0, (σ0 + κ‖u‖)² I) on the executed command; reproducible from the reset seed; 0 by default."""
    env = ClearanceTaskEnv("aperture", execution_noise_std=0.02, execution_noise_scale=0.1)
    dev = {0.0: [], 0.5: []}
    for speed in dev:
        env.reset(seed=3, options={"noise": "none"})
        for _ in range(400):
            if env.get_state()["termination"] is not None or env.position[0] > 10:
                env.reset(options={"noise": "none"})
            _, _, _, _, info = env.step([speed, 0.0])
            dev[speed].append(info["executed_action"] - info["applied_action"])
    for speed, d in dev.items():
        d = np.asarray(d)
        np.testing.assert_allclose(d.std(axis=0), 0.02 + 0.1 * speed, rtol=0.12)
        assert abs(d.mean()) < 0.02
    a, b = (ClearanceTaskEnv("aperture", execution_noise_std=0.05) for _ in range(2))
    for e in (a, b):
        e.reset(seed=11)
    for _ in range(20):
        np.testing.assert_array_equal(a.step([0.3, 0.1])[0], b.step([0.3, 0.1])[0])
    plain = ClearanceTaskEnv("aperture")
    plain.reset(seed=0)
    info = plain.step([0.4, 0.0])[4]
    np.testing.assert_array_equal(info["executed_action"], info["applied_action"])
    with pytest.raises(ValueError, match="execution_noise_scale must be a finite number ≥ 0"):
        ClearanceTaskEnv("aperture", execution_noise_scale=-0.1)
