"""Reading the person: mouse (leader-following), keyboard or gamepad (velocity joystick) through pygame events.

The input state is tracked from the event queue only (``MOUSEMOTION``, ``KEYDOWN``/``KEYUP``,
``JOYAXISMOTION``, ``JOYBUTTONDOWN``/``UP``...), never from ``pygame.mouse.get_pos`` or
``pygame.key.get_pressed``, so events a script posts with ``pygame.event.post`` drive it exactly as a
person would (the headless tests do this). Buttons, as in Figure 3.8:

=========  ==========================  ====================  ==================
button     keyboard                    mouse                 gamepad (SDL/Xbox)
=========  ==========================  ====================  ==================
A  sync    ``a`` or Enter              left button press     button 0
B  follow  ``b`` or Space (held)       left button (held)    button 1 (held)
Y  robot   ``y`` (held)                right button (held)   button 3 (held)
=========  ==========================  ====================  ==================

The joystick is the arrow keys (Shift held: ×0.25, for slow careful motion) or the gamepad's left stick
(axes 0, 1; dead zone 0.1, rescaled so that ``|stick| = (|axis| − 0.1) / 0.9`` beyond it). Closing the
window or Escape raises :class:`TeleopAborted`; a gamepad unplugged mid-run (``JOYDEVICEREMOVED``) raises
:class:`DeviceLost` — the session saves the episode so far either way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["INPUT_KINDS", "InputState", "PygameInput", "TeleopAborted", "DeviceLost", "DeviceUnavailable"]

INPUT_KINDS = ("mouse", "keyboard", "gamepad")
DEAD_ZONE = 0.1
SLOW_FACTOR = 0.25


class TeleopAborted(RuntimeError):
    """The person stopped the session (window closed, Escape, no input for too long)."""


class DeviceLost(TeleopAborted):
    """The input device went away mid-run."""


class DeviceUnavailable(RuntimeError):
    """The requested input device is not there at the start."""


@dataclass(frozen=True)
class InputState:
    """One poll: ``pointer`` (cm, or None before the mouse moved), ``stick`` in [−1, 1]², ``held`` buttons
    and ``pressed`` buttons (pressed since the previous poll)."""

    pointer: np.ndarray | None
    stick: np.ndarray
    held: frozenset[str]
    pressed: frozenset[str]


class PygameInput:
    """The person's input device.

    :param to_cm: pixel → task cm (the window's :meth:`~bdi_ppl.teleop.window.TeleopWindow.to_cm`).
    :param kind: ``"mouse"`` (leader-following), ``"keyboard"`` or ``"gamepad"`` (velocity joystick).
    :param joystick: the pygame joystick to read (default: the first one found); ``kind="gamepad"`` with no
        gamepad raises :class:`DeviceUnavailable` in :meth:`open`.
    :param before_poll: called as ``before_poll()`` at the start of every poll (a scripted person posts its
        events here).
    """

    def __init__(self, to_cm: Callable[[Any], np.ndarray], kind: str = "mouse", *, joystick: Any = None,
                 before_poll: Callable[[], None] | None = None) -> None:
        if kind not in INPUT_KINDS:
            raise ValueError(f"kind must be one of {INPUT_KINDS}; got {kind!r}")
        self.to_cm, self.kind, self.joystick, self.before_poll = to_cm, kind, joystick, before_poll
        self._pointer: np.ndarray | None = None
        self._held: set[str] = set()
        self._keys: set[str] = set()
        self._axes = np.zeros(2)

    @property
    def leader_following(self) -> bool:
        return self.kind == "mouse"

    def open(self) -> PygameInput:
        import pygame

        if self.kind == "gamepad" and self.joystick is None:
            pygame.joystick.init()
            if pygame.joystick.get_count() == 0:
                raise DeviceUnavailable("no gamepad found: plug one in, or use --input mouse or --input keyboard")
            self.joystick = pygame.joystick.Joystick(0)
        return self

    def poll(self) -> InputState:
        import pygame

        if self.before_poll is not None:
            self.before_poll()
        pressed: set[str] = set()
        for e in pygame.event.get():
            if e.type == pygame.QUIT:
                raise TeleopAborted("the window was closed")
            if e.type == pygame.KEYDOWN and e.key == pygame.K_ESCAPE:
                raise TeleopAborted("Escape pressed")
            if e.type == getattr(pygame, "JOYDEVICEREMOVED", -1) and self.kind == "gamepad":
                raise DeviceLost("the gamepad was unplugged")
            self._event(e, pressed)
        return InputState(self._pointer, self._stick(), frozenset(self._held), frozenset(pressed))

    # ------------------------------------------------------------------ events → state
    def _event(self, e: Any, pressed: set[str]) -> None:
        import pygame

        keymap = {pygame.K_a: "A", pygame.K_RETURN: "A", pygame.K_b: "B", pygame.K_SPACE: "B", pygame.K_y: "Y"}
        arrows = {pygame.K_LEFT: "left", pygame.K_RIGHT: "right", pygame.K_UP: "up", pygame.K_DOWN: "down",
                  pygame.K_LSHIFT: "shift", pygame.K_RSHIFT: "shift"}
        padmap = {0: "A", 1: "B", 3: "Y"}
        if e.type == pygame.MOUSEMOTION:
            self._pointer = np.asarray(self.to_cm(e.pos), dtype=np.float64)
        elif e.type in (pygame.MOUSEBUTTONDOWN, pygame.MOUSEBUTTONUP):
            self._pointer = np.asarray(self.to_cm(e.pos), dtype=np.float64)
            names = {1: ("A", "B"), 3: ("Y",)}.get(e.button, ())
            for n in names:
                self._press(n, e.type == pygame.MOUSEBUTTONDOWN, pressed, hold=n != "A")
        elif e.type in (pygame.KEYDOWN, pygame.KEYUP):
            down = e.type == pygame.KEYDOWN
            if e.key in keymap:
                self._press(keymap[e.key], down, pressed, hold=keymap[e.key] != "A")
            elif e.key in arrows:
                (self._keys.add if down else self._keys.discard)(arrows[e.key])
        elif e.type in (pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP) and e.button in padmap:
            n = padmap[e.button]
            self._press(n, e.type == pygame.JOYBUTTONDOWN, pressed, hold=n != "A")
        elif e.type == pygame.JOYAXISMOTION and e.axis in (0, 1):
            v = float(np.clip(e.value, -1.0, 1.0))  # the dead zone rescaled away: small speeds stay reachable
            self._axes[e.axis] = 0.0 if abs(v) < DEAD_ZONE else np.sign(v) * (abs(v) - DEAD_ZONE) / (1 - DEAD_ZONE)

    def _press(self, name: str, down: bool, pressed: set[str], *, hold: bool) -> None:
        if down:
            pressed.add(name)
            if hold:
                self._held.add(name)
        else:
            self._held.discard(name)

    def _stick(self) -> np.ndarray:
        if self.kind == "gamepad":
            return np.array([self._axes[0], -self._axes[1]])  # SDL's axis 1 is positive downwards
        k = self._keys
        v = np.array([("right" in k) - ("left" in k), ("up" in k) - ("down" in k)], dtype=np.float64)
        return v * (SLOW_FACTOR if "shift" in k else 1.0)
