"""The pygame window of a 2-D task: walls, apertures, goal, the agent, its trace and the current mode.

The view maps task centimetres to pixels (``px_per_cm``, y up in the task, down on screen) below a banner
that names the mode, what the buttons do and which key or button each is (Figure 3.8; the person's
:class:`~bdi_ppl.teleop.human.HumanExpert` writes the line for its input device into ``Frame.help``). A
hand-over request (auto → expert) draws a thick red border round the window (inside it the banner's text is
inset, so the border never covers it); ``Frame.notice`` is a large message in the middle of the view (the
hand-over and take-over cues, the episode's success or failure, "fitting the policy…"). Under disturbance
injection the injected noise ``ε`` of the last step is drawn as an orange arrow at the agent
(×``noise_arrow_gain``), so the person sees the push act on the agent.

Opening the window checks that there is a display to open it on: on Linux with neither ``DISPLAY`` nor
``WAYLAND_DISPLAY`` set, or if SDL can only fall back to an invisible (offscreen / dummy) video driver the
user did not ask for, :meth:`PygameWindow.open` raises :class:`DisplayUnavailable` at once, saying what to do.
Headless on purpose (CI, tests): ``SDL_VIDEODRIVER=dummy`` gives an off-screen surface;
:meth:`PygameWindow.screenshot` writes it as a PNG. SDL's own SIGTERM handler (which would turn a ``kill``
into a "window closed" event) is switched off with ``SDL_NO_SIGNAL_HANDLERS=1`` unless the user set it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bdi_ppl.envs.layouts import Layout

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

__all__ = ["TeleopWindow", "PygameWindow", "DisplayUnavailable", "Frame", "MODE_COLORS", "NOTICE_COLORS",
           "check_display", "NO_DISPLAY"]

BANNER_PX = 56
#: the flash's border (pixels); the banner's text starts inside it
FLASH_BORDER_PX = 8
MODE_COLORS = {"expert": (214, 39, 40), "auto": (31, 119, 180), "demonstrate": (44, 160, 44)}
#: the notices' box colours
NOTICE_COLORS = {"handover": (214, 39, 40), "takeover": (31, 119, 180), "success": (44, 160, 44),
                 "failure": (120, 30, 30), "busy": (90, 90, 90)}
_HELP = {
    "expert": "EXPERT MODE  -  A: sync   hold B: follow",
    "auto": "AUTO MODE  -  hold Y: run the robot",
    "demonstrate": "DEMONSTRATE  -  A: sync   hold B: follow",
}
#: what to do without a display (the one-line error of ``bdi-ppl teleop``)
_HOWTO = ("run it in a desktop session, over ssh -X, or under a virtual X server (xvfb-run -a bdi-ppl teleop ...); "
          "to try it with no screen at all, set SDL_VIDEODRIVER=dummy and use --input scripted")
NO_DISPLAY = f"no display to open the teleoperation window on (DISPLAY and WAYLAND_DISPLAY are not set): {_HOWTO}"
_INVISIBLE_DRIVERS = ("offscreen", "dummy", "evdev")


class DisplayUnavailable(RuntimeError):
    """No video device: the window cannot open."""


def check_display() -> None:
    """Raise :class:`DisplayUnavailable` (with what to do) if a window could not be shown: on Linux, neither
    ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set and no ``SDL_VIDEODRIVER`` was chosen. Touches nothing."""
    if os.environ.get("SDL_VIDEODRIVER"):
        return
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise DisplayUnavailable(NO_DISPLAY)


@dataclass
class Frame:
    """What one frame shows. Positions in cm; ``mode`` is ``"expert"``, ``"auto"`` or ``"demonstrate"``."""

    position: np.ndarray
    mode: str = "demonstrate"
    status: str = ""
    trace: Sequence[tuple[np.ndarray, bool]] = field(default_factory=list)  # (position, expert_mode) per step
    hand: np.ndarray | None = None  # the leader-following target (cm), when following
    noise: np.ndarray | None = None  # the injected disturbance ε of the last step (cm/step)
    flash: bool = False
    help: str = ""  # the banner's first line (default: the window's line for the mode)
    notice: str = ""  # a large message in the middle of the view ("" for none)
    notice_kind: str = "busy"  # its colour, a key of NOTICE_COLORS


class PygameWindow:
    """What every teleop window shares: the pygame display (:meth:`open` / :meth:`close`), the banner naming
    the mode and the buttons, the red hand-over flash and :meth:`screenshot`. Subclasses set ``size`` and
    ``title`` and draw the task below the banner."""

    size: tuple[int, int] = (640, 480)
    title: str = "bdi_ppl teleop"
    help: dict[str, str] = _HELP

    surface = None
    _font = None

    # ------------------------------------------------------------------ life cycle
    def open(self) -> PygameWindow:
        check_display()
        os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")
        import pygame

        try:
            pygame.display.init()
            driver = pygame.display.get_driver()
            if not os.environ.get("SDL_VIDEODRIVER") and driver in _INVISIBLE_DRIVERS:
                pygame.display.quit()
                where = ", ".join(f"{k}={os.environ[k]!r}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ)
                raise DisplayUnavailable(f"no display to open the teleoperation window on ({where or 'no DISPLAY'} "
                                         f"could not be opened; SDL found only its invisible {driver!r} video "
                                         f"driver): {_HOWTO}")
            pygame.font.init()
            self.surface = pygame.display.set_mode(self.size)
        except pygame.error as e:
            pygame.display.quit()
            raise DisplayUnavailable(
                f"no display to open the teleoperation window on ({e}); run on a machine with a screen, or set "
                "SDL_VIDEODRIVER=dummy to run headless with scripted input (--input scripted)") from e
        pygame.display.set_caption(self.title)
        self._font = pygame.font.Font(None, 22)
        self._big_font = pygame.font.Font(None, 40)
        return self

    def close(self) -> None:
        import pygame

        if self.surface is not None:
            pygame.display.quit()
        self.surface = None

    def screenshot(self, path: str | Path) -> Path:
        """Write the current frame as a PNG."""
        import pygame

        if self.surface is None:
            raise RuntimeError("call open() before screenshot()")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pygame.image.save(self.surface, str(path))
        return path

    def _check_open(self) -> None:
        if self.surface is None:
            raise RuntimeError("call open() before draw()")

    def _banner_and_flip(self, frame: Frame) -> None:
        """The banner (mode colour, the buttons' help, ``frame.status``), the flash, and the display flip."""
        import pygame

        s = self.surface
        colour = MODE_COLORS.get(frame.mode, (0, 0, 0))
        pygame.draw.rect(s, colour, (0, 0, self.size[0], BANNER_PX))
        text = frame.help or self.help.get(frame.mode, frame.mode)
        inset = FLASH_BORDER_PX + 4
        s.blit(self._font.render(text, True, (255, 255, 255)), (inset, inset))
        s.blit(self._font.render(frame.status, True, (255, 255, 255)), (inset, inset + 20))
        if frame.notice:
            self._notice(frame.notice, NOTICE_COLORS.get(frame.notice_kind, NOTICE_COLORS["busy"]))
        if frame.flash:
            pygame.draw.rect(s, MODE_COLORS["expert"], (0, 0, *self.size), FLASH_BORDER_PX)
        pygame.display.flip()

    def _notice(self, text: str, colour: tuple[int, int, int]) -> None:
        """``text`` (lines split at "\\n") in a box of ``colour`` across the middle of the view."""
        import pygame

        lines = [self._big_font.render(t, True, (255, 255, 255)) for t in text.split("\n")]
        w = min(max(im.get_width() for im in lines) + 32, self.size[0] - 2 * FLASH_BORDER_PX - 8)
        h = sum(im.get_height() + 6 for im in lines) + 20
        x, y = (self.size[0] - w) // 2, BANNER_PX + (self.size[1] - BANNER_PX - h) // 2
        pygame.draw.rect(self.surface, colour, (x, y, w, h), border_radius=8)
        pygame.draw.rect(self.surface, (255, 255, 255), (x, y, w, h), 2, border_radius=8)
        yy = y + 13
        for im in lines:
            self.surface.blit(im, (x + (w - im.get_width()) // 2, yy))
            yy += im.get_height() + 6


class TeleopWindow(PygameWindow):
    """A window for ``layout``. :param px_per_cm: the scale. :param noise_arrow_gain: arrow length per cm/step."""

    def __init__(self, layout: Layout, *, px_per_cm: float = 25.0, title: str | None = None,
                 noise_arrow_gain: float = 5.0) -> None:
        if not isinstance(layout, Layout):
            raise TypeError(f"layout must be a Layout; got {type(layout).__name__}")
        if not (isinstance(px_per_cm, (int, float)) and np.isfinite(px_per_cm) and px_per_cm > 0):
            raise ValueError(f"px_per_cm must be a finite number > 0; got {px_per_cm!r}")
        self.layout, self.px_per_cm, self.noise_arrow_gain = layout, float(px_per_cm), float(noise_arrow_gain)
        self.title = title or f"bdi_ppl teleop: {layout.name}"
        b = layout.bounds
        self.size = (int(round(b.size[0] * px_per_cm)), int(round(b.size[1] * px_per_cm)) + BANNER_PX)

    # ------------------------------------------------------------------ coordinates
    @staticmethod
    def position(state: np.ndarray) -> np.ndarray:
        """The agent's position (cm) in a 2-D task's state: its first two coordinates."""
        return np.asarray(state, dtype=np.float64)[:2].copy()

    def to_px(self, p: Sequence[float]) -> tuple[int, int]:
        """Task cm → window pixel."""
        b = self.layout.bounds
        return (int(round((p[0] - b.xmin) * self.px_per_cm)),
                int(round(BANNER_PX + (b.ymax - p[1]) * self.px_per_cm)))

    def to_cm(self, px: Sequence[float]) -> np.ndarray:
        """Window pixel → task cm."""
        b = self.layout.bounds
        return np.array([b.xmin + px[0] / self.px_per_cm, b.ymax - (px[1] - BANNER_PX) / self.px_per_cm])

    def _rect(self, box) -> tuple[int, int, int, int]:
        x0, y0 = self.to_px((box.xmin, box.ymax))
        x1, y1 = self.to_px((box.xmax, box.ymin))
        return (x0, y0, max(x1 - x0, 1), max(y1 - y0, 1))

    # ------------------------------------------------------------------ drawing
    def draw(self, frame: Frame) -> None:
        """Draw ``frame`` and flip the display."""
        import pygame

        self._check_open()
        s, lay, k = self.surface, self.layout, self.px_per_cm
        s.fill((255, 255, 255))
        for a in lay.apertures:
            pygame.draw.rect(s, (250, 236, 170), self._rect(a.box))
        for w in lay.walls:
            pygame.draw.rect(s, (140, 140, 140), self._rect(w))
        pygame.draw.rect(s, (0, 0, 0), self._rect(lay.bounds), 2)
        pygame.draw.circle(s, (240, 170, 170), self.to_px(lay.goal), max(int(lay.goal_radius * k), 2))
        sx, sy = self.to_px(lay.start)
        pygame.draw.line(s, (0, 0, 0), (sx - 6, sy - 6), (sx + 6, sy + 6), 2)
        pygame.draw.line(s, (0, 0, 0), (sx - 6, sy + 6), (sx + 6, sy - 6), 2)
        for i in range(1, len(frame.trace)):
            (p0, _), (p1, m) = frame.trace[i - 1], frame.trace[i]
            col = MODE_COLORS["expert"] if m else MODE_COLORS["auto"]
            pygame.draw.line(s, col, self.to_px(p0), self.to_px(p1), 2)
        pos = np.asarray(frame.position, dtype=np.float64)[:2]
        if lay.agent_shape == "disc":
            pygame.draw.circle(s, (0, 0, 0), self.to_px(pos), max(int(round(lay.radius * k)), 2), 2)
        else:
            hx, hy = lay.half_extents
            x0, y0 = self.to_px((pos[0] - hx, pos[1] + hy))
            pygame.draw.rect(s, (0, 0, 0), (x0, y0, int(round(2 * hx * k)), int(round(2 * hy * k))), 2)
        if frame.hand is not None:
            hx_, hy_ = self.to_px(frame.hand)
            pygame.draw.circle(s, (44, 160, 44), (hx_, hy_), 5, 1)
            pygame.draw.line(s, (44, 160, 44), self.to_px(pos), (hx_, hy_), 1)
        if frame.noise is not None and np.any(frame.noise != 0):
            tip = pos + self.noise_arrow_gain * np.asarray(frame.noise, dtype=np.float64)[:2]
            pygame.draw.line(s, (255, 127, 14), self.to_px(pos), self.to_px(tip), 3)
            pygame.draw.circle(s, (255, 127, 14), self.to_px(tip), 3)
        self._banner_and_flip(frame)
