"""The window (drawing, pixel <-> cm, screenshot, no display) and the pygame input state (events only)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pygame
import pytest

from bdi_ppl.teleop.cue import ToneCue, tone_samples
from bdi_ppl.teleop.inputs import DeviceLost, DeviceUnavailable, PygameInput, TeleopAborted
from bdi_ppl.teleop.window import MODE_COLORS, Frame, TeleopWindow


def post(kind, **attrs):
    pygame.event.post(pygame.event.Event(kind, **attrs))


def test_pixels_and_cm_are_inverse(window):
    for p in ([0.0, 0.0], [24.0, 24.0], [5.0, 19.5]):
        assert np.allclose(window.to_cm(window.to_px(p)), p, atol=0.5 / window.px_per_cm)  # one pixel
    assert window.to_px([0.0, 24.0])[1] < window.to_px([0.0, 0.0])[1]  # y is up in the task


def test_draw_shows_the_mode_and_saves_a_png(window, tmp_path):
    window.draw(Frame(np.array([5.0, 19.5]), "expert", "status", flash=False))
    assert tuple(window.surface.get_at((300, 3)))[:3] == MODE_COLORS["expert"]
    window.draw(Frame(np.array([5.0, 19.5]), "auto"))
    assert tuple(window.surface.get_at((300, 3)))[:3] == MODE_COLORS["auto"]
    path = window.screenshot(tmp_path / "f.png")
    assert pygame.image.load(str(path)).get_size() == window.size


def test_bad_scale_names_the_argument():
    from bdi_ppl.envs.layouts import get_layout

    with pytest.raises(ValueError, match="px_per_cm"):
        TeleopWindow(get_layout("aperture"), px_per_cm=0)


def test_no_display_gives_a_clear_message():
    code = ("from bdi_ppl.envs.layouts import get_layout\nfrom bdi_ppl.teleop.window import TeleopWindow\n"
            "TeleopWindow(get_layout('aperture')).open()")
    env = {**os.environ, "SDL_VIDEODRIVER": "no_such_driver"}
    env.pop("DISPLAY", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode != 0 and "DisplayUnavailable: no display" in out.stderr


def test_keyboard_events_drive_buttons_and_stick(window):
    inp = PygameInput(window.to_cm, "keyboard").open()
    post(pygame.KEYDOWN, key=pygame.K_a, mod=0, unicode="a", scancode=0)
    post(pygame.KEYDOWN, key=pygame.K_b, mod=0, unicode="b", scancode=0)
    post(pygame.KEYDOWN, key=pygame.K_RIGHT, mod=0, unicode="", scancode=0)
    s = inp.poll()
    assert s.pressed == {"A", "B"} and s.held == {"B"} and s.stick.tolist() == [1.0, 0.0]
    post(pygame.KEYDOWN, key=pygame.K_LSHIFT, mod=0, unicode="", scancode=0)
    post(pygame.KEYDOWN, key=pygame.K_UP, mod=0, unicode="", scancode=0)
    post(pygame.KEYUP, key=pygame.K_b, mod=0, unicode="b", scancode=0)
    s = inp.poll()
    assert s.pressed == set() and s.held == set() and s.stick.tolist() == [0.25, 0.25]


def test_mouse_press_is_sync_and_follow(window):
    inp = PygameInput(window.to_cm, "mouse").open()
    post(pygame.MOUSEBUTTONDOWN, pos=window.to_px([5.0, 19.5]), button=1)
    s = inp.poll()
    assert s.pressed == {"A", "B"} and s.held == {"B"} and np.allclose(s.pointer, [5.0, 19.5], atol=0.04)


def test_gamepad_axes_buttons_and_unplug(window):
    inp = PygameInput(window.to_cm, "gamepad", joystick=object()).open()
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=0.55)
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=1, value=-0.05)  # inside the dead zone
    post(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=3)
    s = inp.poll()
    assert np.allclose(s.stick, [0.5, 0.0]) and s.held == {"Y"}  # beyond the dead zone, rescaled
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=1, value=-1.0)
    assert np.allclose(inp.poll().stick, [0.5, 1.0])  # stick up (SDL negative) is +y
    post(pygame.JOYDEVICEREMOVED, instance_id=0)
    with pytest.raises(DeviceLost, match="unplugged"):
        inp.poll()


def test_no_gamepad_is_a_clear_error(window, monkeypatch):
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 0)
    with pytest.raises(DeviceUnavailable, match="no gamepad found"):
        PygameInput(window.to_cm, "gamepad").open()


def test_closing_the_window_aborts(window):
    inp = PygameInput(window.to_cm, "mouse").open()
    post(pygame.QUIT)
    with pytest.raises(TeleopAborted, match="closed"):
        inp.poll()


def test_bad_input_kind_names_the_argument(window):
    with pytest.raises(ValueError, match="kind must be one of"):
        PygameInput(window.to_cm, "joystick")


def test_tone_is_a_faded_int16_sine():
    x = tone_samples(880.0, 0.1, 8000, 2)
    assert x.shape == (800, 2) and x.dtype == np.int16 and np.array_equal(x[:, 0], x[:, 1])
    assert abs(int(x[0, 0])) < 100 and np.abs(x).max() > 0.3 * 32767
    with pytest.raises(ValueError, match="frequency_hz"):
        tone_samples(-1.0, 0.1, 8000, 1)


def test_cue_plays_or_degrades_silently(caplog):
    cue = ToneCue()
    cue.play()
    assert cue.count == 1
    assert cue.available or "no audio device" in caplog.text
