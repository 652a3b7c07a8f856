"""The UR5e base env through the shared env contract and its own rules: noise modes, success, collision
(terminate / reverse), the floor, weld grasping, replay while holding, rendering, IK and bad input."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

from bdi_ppl.envs.arm import ArmEnv
from bdi_ppl.envs.arm.model import HOME_Q, set_arm_pose
from bdi_ppl.envs.testing import EnvContract, states_equal
from tests.envs.arm.reach_task import BOX_HALF, BOX_POS, ReachTask


class TestReachContract(EnvContract):
    """The demonstration reach task passes the package's env contract (xyz action)."""

    def make_env(self, **overrides: Any) -> ReachTask:
        return ReachTask(**overrides)


class TestGraspContract(EnvContract):
    """…and so does a 6-D action (xyz, rotations about y and z, gripper) with a graspable cube."""

    def make_env(self, **overrides: Any) -> ReachTask:
        return ReachTask(with_cube=True, rot_axes=(1, 2), gripper=True, **overrides)


def _drive(env: ArmEnv, action: np.ndarray, steps: int) -> tuple[list[np.ndarray], list[dict]]:
    obs_list, infos = [], []
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(action)
        obs_list.append(obs)
        infos.append(info)
        if term or trunc:
            break
    return obs_list, infos


def test_reset_noise_modes() -> None:
    env = ReachTask()
    obs, info = env.reset(seed=0, options={"noise": "none"})
    np.testing.assert_allclose(obs[:3], env.home_tcp, atol=1e-5)  # IK tolerance
    assert info["termination"] is None and not info["is_success"]
    np.testing.assert_allclose(env.tcp_rotation(), env.home_R, atol=1e-5)
    for mode, half in (("train", 0.03), ("test", 0.02)):
        starts = np.array([env.reset(seed=s, options={"noise": mode})[0][:3] for s in range(12)])
        assert np.all(np.abs(starts - env.home_tcp) <= half + 1e-5)
        assert np.all(np.ptp(starts, axis=0) > 0.8 * half)
    assert np.all(env.data.act[env.controller.act_adr] == env.joint_positions())  # at rest on the servo reference


def test_reaching_the_goal_succeeds() -> None:
    env = ReachTask()
    obs, _ = env.reset(seed=4)
    for _ in range(100):
        obs, reward, term, trunc, info = env.step(np.clip(4.0 * obs[3:], -0.2, 0.2))
        if term or trunc:
            break
    assert term and info["termination"] == "success" and info["is_success"] and reward == 1.0


def test_obstacle_contact_terminates() -> None:
    env = ReachTask()
    env.reset(seed=0, options={"noise": "none"})
    _, infos = _drive(env, np.array([0.0, -0.2, 0.0]), 100)
    info = infos[-1]
    assert info["termination"] == "collision" and not info["is_success"]
    assert info["contact"][1] == "obstacle_box" and info["contact"][0] in {"gripper_palm", "finger_left",
                                                                          "finger_right", "gripper_coupling"}
    face = BOX_POS[1] + BOX_HALF[1]  # the box's +y face
    assert 0 < len(infos) < 100 and env.tcp_position()[1] > face - 0.06  # stopped at the face, not through it
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(3))


def test_floor_is_an_obstacle_unless_told() -> None:
    env = ReachTask()
    env.reset(seed=0, options={"noise": "none"})
    _, infos = _drive(env, np.array([0.0, 0.0, -0.2]), 100)
    assert infos[-1]["termination"] == "collision" and infos[-1]["contact"][1] == "floor"
    env = ReachTask(floor_is_obstacle=False, max_steps=60)
    env.reset(seed=0, options={"noise": "none"})
    _, infos = _drive(env, np.array([0.0, 0.0, -0.2]), 60)
    assert infos[-1]["termination"] == "timeout"
    assert env.tcp_position()[2] > 0.0  # pressed on the table, not through it


def test_reverse_response_backs_off_instead_of_ending() -> None:
    """The impedance-style reaction: pushing into the box keeps the episode going; while in contact the
    velocity into the box is replaced by a reverse one, so the tool stays at the face."""
    env = ReachTask(collision_response="reverse", max_steps=80)
    env.reset(seed=0, options={"noise": "none"})
    obs, infos = _drive(env, np.array([0.0, -0.2, 0.0]), 80)
    assert infos[-1]["termination"] == "timeout"
    touched = [k for k, i in enumerate(infos) if i["contact"] is not None]
    assert len(touched) >= 2
    ys = np.array([o[1] for o in obs])
    first = touched[0]
    assert np.max(ys[first:]) - np.min(ys[first:]) < 0.01  # pinned at the face (± 1 cm), not through it
    assert np.min(ys[first:]) > np.min(ys[:first + 1]) - 0.005


def test_weld_grasp_lift_and_release() -> None:
    env = ReachTask(with_cube=True, gripper=True, rot_axes=(2,))
    env.reset(seed=0, options={"noise": "none"})
    cube = env.model.body("cube").id
    z0 = env.data.xpos[cube][2]
    obs, infos = _drive(env, np.array([0.0, 0.0, 0.0, 0.0, 1.0]), 15)  # close on the cube
    assert infos[-1]["held"] and env.grasp.held_body == cube
    assert env.gripper_opening() == pytest.approx(0.02, abs=2e-3)  # the 4 cm cube between the pads
    _drive(env, np.array([0.0, 0.0, 0.1, 0.0, 1.0]), 20)  # lift 10 cm
    assert env.data.xpos[cube][2] - z0 == pytest.approx(env.tcp_position()[2] - env.home_tcp[2], abs=3e-3)
    assert env.data.xpos[cube][2] - z0 > 0.09
    snap = env.get_state()
    a, _ = _drive(env, np.array([0.05, 0.0, 0.0, 0.3, 1.0]), 10)  # carry and turn while holding
    env.reset(seed=5)
    env.reset_to(snap)
    b, _ = _drive(env, np.array([0.05, 0.0, 0.0, 0.3, 1.0]), 10)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert env.grasp.held_body == cube
    _, infos = _drive(env, np.array([0.0, 0.0, 0.0, 0.0, -1.0]), 20)  # open: released, falls
    assert not infos[-1]["held"]
    assert env.data.xpos[cube][2] < z0


def test_a_held_object_hitting_an_obstacle_is_a_collision() -> None:
    env = ReachTask(with_cube=True, gripper=True)
    env.reset(seed=0, options={"noise": "none"})
    _drive(env, np.array([0.0, 0.0, 0.0, 1.0]), 15)
    _drive(env, np.array([0.0, 0.0, 0.1, 1.0]), 20)  # lift 10 cm: the cube is level with the ledge
    assert env.grasp.held_body == env.model.body("cube").id
    _, infos = _drive(env, np.array([-0.1, 0.0, 0.0, 1.0]), 40)
    assert infos[-1]["termination"] == "collision" and infos[-1]["contact"] == ("cube", "obstacle_ledge")


def test_contact_lookup_matches_the_collision_mask_at_every_substep(monkeypatch) -> None:
    """The contact check after each substep looks each contact up in ``_partners`` (a set per geom) instead of
    indexing the collision mask ``_pair``: at every substep of a grasp-lift-collide episode (the held cube's rows
    switch on at the grasp), the lookup is the mask, contact by contact, and ``_any_collision`` is the mask's
    answer."""
    env = ReachTask(with_cube=True, gripper=True)
    env.reset(seed=0, options={"noise": "none"})
    mj_step, seen = mujoco.mj_step, {"substeps": 0, "contacts": 0, "hits": 0, "held": 0, "rebuilt": 0}
    last = {"partners": None}

    def checked_step(m, d, *args, **kwargs):
        mj_step(m, d, *args, **kwargs)
        if d is not env.data:
            return
        assert env._partners == [frozenset(np.flatnonzero(row).tolist()) for row in env._pair]
        geom = d.contact.geom[:d.ncon]
        mask = env._pair[geom[:, 0], geom[:, 1]]
        assert [g2 in env._partners[g1] for g1, g2 in geom.tolist()] == mask.tolist()
        assert env._any_collision() == bool(mask.any())
        seen["substeps"] += 1
        seen["contacts"] += d.ncon
        seen["hits"] += int(mask.any())
        seen["held"] += env.grasp.held_body is not None
        seen["rebuilt"] += last["partners"] is not None and last["partners"] is not env._partners
        last["partners"] = env._partners

    monkeypatch.setattr(mujoco, "mj_step", checked_step)
    _drive(env, np.array([0.0, 0.0, 0.0, 1.0]), 15)  # close on the cube
    _drive(env, np.array([0.0, 0.0, 0.1, 1.0]), 20)  # lift it level with the ledge
    _, infos = _drive(env, np.array([-0.1, 0.0, 0.0, 1.0]), 40)  # carry it into the ledge
    assert infos[-1]["termination"] == "collision" and infos[-1]["contact"] == ("cube", "obstacle_ledge")
    assert seen["substeps"] > 25 * 35 and seen["contacts"] > seen["substeps"]  # the pads and the pedestal
    assert seen["hits"] >= 1 and seen["held"] > 25 * 20 and seen["rebuilt"] >= 1  # rebuilt at the grasp


def test_no_grasp_when_nothing_is_between_the_fingers() -> None:
    env = ReachTask(with_cube=True, gripper=True)
    env.reset(seed=0, options={"noise": "none"})
    _drive(env, np.array([0.0, 0.0, 0.1, -1.0]), 10)  # lift away from the cube, open
    _, infos = _drive(env, np.array([0.0, 0.0, 0.0, 1.0]), 15)  # close on air
    assert not infos[-1]["held"] and env.gripper_opening() < 1e-3


def test_current_collision_reports_self_contact() -> None:
    env = ReachTask()
    env.reset(seed=0, options={"noise": "none"})
    assert env.current_collision() is None
    set_arm_pose(env.model, env.data, np.array([0.0, -1.2, 3.1, 0.0, 0.0, 0.0]))  # forearm folded back
    hit = env.current_collision()
    assert hit is not None and hit[0].startswith("link") and hit[1].startswith("link")


def test_render_rgb_array_is_upright() -> None:
    env = ReachTask(render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=0, options={"noise": "none"})
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img[:10].mean() < 20 < img[-10:].mean()  # black sky on top, the lit floor at the bottom
    env.close()
    assert ReachTask().render() is None


def test_inverse_kinematics() -> None:
    env = ReachTask()
    q = env.arm_ik(env.home_tcp + np.array([0.1, 0.05, -0.1]))
    set_arm_pose(env.model, env.data, q)
    np.testing.assert_allclose(env.tcp_position(), env.home_tcp + [0.1, 0.05, -0.1], atol=1e-5)
    with pytest.raises(ValueError, match="not reachable"):
        env.arm_ik(np.array([2.0, 0.0, 0.5]))


def test_a_start_in_collision_is_drawn_again(monkeypatch) -> None:
    """``reset`` draws the start again while it is in collision (the ring task's start box reaches a peg)."""
    env = ReachTask()
    inside, free = BOX_POS + np.array([0.0, 0.0, 0.15]), env.home_tcp.copy()
    draws = iter([inside, inside, free])
    monkeypatch.setattr(env, "sample_start", lambda noise: next(draws))
    env.reset(seed=0)
    np.testing.assert_allclose(env.tcp_position(), free, atol=1e-4)
    assert env.current_collision() is None


def test_bad_arguments_and_states_raise() -> None:
    with pytest.raises(ValueError, match="rot_axes"):
        ArmEnv(rot_axes=(3,))
    with pytest.raises(ValueError, match="collision_response"):
        ArmEnv(collision_response="ignore")
    with pytest.raises(ValueError, match="start_noise"):
        ArmEnv(start_noise={"val": 0.1})
    with pytest.raises(ValueError, match="control_dt"):
        from bdi_ppl.envs.arm import ControllerConfig

        ArmEnv(controller=ControllerConfig(control_dt=0.0511))
    with pytest.raises(ValueError, match="no start free of collision in 100 draws"):  # always inside the box
        ReachTask(start_tcp=BOX_POS + np.array([0.0, 0.0, 0.15])).reset(seed=0, options={"noise": "none"})
    env = ReachTask()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"nois": "train"})
    state = env.get_state()
    with pytest.raises(ValueError, match="physics"):
        env.reset_to({**state, "physics": state["physics"][:-1]})
    with pytest.raises(TypeError, match="state"):
        env.reset_to([0.0])
    assert states_equal(env.get_state(), state)


def test_home_pose_constant_is_the_env_start() -> None:
    env = ArmEnv()
    env.reset(seed=0, options={"noise": "none"})
    np.testing.assert_allclose(env.joint_positions(), HOME_Q, atol=1e-5)
    assert env.data.ncon == 0 and mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_INTEGRATION) > 0
