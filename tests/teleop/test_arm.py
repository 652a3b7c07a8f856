"""UR5e teleoperation: the task's velocity mapping, keyboard / gamepad channels (xyz, rotations, the latched
gripper), the arm window (MuJoCo frame upright, cues, render_every, the passive viewer's display check), a
scripted gamepad person through both loops on ur5e_shaft_reach, the Minari round trip and the replay."""

from __future__ import annotations

import numpy as np
import pygame
import pytest

from bdi_ppl.data import Demonstrations
from bdi_ppl.envs.registry import make_task
from bdi_ppl.teleop.arm_window import ArmWindow
from bdi_ppl.teleop.human import HumanExpert
from bdi_ppl.teleop.inputs import PygameInput, TeleopAborted
from bdi_ppl.teleop.minari_io import from_minari, to_minari
from bdi_ppl.teleop.session import run_teleop
from bdi_ppl.teleop.velocity import VelocityMapping, velocity_mapping
from bdi_ppl.teleop.window import BANNER_PX, MODE_COLORS, DisplayUnavailable, Frame

TINY_NN = dict(max_epochs=100, precision_max_epochs=100, num_heads=2)


def post(kind, **attrs):
    pygame.event.post(pygame.event.Event(kind, **attrs))


def key(k, down=True):
    post(pygame.KEYDOWN if down else pygame.KEYUP, key=k, mod=0, unicode="", scancode=0)


@pytest.fixture
def arm():
    env = make_task("ur5e_shaft_reach")
    env.reset(seed=0, options={"noise": "none"})
    w = ArmWindow(env, view=(160, 120), render_every=3).open()
    pygame.event.clear()
    yield env, w
    w.close()
    env.close()


@pytest.mark.parametrize("task, channels, scale, units", [
    ("aperture", ("x", "y"), (1.0, 1.0), "cm/step"),
    ("ur5e_shaft_reach", ("x", "y", "z"), (0.2, 0.2, 0.2), "m/s"),
    ("ur5e_table_sweep", ("x", "y"), (0.2, 0.2), "m/s"),
    ("ur5e_ring_threading_sim", ("x", "y", "z", "ry", "rz", "grip"), (0.2, 0.2, 0.2, 1.0, 1.0, 1.0), "m/s"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_velocity_mapping_comes_from_the_task(task, channels, scale, units):
    env = make_task(task)
    m = velocity_mapping(env)
    assert m.channels == channels and np.allclose(m.scale, scale) and m.units == units and m.task == task
    assert m.dim == env.action_space.shape[0] and m.planar == (task == "aperture")  # the mouse leads on a plane
    a = m.action(np.full(m.dim, 2.0))  # clipped to the action bound
    assert np.allclose(a, env.action_space.high) and np.allclose(m.command(a), 1.0)
    env.close()


def test_bad_mappings_name_the_argument():
    with pytest.raises(ValueError, match="channels"):
        VelocityMapping(("x", "x"), (1.0, 1.0))
    with pytest.raises(ValueError, match="scale"):
        VelocityMapping(("x", "y", "z"), (1.0, 1.0))
    with pytest.raises(TypeError, match="env must be"):
        velocity_mapping(object())
    with pytest.raises(ValueError, match="command"):
        VelocityMapping(("x", "y"), (1.0, 1.0)).action(np.zeros(3))


def test_keyboard_drives_xyz_rotations_and_a_latched_gripper(window):
    inp = PygameInput(window.to_cm, "keyboard", channels=("x", "y", "z", "ry", "rz", "grip")).open()
    assert inp.poll().stick.tolist() == [0, 0, 0, 0, 0, -1]  # the gripper starts open
    for k in (pygame.K_RIGHT, pygame.K_w, pygame.K_l, pygame.K_e, pygame.K_c):
        key(k)
    assert inp.poll().stick.tolist() == [1, 0, 1, 1, 1, 1]
    key(pygame.K_c, down=False)
    key(pygame.K_LSHIFT)
    key(pygame.K_PAGEDOWN)  # + W held: z cancels
    assert inp.poll().stick.tolist() == [0.25, 0, 0, 0.25, 0.25, 1]  # slow; the gripper stays closed
    for k in (pygame.K_RIGHT, pygame.K_w, pygame.K_l, pygame.K_e, pygame.K_PAGEDOWN, pygame.K_LSHIFT):
        key(k, down=False)
    key(pygame.K_o)
    key(pygame.K_i)  # rx is not a channel of this task: ignored
    assert inp.poll().stick.tolist() == [0, 0, 0, 0, 0, -1]


def test_gamepad_channels_for_the_six_d_task(window):
    inp = PygameInput(window.to_cm, "gamepad", joystick=object(), channels=("x", "y", "z", "ry", "rz", "grip")).open()
    assert inp.pad_axes == {0: ("x", 1.0), 1: ("y", -1.0), 4: ("z", -1.0), 3: ("ry", 1.0)} and inp.pad_hat == {0: "rz"}
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=4, value=-1.0)  # right stick up: +z
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=3, value=0.55)
    post(pygame.JOYHATMOTION, joy=0, instance_id=0, hat=0, value=(-1, 0))
    post(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=5)  # RB closes
    assert np.allclose(inp.poll().stick, [0, 0, 1, 0.5, -1, 1])
    post(pygame.JOYBUTTONUP, joy=0, instance_id=0, button=5)
    assert inp.poll().stick[-1] == 1  # latched
    post(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=4)
    assert inp.poll().stick[-1] == -1


def test_mouse_is_refused_for_arm_tasks(window, tmp_path):
    with pytest.raises(ValueError, match="kind 'mouse'.*2-D tasks only"):
        PygameInput(window.to_cm, "mouse", channels=("x", "y", "z"))
    with pytest.raises(ValueError, match="input_kind 'mouse'.*2-D tasks only"):
        run_teleop("ur5e_shaft_reach", "onpolicy", "BC", tmp_path, input_kind="mouse")
    with pytest.raises(ValueError, match="practice"):
        run_teleop("ur5e_shaft_reach", "onpolicy", "BC", tmp_path, practice=True)
    with pytest.raises(ValueError, match="viewer 'passive' is for the UR5e tasks"):
        run_teleop("aperture", "onpolicy", "BC", tmp_path, viewer="passive")
    with pytest.raises(ValueError, match="viewer must be one of"):
        run_teleop("ur5e_shaft_reach", "onpolicy", "BC", tmp_path, viewer="glfw")
    env = make_task("ur5e_shaft_reach")
    with pytest.raises(ValueError, match="render_every"):
        ArmWindow(env, render_every=0)
    with pytest.raises(TypeError, match="ArmEnv"):
        ArmWindow(make_task("aperture"))
    env.close()


def test_arm_window_shows_the_upright_mujoco_frame_banner_and_flash(arm, tmp_path):
    env, w = arm
    tcp = env.unwrapped.tcp_position()
    w.draw(Frame(tcp, "expert", "status", [(tcp, True)], flash=True))
    img = pygame.surfarray.array3d(w.surface).swapaxes(0, 1)  # [H, W, 3]
    view = img[BANNER_PX:BANNER_PX + 120, 12:150].astype(float)  # inside the flash's border
    assert view[:10].mean() < 20 < view[-10:].mean()  # black sky on top, the lit floor at the bottom
    w._renderer.wait()
    w._renderer.submit()  # the same scene again
    w._renderer.wait()
    frame = w._renderer.take()
    assert np.array_equal(img[BANNER_PX + 20:BANNER_PX + 100, 20:140], frame[20:100, 20:140])  # not transposed
    assert tuple(img[3, w.size[0] // 2]) == MODE_COLORS["expert"] and tuple(img[w.size[1] // 2, 2]) == \
        MODE_COLORS["expert"]  # banner, and the flash's red border
    w.draw(Frame(tcp, "auto", "status", [(tcp, True)]))
    assert tuple(w.surface.get_at((w.size[0] // 2, 3)))[:3] == MODE_COLORS["auto"]
    for _ in range(4):
        w.draw(Frame(tcp, "auto"))
    assert w.frames == 6 and w.renders == 2  # the 3-D view re-rendered every third frame
    assert pygame.image.load(str(w.screenshot(tmp_path / "arm.png"))).get_size() == w.size


def test_human_expert_takes_the_action_dim_and_mapping_of_the_task(arm):
    env, w = arm
    mapping = velocity_mapping(env)
    inp = PygameInput(w.to_cm, "keyboard", channels=mapping.channels).open()
    human = HumanExpert(mapping, w, inp, fps=None, idle_timeout_s=0.3)
    s = env.unwrapped.observation()
    human.reset(s)
    key(pygame.K_a)
    key(pygame.K_b)
    key(pygame.K_w)
    key(pygame.K_LEFT)
    assert np.allclose(human.act(s), [-0.2, 0.0, 0.2]) and human.last.expert
    key(pygame.K_LSHIFT)
    assert np.allclose(human.act(s), [-0.05, 0.0, 0.05])  # Shift: x0.25
    assert np.allclose(human._trace[0][0], env.unwrapped.tcp_position())  # the trace is the tcp (m)
    key(pygame.K_b, down=False)
    with pytest.raises(TeleopAborted, match="no input"):  # B released: no step until the person drives again
        human.act(s)
    with pytest.raises(ValueError, match="mouse leader-following is for the 2-D tasks only"):
        HumanExpert(mapping, w, PygameInput(w.to_cm, "mouse"))


def test_passive_viewer_needs_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    env = make_task("ur5e_shaft_reach")
    with pytest.raises(DisplayUnavailable, match="passive needs a display.*--viewer window"):
        ArmWindow(env, viewer="passive").open()
    env.close()


def test_passive_viewer_is_synced_every_frame_and_closing_it_stops(monkeypatch):
    import mujoco.viewer

    class FakeViewer:  # launch_passive cannot run headless; this checks the window's use of it
        def __init__(self, model, data, **kw):
            self.model, self.data, self.kw, self.syncs, self.running = model, data, kw, 0, True

        def sync(self):
            self.syncs += 1

        def is_running(self):
            return self.running

        def close(self):
            self.running = False

    monkeypatch.setattr("bdi_ppl.teleop.arm_window._has_display", lambda: True)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", FakeViewer)
    env = make_task("ur5e_shaft_reach")
    env.reset(seed=0)
    w = ArmWindow(env, viewer="passive").open()
    try:
        v = w._passive
        assert v.data is env.unwrapped.data and w._renderer is None
        tcp = env.unwrapped.tcp_position()
        w.draw(Frame(tcp, "expert"))
        w.draw(Frame(tcp, "expert"))
        assert v.syncs == 2
        v.running = False
        with pytest.raises(TeleopAborted, match="viewer was closed"):
            w.draw(Frame(tcp, "expert"))
    finally:
        w.close()
        env.close()


@pytest.fixture(scope="module")
def arm_onpolicy(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm_onpolicy")
    return run_teleop("ur5e_shaft_reach", "onpolicy", "DP-OnIL_UCB", out, demonstrator="p2", input_kind="scripted",
                      idle_timeout_s=10, render_every=50, hyperparameters=TINY_NN,
                      loop_options=dict(num_initial_demos=1, num_iterations=1, pairs_per_iteration=15,
                                        test_episodes=0))


def test_scripted_person_completes_an_onpolicy_dp_onil_run_on_the_arm(arm_onpolicy):
    o = arm_onpolicy
    it = o.metrics["iterations"]
    assert len(it) == 2 and it[1]["expert_pairs"] == 15 and it[1]["interventions"] >= 1
    d = Demonstrations.load(o.recording)
    assert d.metadata["task"] == "ur5e_shaft_reach" and d.metadata["demonstrator"] == "p2"
    assert d.action_dim == 3 and d.state_dim == 6 and d.metadata["input"] == "scripted"
    eps = d.metadata["teleop"]["episodes"]
    assert [e["handover"] for e in eps] == [False] + [True] * (len(eps) - 1)
    first = d.episode == 0
    assert d.expert_mode[first].all() and d.success[0]  # the person's demonstration reached a shaft
    onp = ~first
    assert d.expert_mode[onp].any() and (~d.expert_mode[onp]).any()  # handed over between robot and person
    m = d.expert_mode
    assert np.array_equal(d.actions[m], d.executed_actions[m])
    assert not np.allclose(d.actions[~m], d.executed_actions[~m])  # in auto mode the robot's action ran
    assert np.abs(d.actions[m]).max() <= 0.2 + 1e-12  # m/s, within the action bound


def test_the_arm_recording_round_trips_through_minari(arm_onpolicy, tmp_path):
    d = Demonstrations.load(arm_onpolicy.recording)
    assert from_minari(arm_onpolicy.minari) == d
    import minari

    path = to_minari(d, "bdi_ppl/armroundtrip-v0", datasets_path=tmp_path)
    assert from_minari("bdi_ppl/armroundtrip-v0", datasets_path=tmp_path) == d
    ds = minari.MinariDataset(arm_onpolicy.minari / "data")
    assert ds.action_space.shape == (3,) and ds.observation_space.shape == (6,) and path.is_dir()
    ep = next(iter(ds.iterate_episodes()))
    n0 = int((d.episode == 0).sum())
    assert ep.actions.shape == (n0, 3) and ep.observations.shape == (n0 + 1, 6) and ep.rewards[-1] == 1.0


def test_disturbance_run_on_the_arm_through_the_cli_and_its_replay(tmp_path, capsys):
    from bdi_ppl.cli import main

    out = tmp_path / "arm_dart"
    rc = main(["teleop", "--task", "ur5e_shaft_reach", "--loop", "disturbance", "--method", "DART", "--out",
               str(out), "--input", "scripted", "--idle-timeout", "10", "--render-every", "50",
               "--set", "loop_config.num_iterations=2", "--set", "loop_config.demos_per_iteration=1",
               "--set", "loop_config.test_episodes=0", "--set", "loop_config.final_attempts=0",
               "--set", "hyperparameters.max_epochs=30"])
    assert rc == 0
    d = Demonstrations.load(out / "recording.npz")
    assert d.expert_mode.all() and d.num_episodes == 2 and d.action_dim == 3
    second = d.episode == 1  # demonstrated under DART's injected disturbance
    assert np.abs(d.executed_actions[second] - d.actions[second]).max() > 0
    assert np.array_equal(d.executed_actions[d.episode == 0], d.actions[d.episode == 0])
    assert from_minari(out / "minari" / "bdi_ppl" / "ur5e_shaft_reach_anonymous-v0") == d
    capsys.readouterr()
    assert main(["replay", str(out / "recording.npz")]) == 0
    assert "success" in capsys.readouterr().out and (out / "recording.png").stat().st_size > 10_000


def test_scripted_gamepad_person_threads_the_ring_with_the_six_d_action(tmp_path):
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.session import _person, open_task_window

    env = make_task("ur5e_ring_threading_sim")
    w = open_task_window(env, render_every=1000)
    try:
        human = _person(env, w, "gamepad", True, np.random.default_rng(0), fps=None, idle_timeout_s=10)
        rec = Recorder(env, human, tmp_path / "ring.npz")
        demo, _ = run_episode(rec, human, seed=0)
    finally:
        w.close()
        env.close()
    d = Demonstrations.load(tmp_path / "ring.npz")
    assert d.success[0] and rec.entries[-1]["termination"] == "success" and d.action_dim == 6
    grip = d.actions[:, 5]
    assert set(np.unique(grip)) == {-1.0, 1.0} and grip[0] == -1.0 and grip[-1] == 1.0  # opened, then grasped


def test_a_renderer_that_cannot_start_says_what_to_do_without_a_traceback():
    import os
    import subprocess
    import sys

    code = ("from bdi_ppl.envs import make_task\nfrom bdi_ppl.teleop.arm_window import ArmWindow\n"
            "from bdi_ppl.teleop.window import DisplayUnavailable\nenv = make_task('ur5e_shaft_reach')\n"
            "try:\n    ArmWindow(env).open()\nexcept DisplayUnavailable as e:\n    print('ERROR', e)\n")
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MUJOCO_GL": "egl", "MUJOCO_EGL_DEVICE_ID": "99"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0 and "ERROR MuJoCo's offscreen renderer could not start with MUJOCO_GL=egl" in p.stdout
    assert "MUJOCO_GL=osmesa" in p.stdout and "Traceback" not in p.stderr and "Exception ignored" not in p.stderr
