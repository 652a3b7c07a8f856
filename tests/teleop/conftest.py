"""Headless pygame for every teleop test: SDL's dummy video and audio drivers (no display, no sound card), and
MuJoCo's EGL offscreen rendering for the UR5e window (set before any test module imports mujoco)."""

from __future__ import annotations

import os

import pytest

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ["PYGAME_HIDE_SUPPORT_PROMPT"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

pytest.importorskip("pygame")
pytest.importorskip("minari")


@pytest.fixture
def window():
    import pygame

    from bdi_ppl.envs.layouts import get_layout
    from bdi_ppl.teleop.window import TeleopWindow

    w = TeleopWindow(get_layout("aperture")).open()
    pygame.event.clear()
    yield w
    w.close()
