"""The teleop window of a UR5e task: MuJoCo's 3-D view of the arm, the tool path by mode, the same banner and cues.

Layout (pixels): the banner of :class:`~bdi_ppl.teleop.window.PygameWindow` on top (mode colour, the
buttons, the status line; the red border flashes on a hand-over request), below it the 3-D view on the
left and two panels on the right — a top view (x–y) and a side view (x–z) of the tool-centre-point path
(m, world frame), red while the person was in control, blue while the robot ran, the injected disturbance
of the last step as an orange arrow (``noise_arrow_gain`` s × ε m/s), over the footprints of the task's
objects (every geom that is not the robot's or the floor: shafts, posts, holes' markers, the ring, the table,
in their own colours, so the target shaft is the one of its colour). The path is drawn into the 3-D view
too (line segments in MuJoCo's scene), and the bottom of the panel lists the keys (or gamepad controls) of
the input in use, the A / B / Y buttons included.

Two 3-D views (``viewer``):

* ``"window"`` (default): the task's ``scene`` camera rendered offscreen by ``mujoco.Renderer`` into the
  pygame window. ``Renderer.render()`` returns the image top row first; pygame's surfaces are indexed
  ``[x, y]``, so the frame is transposed (``swapaxes(0, 1)``) — without that the view comes out mirrored
  and rotated. With ``MUJOCO_GL=egl`` (what ``bdi-ppl`` sets) MuJoCo's EGL context and SDL's window only
  work together if SDL does not take a GL context for the window's framebuffer itself, so :meth:`ArmWindow.open`
  sets ``SDL_FRAMEBUFFER_ACCELERATION=0`` before the window is created (unless the user set it). Headless:
  ``SDL_VIDEODRIVER=dummy`` as well. Without a GPU MuJoCo renders in software (Mesa llvmpipe), where its
  4096² shadow map and 4× multisampling cost 0.1–0.16 s a frame; the view is drawn without shadows and
  without multisampling (``shadows=True`` puts the shadows back, at a 1024² map), about 10–30 ms a
  frame, and only when the pose or the path changed (at most every ``render_every`` frames). The rendering
  runs in a thread of its own (the GL context is made and used there only): the window's frame shows the
  newest finished 3-D image (at most a frame behind) and the loop's 20 Hz steps never wait for the renderer.
  :meth:`ArmWindow.screenshot` waits for the current pose's image first.
* ``"passive"``: ``mujoco.viewer.launch_passive`` opens MuJoCo's interactive viewer on the env's model and
  data (rotate / zoom with the mouse) and is synchronised at every frame; the pygame window stays open for
  the banner, the cue, the panels and the input — keep it focused for the keys, or use a gamepad
  (the viewer's ``key_callback`` reports key presses only, never releases, so it cannot carry a held B).
  The passive viewer needs a real display: without one :meth:`ArmWindow.open` raises
  :class:`~bdi_ppl.teleop.window.DisplayUnavailable` saying so. It cannot run under test.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

from bdi_ppl.teleop.window import BANNER_PX, MODE_COLORS, DisplayUnavailable, Frame, PygameWindow

__all__ = ["ArmWindow", "VIEWERS", "key_help"]

VIEWERS = ("window", "passive")
PANEL_W = 270
_LINE_PX = 17
_MAX_TRACE_GEOMS = 400
_ARM_HELP = {
    "expert": "EXPERT MODE  -  A: sync   hold B: drive",
    "auto": "AUTO MODE  -  hold Y: run the robot",
    "demonstrate": "DEMONSTRATE  -  A: sync   hold B: drive",
}
_KEY_HELP = {"x": "x: Right/Left", "y": "y: Up/Down", "z": "z: W/S, PgUp/PgDn", "rx": "rot x: I/K",
             "ry": "rot y: L/J", "rz": "rot z: E/Q", "grip": "gripper: C close, O open"}
_PAD_HELP = {"x": "x: left stick left/right", "y": "y: left stick up/down", "z": "z: right stick up/down",
             "grip": "gripper: LB open, RB close"}
_BUTTONS_HELP = {"keyboard": ["A = a / Enter: sync", "B = b / Space (hold): drive", "Y = y (hold): run robot"],
                 "gamepad": ["A = pad A: sync", "B = pad B (hold): drive", "Y = pad Y (hold): run robot"]}


def key_help(channels: Sequence[str], kind: str = "keyboard") -> list[str]:
    """The help lines of input ``kind`` (``"keyboard"`` or ``"gamepad"``) for a task's channels
    (:mod:`~bdi_ppl.teleop.velocity`): the A / B / Y buttons, then one line per channel."""
    from bdi_ppl.teleop.inputs import gamepad_layout

    if kind not in _BUTTONS_HELP:
        raise ValueError(f"kind must be 'keyboard' or 'gamepad'; got {kind!r}")
    if kind == "keyboard":
        return _BUTTONS_HELP[kind] + [_KEY_HELP[c] for c in channels] + ["Shift: slow (x0.25)",
                                                                          "Esc: stop (the episode is kept)"]
    axes, hat = gamepad_layout(tuple(channels))
    rot = [f"{ch}: right stick left/right" for a, (ch, _) in axes.items() if a == 3]
    rot += [f"{ch}: D-pad {'left/right' if i == 0 else 'up/down'}" for i, ch in hat.items()]
    return (_BUTTONS_HELP[kind] + [_PAD_HELP[c] for c in channels if c in _PAD_HELP] + rot
            + ["Esc (keyboard): stop"])


def _has_display() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class ArmWindow(PygameWindow):
    """The window of a UR5e task env (module docstring).

    :param env: the (wrapped) :class:`~bdi_ppl.envs.arm.env.ArmEnv` the loop steps; the window shows its
        current MuJoCo state.
    :param view: ``(width, height)`` of the 3-D view (pixels).
    :param render_every: re-render the 3-D view every this many frames (>= 1).
    :param viewer: ``"window"`` or ``"passive"``.
    :param noise_arrow_gain: seconds of the injected velocity the noise arrow shows.
    :param camera: the model camera of the 3-D view.
    :param input_kind: ``"keyboard"`` or ``"gamepad"``: whose controls the panel lists.
    :param shadows: render the 3-D view with shadows (slower without a GPU; module docstring).
    """

    def __init__(self, env: Any, *, view: tuple[int, int] = (480, 360), render_every: int = 1,
                 viewer: str = "window", noise_arrow_gain: float = 2.0, camera: str = "scene",
                 title: str | None = None, input_kind: str = "keyboard", shadows: bool = False) -> None:
        from bdi_ppl.teleop.velocity import velocity_mapping

        inner = getattr(env, "unwrapped", env)
        if not hasattr(inner, "tcp_position") or not hasattr(inner, "model"):
            raise TypeError(f"env must be a UR5e task env (an ArmEnv); got {type(inner).__name__}")
        if viewer not in VIEWERS:
            raise ValueError(f"viewer must be one of {VIEWERS}; got {viewer!r}")
        if isinstance(render_every, bool) or not isinstance(render_every, int) or render_every < 1:
            raise ValueError(f"render_every must be an int >= 1; got {render_every!r}")
        w, h = (int(v) for v in view)
        if not (32 <= w <= 4096 and 32 <= h <= 4096):
            raise ValueError(f"view must be (width, height) in pixels, each in [32, 4096]; got {view!r}")
        self.env, self.view, self.render_every, self.viewer = inner, (w, h), render_every, viewer
        self.noise_arrow_gain, self.camera = float(noise_arrow_gain), camera
        self.mapping = velocity_mapping(env)
        self.title = title or f"bdi_ppl teleop: {self.mapping.task or type(inner).__name__}"
        self.help = _ARM_HELP
        self.help_lines = key_help(self.mapping.channels, input_kind)  # checks input_kind
        self.shadows = bool(shadows)
        self.size = (w + PANEL_W, max(h, 2 * 140 + _LINE_PX * len(self.help_lines) + 24) + BANNER_PX)
        self.frames = 0
        self.renders = 0
        self._rendered: tuple[Any, int] | None = None  # (what the 3-D view showed, at which frame)
        self._objects: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]] = []
        self._last_frame: Frame | None = None
        self._renderer = None
        self._passive = None
        self._view_surface = None

    # ------------------------------------------------------------------ life cycle
    def open(self) -> ArmWindow:
        if self.viewer == "passive" and not _has_display():
            raise DisplayUnavailable(
                "--viewer passive needs a display (DISPLAY / WAYLAND_DISPLAY is not set): MuJoCo's passive viewer "
                "opens a real window; run headless with the default --viewer window (SDL_VIDEODRIVER=dummy, "
                "MUJOCO_GL=egl)")
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")  # SDL must leave the GL context to MuJoCo
        super().open()
        import mujoco

        try:
            if self.viewer == "passive":
                import mujoco.viewer

                self._passive = mujoco.viewer.launch_passive(self.env.model, self.env.data, show_left_ui=False,
                                                             show_right_ui=False)
            else:
                self._renderer = RenderThread(self.env.model, self.view, self.shadows)
        except Exception as e:  # no GL context (MUJOCO_GL unset on a headless machine), no GLFW display
            super().close()
            raise DisplayUnavailable(_renderer_advice(self.viewer, e)) from None
        return self

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._passive is not None:
            self._passive.close()
            self._passive = None
        super().close()

    # ------------------------------------------------------------------ coordinates
    def position(self, state: np.ndarray) -> np.ndarray:
        """The tool-centre point (m, world) of the env the window shows — the state just observed (the loop
        passes the state it got from that env's last reset or step)."""
        return self.env.tcp_position()

    @staticmethod
    def to_cm(px: Sequence[float]) -> np.ndarray:
        """Pixels as they are: an arm task has no task plane under the mouse (mouse input is refused)."""
        return np.asarray(px, dtype=np.float64)

    # ------------------------------------------------------------------ drawing
    def draw(self, frame: Frame) -> None:
        """Draw ``frame`` (3-D view, panels, banner) and flip the display."""

        self._check_open()
        s = self.surface
        s.fill((255, 255, 255))
        if self._passive is not None:
            if not self._passive.is_running():
                from bdi_ppl.teleop.inputs import TeleopAborted

                raise TeleopAborted("the MuJoCo viewer was closed")
            self._passive.sync()
            s.blit(self._font.render("3-D view: the MuJoCo viewer window", True, (0, 0, 0)), (12, BANNER_PX + 12))
        else:
            self._update_view(frame, wait=self._view_surface is None)
            s.blit(self._view_surface, (0, BANNER_PX))
        self.frames += 1
        x0 = self.view[0]
        lines = self.help_lines
        self._objects = _scene_objects(self.env)
        ph = (self.size[1] - BANNER_PX - _LINE_PX * len(lines) - 24) // 2
        pts = np.array([p for p, _ in frame.trace] + [frame.position], dtype=np.float64).reshape(-1, 3)
        for k, (i, j, name) in enumerate(((0, 1, "top view  x-y (m)"), (0, 2, "side view  x-z (m)"))):
            self._panel(frame, pts, (x0 + 6, BANNER_PX + 6 + k * (ph + 4), PANEL_W - 12, ph), i, j, name)
        y = BANNER_PX + 2 * (ph + 4) + 8
        for line in lines:
            s.blit(self._font.render(line, True, (60, 60, 60)), (x0 + 8, y))
            y += _LINE_PX
        self._banner_and_flip(frame)

    def _pose_key(self, frame: Frame) -> bytes:
        """What the 3-D view shows: the joint and mocap poses, the objects' placement and the path's end."""
        d, m = self.env.data, self.env.model
        last = frame.trace[-1][0] if len(frame.trace) else ()
        return b"".join(np.ascontiguousarray(a, dtype=np.float64).tobytes() for a in (
            d.qpos, d.mocap_pos, d.mocap_quat, m.body_pos, m.geom_pos, m.site_pos, last, [len(frame.trace)]))

    def screenshot(self, path: Any) -> Any:
        """Write the current frame as a PNG, its 3-D view of the current pose (waits for the renderer)."""
        if self._renderer is not None and self._last_frame is not None:
            self._update_view(self._last_frame, wait=True)
            self.draw(self._last_frame)  # the whole frame again, over the current pose's view
        return super().screenshot(path)

    def _update_view(self, frame: Frame, *, wait: bool) -> None:
        """Hand the renderer the scene of ``frame`` if the pose changed (and it is free, and ``render_every``
        frames went by), and take its newest finished image; ``wait``: until the image of this pose is in."""
        import pygame

        self._last_frame = frame
        r = self._renderer
        shown = self._pose_key(frame)
        due = self._rendered is None or (self._rendered[0] != shown
                                         and (wait or self.frames - self._rendered[1] >= self.render_every))
        if due and (wait or not r.busy):
            r.wait()
            self._scene(frame)
            r.submit()
            self.renders += 1
            self._rendered = (shown, self.frames)
        if wait:
            r.wait()
        image = r.take()
        if image is not None:
            self._view_surface = pygame.surfarray.make_surface(image.swapaxes(0, 1))

    def _scene(self, frame: Frame) -> None:
        """The renderer's scene for ``frame``: the model as it is now, with the tool path drawn in (called
        only while the render thread is idle)."""
        import mujoco

        r = self._renderer.renderer
        r.update_scene(self.env.data, camera=self.camera)
        scn = r.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        trace = list(frame.trace)[-_MAX_TRACE_GEOMS:]
        for (p0, _), (p1, m) in zip(trace[:-1], trace[1:], strict=True):
            if scn.ngeom >= scn.maxgeom:
                break
            g = scn.geoms[scn.ngeom]
            rgba = np.r_[np.array(MODE_COLORS["expert" if m else "auto"]) / 255.0, 1.0].astype(np.float32)
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 3.0, np.asarray(p0, np.float64),
                                 np.asarray(p1, np.float64))
            scn.ngeom += 1

    def _panel(self, frame: Frame, pts: np.ndarray, rect: tuple[int, int, int, int], i: int, j: int,
               name: str) -> None:
        import pygame

        s = self.surface
        x, y, w, h = rect
        pygame.draw.rect(s, (245, 245, 245), rect)
        pygame.draw.rect(s, (0, 0, 0), rect, 1)
        s.blit(self._font.render(name, True, (0, 0, 0)), (x + 4, y + 3))
        boxes = [(lo_[[i, j]], hi_[[i, j]], rgb) for lo_, hi_, rgb in self._objects]
        corners = np.vstack([pts[:, [i, j]]] + [np.vstack([b[0], b[1]]) for b in boxes])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2 * 1.1, 0.05)  # >= 10 cm across

        def px(p: np.ndarray) -> tuple[int, int]:
            u = (p[i] - centre[0]) / half
            v = (p[j] - centre[1]) / half
            side = min(w, h - 20) / 2 - 4
            return int(x + w / 2 + u * side), int(y + 20 + (h - 20) / 2 - v * side)

        def px2(q: np.ndarray) -> tuple[int, int]:
            p = np.zeros(3)
            p[[i, j]] = q
            return px(p)

        for b_lo, b_hi, rgb in sorted(boxes, key=lambda b: -float(np.prod(b[1] - b[0]))):  # small ones on top
            (u0, v1), (u1, v0) = px2(b_lo), px2(b_hi)
            pygame.draw.rect(s, rgb, (min(u0, u1), min(v0, v1), max(abs(u1 - u0), 2), max(abs(v1 - v0), 2)))
        for k in range(1, len(frame.trace)):
            (p0, _), (p1, m) = frame.trace[k - 1], frame.trace[k]
            pygame.draw.line(s, MODE_COLORS["expert" if m else "auto"], px(p0), px(p1), 2)
        pos = np.asarray(frame.position, dtype=np.float64)
        pygame.draw.circle(s, (0, 0, 0), px(pos), 4, 2)
        if frame.noise is not None:
            eps = np.zeros(3)
            axes = [("x", "y", "z").index(self.mapping.channels[t]) for t in self.mapping.translation]
            eps[axes] = np.asarray(frame.noise, dtype=np.float64)[list(self.mapping.translation)]
            if np.any(eps != 0):
                tip = pos + self.noise_arrow_gain * eps
                pygame.draw.line(s, (255, 127, 14), px(pos), px(tip), 3)
                pygame.draw.circle(s, (255, 127, 14), px(tip), 3)


def _scene_objects(env: Any) -> list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]]:
    """``(lo, hi, rgb)`` world bounding boxes (m) of the task's visible objects: the geoms outside the robot's
    body tree (the tool-centre point's root body), except planes (the floor) and invisible geoms."""
    import mujoco

    m, d = env.model, env.data
    robot = m.body_rootid[m.site_bodyid[env.tcp_id]]
    out = []
    for g in range(m.ngeom):
        if (m.body_rootid[m.geom_bodyid[g]] == robot or m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
                or m.geom_rgba[g][3] == 0 or m.geom_group[g] > 2):
            continue
        centre, half = m.geom_aabb[g][:3], m.geom_aabb[g][3:]
        R = d.geom_xmat[g].reshape(3, 3)
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        world = d.geom_xpos[g] + (centre + signs * half) @ R.T
        rgb = tuple(int(round(255 * min(max(c, 0.0), 1.0))) for c in m.geom_rgba[g][:3])
        out.append((world.min(axis=0), world.max(axis=0), rgb))
    return out


def _offscreen_renderer(model: Any, view: tuple[int, int], shadows: bool) -> Any:
    """A ``mujoco.Renderer`` of ``view`` (width, height) pixels without multisampling (and with a 1024² shadow
    map when ``shadows``). If it cannot start, whatever it made is freed and its error raised — nothing is left
    for ``Renderer.__del__`` to fail on later."""
    import mujoco

    _probe_gl_context(view)
    q = model.vis.quality
    saved = (q.offsamples, q.shadowsize)
    q.offsamples, q.shadowsize = 0, 1024 if shadows else saved[1]  # read once, when the GL context is made
    r = mujoco.Renderer.__new__(mujoco.Renderer)
    try:
        r.__init__(model, view[1], view[0])
        return r
    except Exception:
        for name in ("_mjr_context", "_gl_context"):
            ctx, _ = getattr(r, name, None), setattr(r, name, None)
            try:
                if ctx is not None:
                    ctx.free()
            except Exception:  # the context that failed may not free cleanly either; it is dropped
                pass
        raise
    finally:
        q.offsamples, q.shadowsize = saved


class _Dropped:
    """What a GL context object that failed half-way becomes: nothing for its ``__del__`` to fail on."""


def _probe_gl_context(view: tuple[int, int]) -> None:
    """Make, make current and free one GL context of MuJoCo's ``MUJOCO_GL`` backend, so that a backend that
    cannot start fails here, cleanly (MuJoCo's context classes raise from ``__del__`` when their ``__init__``
    failed)."""
    from mujoco import gl_context

    cls = gl_context.GLContext
    if cls is None:
        return
    ctx = cls.__new__(cls)
    ctx._context = None
    try:
        ctx.__init__(*view)
        ctx.make_current()
    except BaseException:
        if ctx._context:
            try:
                ctx.free()
            except Exception:  # a context that failed may not free cleanly either
                pass
        ctx.__class__ = _Dropped
        raise
    ctx.free()


def _renderer_advice(viewer: str, e: BaseException) -> str:
    gl = os.environ.get("MUJOCO_GL", "(unset)")
    if viewer == "passive":
        return (f"MuJoCo's passive viewer could not start ({type(e).__name__}: {e}); use the default --viewer "
                "window")
    return (f"MuJoCo's offscreen renderer could not start with MUJOCO_GL={gl} ({type(e).__name__}: {e}); check "
            "the EGL libraries (Debian/Ubuntu: libegl1 libgl1) and MUJOCO_EGL_DEVICE_ID, or try MUJOCO_GL=osmesa "
            "(libosmesa6), or --viewer passive on a desktop; with EGL keep SDL_FRAMEBUFFER_ACCELERATION at 0 (it is "
            f"{os.environ.get('SDL_FRAMEBUFFER_ACCELERATION', 'unset')!r})")


class RenderThread:
    """MuJoCo's offscreen renderer in a thread of its own: the GL context is made, used and freed there.

    The caller prepares ``renderer.scene`` (``renderer.update_scene``: CPU only) while the thread is idle
    (``not busy``; :meth:`wait`), then :meth:`submit` has the thread render it and read the pixels;
    :meth:`take` returns the newest finished image (``[H, W, 3]`` uint8, top row first) once, else None. An
    error in the thread is raised by the next call. :param view: ``(width, height)``.
    """

    def __init__(self, model: Any, view: tuple[int, int], shadows: bool = False) -> None:
        self._jobs: queue.Queue = queue.Queue()
        self._idle = threading.Event()
        self._started = threading.Event()
        self._image: np.ndarray | None = None
        self._error: BaseException | None = None
        self.renderer: Any = None
        self._thread = threading.Thread(target=self._run, args=(model, view, shadows), daemon=True,
                                        name="bdi_ppl-teleop-render")
        self._thread.start()
        self._started.wait()
        if self._error is not None:
            raise self._error

    @property
    def busy(self) -> bool:
        return not self._idle.is_set()

    def submit(self) -> None:
        self._check()
        self._idle.clear()
        self._jobs.put("render")

    def wait(self, timeout: float = 30.0) -> None:
        self._idle.wait(timeout)
        self._check()

    def take(self) -> np.ndarray | None:
        self._check()
        image, self._image = self._image, None
        return image

    def close(self) -> None:
        if self._thread.is_alive():
            self._jobs.put(None)
            self._thread.join(10.0)

    def _check(self) -> None:
        if self._error is not None:
            e, self._error = self._error, None
            raise RuntimeError(f"the 3-D view's renderer failed: {type(e).__name__}: {e}") from e

    def _run(self, model: Any, view: tuple[int, int], shadows: bool) -> None:
        try:
            self.renderer = _offscreen_renderer(model, view, shadows)
        except BaseException as e:
            self._error = e
            self._started.set()
            return
        self._idle.set()
        self._started.set()
        try:
            while self._jobs.get() is not None:
                try:
                    self._image = self.renderer.render()
                except BaseException as e:
                    self._error = e
                self._idle.set()
        finally:
            self.renderer.close()
            self._idle.set()
