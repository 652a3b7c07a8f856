"""Both teleop windows on a real X server (Xvfb, SDL's x11 video driver, MuJoCo's EGL renderer): a short
hand-over episode driven by posted events, checked on the window's own frame and on the X server's framebuffer.

Skipped where Xvfb is not installed (``.ci/system-deps.sh`` installs it as root). Each window runs in a fresh
Python process, as ``bdi-ppl teleop`` does: the tests' own process uses SDL's dummy driver (conftest).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pygame
import pytest

from bdi_ppl.teleop.window import BANNER_PX, MODE_COLORS

pytestmark = pytest.mark.skipif(shutil.which("Xvfb") is None, reason="Xvfb is not installed")

# a scripted person (the task's expert, posting events) through one episode of a gate that runs the robot for
# the first 8 steps and then asks for the person; the last frame is saved while the hand-over cue is on
EPISODE = textwrap.dedent("""
    import json, shutil, sys, time
    import numpy as np
    import pygame
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.teleop.human import HandoverGate
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.session import _check_task, _input_kind, _person, open_task_window

    task, out = sys.argv[1], sys.argv[2]
    spec = _check_task(task)
    env = make_task(task)
    kind, _ = _input_kind(spec, "scripted")
    window = open_task_window(env, input_kind="keyboard" if kind == "mouse" else kind)
    human = _person(env, window, kind, True, np.random.default_rng(0), fps=None, demonstrator="xvfb")
    steps = []
    gate = HandoverGate(lambda s: len(steps.append(0) or steps) > 8, human)
    gate.reset()
    rec = Recorder(env, human, out + "/rec.npz")
    run_episode(rec, human, seed=0, max_steps=14)
    window.screenshot(out + "/window.png")
    pygame.display.flip()
    time.sleep(0.3)
    shutil.copy(sys.argv[3], out + "/screen.xwd")  # what the X server shows, while the window is open
    print(json.dumps({"driver": pygame.display.get_driver(), "size": list(window.size), "mode": human.mode,
                      "steps": human.steps, "agent_px": list(window.to_px(human.current_state[:2]))
                      if hasattr(window, "to_px") else None}))
    window.close()
    env.close()
""")


@pytest.fixture(scope="module")
def xvfb(tmp_path_factory):
    """``(DISPLAY, framebuffer file)`` of a private Xvfb (its screen also written as an XWD file)."""
    fbdir = tmp_path_factory.mktemp("xvfb")
    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", "1024x768x24", "-nolisten", "tcp",
                             "-fbdir", str(fbdir)], pass_fds=(w,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        pytest.skip("Xvfb did not start")
    yield f":{number}", fbdir / "Xvfb_screen0"
    proc.terminate()
    proc.wait(10)


def read_xwd(path) -> np.ndarray:
    """The ``[H, W, 3]`` RGB screen of Xvfb's XWD framebuffer file (24-bit depth, 32 bits a pixel)."""
    raw = path.read_bytes()
    h = struct.unpack(">25I", raw[:100])
    header, width, height, byte_order, bpp, stride, ncolors = h[0], h[4], h[5], h[7], h[11], h[12], h[19]
    assert bpp == 32, f"unexpected XWD bits per pixel {bpp}"
    start = header + 12 * ncolors
    px = np.frombuffer(raw[start:start + stride * height], np.uint8).reshape(height, stride)[:, :4 * width]
    px = px.reshape(height, width, 4)
    return px[..., [2, 1, 0]] if byte_order == 0 else px[..., [1, 2, 3]]


def run_window(task, display, fb, out) -> dict:
    env = {**os.environ, "DISPLAY": display, "SDL_VIDEODRIVER": "x11", "SDL_AUDIODRIVER": "dummy",
           "MUJOCO_GL": "egl", "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("WAYLAND_DISPLAY", None)
    p = subprocess.run([sys.executable, "-c", EPISODE, task, str(out), str(fb)], capture_output=True, text=True,
                       env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr and "Exception ignored" not in p.stderr, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def banner_box(screen: np.ndarray, colour) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` of the pixels of exactly ``colour`` on the X screen."""
    ys, xs = np.nonzero(np.all(screen == np.array(colour, np.uint8), axis=-1))
    assert len(xs), f"no pixel of colour {colour} on the X server's screen"
    return xs.min(), ys.min(), xs.max(), ys.max()


def test_2d_window_on_x11_shows_the_handover(xvfb, tmp_path):
    display, fb = xvfb
    info = run_window("aperture", display, fb, tmp_path)
    assert info["driver"] == "x11" and info["mode"] == "expert" and info["steps"] == 14
    img = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "window.png"))).swapaxes(0, 1)
    w, h = info["size"]
    assert img.shape == (h, w, 3)
    assert tuple(img[BANNER_PX // 2, w // 2]) == MODE_COLORS["expert"]  # the banner: the person's turn
    assert tuple(img[h // 2, 2]) == MODE_COLORS["expert"]  # the hand-over's red border
    x, y = info["agent_px"]
    assert (img[y - 12:y + 13, x - 12:x + 13].sum(axis=-1) == 0).sum() >= 10  # the agent's black outline
    inside = img[BANNER_PX + 20:h - 20, 20:w - 20]
    assert np.all(inside == np.array(MODE_COLORS["expert"], np.uint8), axis=-1).sum() >= 10  # the person's path
    screen = read_xwd(tmp_path / "screen.xwd")  # what the X server shows: the same window, banner in red
    x0, y0, x1, _ = banner_box(screen[:, :, :], MODE_COLORS["expert"])
    assert x1 - x0 + 1 == w
    ref = img[BANNER_PX:, 20:w - 20]
    shown = screen[y0 + BANNER_PX:y0 + h, x0 + 20:x0 + w - 20]
    assert np.mean(np.all(ref == shown, axis=-1)) > 0.99  # the window's frame is what is on screen


def test_arm_window_on_x11_renders_with_egl(xvfb, tmp_path):
    display, fb = xvfb
    info = run_window("ur5e_shaft_reach", display, fb, tmp_path)
    assert info["driver"] == "x11" and info["mode"] == "expert" and info["steps"] == 14
    img = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "window.png"))).swapaxes(0, 1)
    w, h = info["size"]
    assert tuple(img[BANNER_PX // 2, w // 2]) == MODE_COLORS["expert"] and tuple(img[h // 2, 2]) == \
        MODE_COLORS["expert"]
    view = img[BANNER_PX + 10:BANNER_PX + 350, 12:470].astype(float)  # the 3-D view, inside the border
    assert view[:20].mean() < 25 < view[-20:].mean() and view.std() > 20  # dark sky above the lit floor
    panel = img[BANNER_PX:, 480:]
    assert (np.all(panel == np.array(MODE_COLORS["expert"], np.uint8), axis=-1)).sum() >= 5  # the person's path
    assert (np.abs(panel.astype(int) - [204, 191, 51]).sum(axis=-1) < 10).sum() >= 4  # shaft 0 (yellow) in a view
    screen = read_xwd(tmp_path / "screen.xwd")
    x0, y0, x1, _ = banner_box(screen, MODE_COLORS["expert"])
    assert x1 - x0 + 1 == w
    shown = screen[y0 + BANNER_PX + 10:y0 + BANNER_PX + 350, x0 + 12:x0 + 470].astype(float)
    assert shown[:20].mean() < 25 < shown[-20:].mean()  # the 3-D view reached the screen
