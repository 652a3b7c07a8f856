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

The joystick has one channel per action coordinate of the task (:mod:`~bdi_ppl.teleop.velocity`: ``x``,
``y`` on the arrow keys / left stick, ``z`` on W–S or PageUp–PageDown / the right stick, rotations, a latched
gripper): Shift held gives ×0.25 for slow careful motion; a stick axis has a dead zone of 0.1, rescaled so that
``|value| = (|axis| − 0.1) / 0.9`` beyond it. The 2-D tasks use ``x``, ``y`` only. Closing the
window or Escape raises :class:`TeleopAborted`; a gamepad unplugged mid-run (``JOYDEVICEREMOVED``) raises
:class:`DeviceLost` — the session saves the episode so far either way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["INPUT_KINDS", "InputState", "PygameInput", "TeleopAborted", "DeviceLost", "DeviceUnavailable",
           "gamepad_layout", "key_table", "GRIP_BUTTONS", "button_help", "button_name", "check_gamepad"]

INPUT_KINDS = ("mouse", "keyboard", "gamepad")
DEAD_ZONE = 0.1
SLOW_FACTOR = 0.25
#: gamepad buttons of the latched gripper: LB opens (−1), RB closes (+1)
GRIP_BUTTONS = {4: -1.0, 5: 1.0}


def key_table() -> dict[int, tuple[str, float]]:
    """pygame key → (channel, sign) of the velocity keys (:mod:`~bdi_ppl.teleop.velocity`'s table)."""
    import pygame as pg

    return {pg.K_RIGHT: ("x", 1.0), pg.K_LEFT: ("x", -1.0), pg.K_UP: ("y", 1.0), pg.K_DOWN: ("y", -1.0),
            pg.K_w: ("z", 1.0), pg.K_PAGEUP: ("z", 1.0), pg.K_s: ("z", -1.0), pg.K_PAGEDOWN: ("z", -1.0),
            pg.K_i: ("rx", 1.0), pg.K_k: ("rx", -1.0), pg.K_l: ("ry", 1.0), pg.K_j: ("ry", -1.0),
            pg.K_e: ("rz", 1.0), pg.K_q: ("rz", -1.0)}


def gamepad_layout(channels: tuple[str, ...]) -> tuple[dict[int, tuple[str, float]], dict[int, str]]:
    """``(axes, hat)`` for ``channels``: axis → (channel, sign) and hat component (0: left/right,
    1: up/down) → channel. x, y: left stick; z: right stick vertical; the task's 1st rotation: right stick
    horizontal, its 2nd and 3rd: the D-pad."""
    axes = {0: ("x", 1.0), 1: ("y", -1.0), 4: ("z", -1.0)}  # SDL's vertical axes are positive downwards
    axes = {a: cs for a, cs in axes.items() if cs[0] in channels}
    rots = [c for c in channels if c in ("rx", "ry", "rz")]
    if rots:
        axes[3] = (rots[0], 1.0)
    return axes, dict(enumerate(rots[1:]))


#: what the person presses for A, B, Y on each device (the banner shows it in every mode)
_BUTTON_NAMES = {
    "keyboard": {"A": "a / Enter", "B": "b / Space", "Y": "y"},
    "mouse": {"A": "left click", "B": "left button (keep it down)", "Y": "right button"},
    "gamepad": {"A": "pad A", "B": "pad B", "Y": "pad Y"},
}


def button_name(kind: str, button: str) -> str:
    """The key or button that is ``button`` (``"A"``, ``"B"``, ``"Y"``) on input device ``kind``."""
    if kind not in _BUTTON_NAMES:
        raise ValueError(f"kind must be one of {INPUT_KINDS}; got {kind!r}")
    return _BUTTON_NAMES[kind][button]


def button_help(kind: str, mode: str, *, verb: str = "follow") -> str:
    """The banner's line for ``mode`` (``"expert"``, ``"auto"``, ``"demonstrate"``) on input device ``kind``
    (:data:`INPUT_KINDS`): each button's job and its key or button, e.g. ``"EXPERT  -  sync: A = a / Enter
    drive: hold B = b / Space"``. ``verb`` is what holding B does (``"follow"`` the mouse, ``"drive"``)."""
    n = {b: button_name(kind, b) for b in "ABY"}
    if mode == "auto":
        take = "click and keep it down" if kind == "mouse" else "A, then hold B"
        return f"AUTO  -  run the robot: hold Y = {n['Y']}    take over: {take}"
    return f"{'EXPERT' if mode == 'expert' else 'DEMONSTRATE'}  -  sync: A = {n['A']}   {verb}: hold B = {n['B']}"


def check_gamepad() -> None:
    """Raise :class:`DeviceUnavailable` if no gamepad is plugged in (opens no window)."""
    import pygame

    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        raise DeviceUnavailable("--input gamepad: no gamepad found; plug one in, or use --input keyboard "
                                "(or --input mouse on a 2-D task)")


class TeleopAborted(RuntimeError):
    """The person stopped the session (window closed, Escape, no input for too long)."""


class DeviceLost(TeleopAborted):
    """The input device went away mid-run."""


class DeviceUnavailable(RuntimeError):
    """The requested input device is not there at the start."""


@dataclass(frozen=True)
class InputState:
    """One poll: ``pointer`` (cm, or None before the mouse moved), ``stick`` in [−1, 1] per channel, ``held``
    buttons and ``pressed`` buttons (pressed since the previous poll)."""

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
    :param channels: the task's joystick channels (:attr:`~bdi_ppl.teleop.velocity.VelocityMapping.channels`;
        default the 2-D tasks' ``("x", "y")``). Mouse leader-following is 2-D only.
    """

    def __init__(self, to_cm: Callable[[Any], np.ndarray], kind: str = "mouse", *, joystick: Any = None,
                 before_poll: Callable[[], None] | None = None, channels: tuple[str, ...] = ("x", "y")) -> None:
        from bdi_ppl.teleop.velocity import VelocityMapping

        if kind not in INPUT_KINDS:
            raise ValueError(f"kind must be one of {INPUT_KINDS}; got {kind!r}")
        channels = VelocityMapping(tuple(channels), (1.0,) * len(channels)).channels  # validates the names
        if kind == "mouse" and channels != ("x", "y"):
            raise ValueError(f"kind 'mouse' (leader-following) is for the 2-D tasks only; this task's action has "
                             f"channels {channels}: use kind 'keyboard' or 'gamepad'")
        self.to_cm, self.kind, self.joystick, self.before_poll = to_cm, kind, joystick, before_poll
        self.channels = channels
        self.pad_axes, self.pad_hat = gamepad_layout(channels)
        self._pointer: np.ndarray | None = None
        self._held: set[str] = set()
        self._keys: set[tuple[str, float]] = set()
        self._shift = False
        self._axes = {c: 0.0 for c in channels}
        self._grip = -1.0  # open

    @property
    def leader_following(self) -> bool:
        return self.kind == "mouse"

    def open(self) -> PygameInput:
        import pygame

        if self.kind == "gamepad" and self.joystick is None:
            check_gamepad()
            self.joystick = pygame.joystick.Joystick(0)
        return self

    def poll(self, *, scripted: bool = True) -> InputState:
        """Read the events since the last poll (``before_poll`` first, unless ``scripted`` is False: a wait
        that is not a step, such as a refit, only watches for Escape / the window closing)."""
        import pygame

        if self.before_poll is not None and scripted:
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
        velocity = key_table()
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
            elif e.key in (pygame.K_LSHIFT, pygame.K_RSHIFT):
                self._shift = down
            elif e.key in velocity and velocity[e.key][0] in self.channels:
                (self._keys.add if down else self._keys.discard)(velocity[e.key])
            elif e.key in (pygame.K_c, pygame.K_o) and down:
                self._grip = 1.0 if e.key == pygame.K_c else -1.0
        elif e.type in (pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP) and e.button in padmap:
            n = padmap[e.button]
            self._press(n, e.type == pygame.JOYBUTTONDOWN, pressed, hold=n != "A")
        elif e.type == pygame.JOYBUTTONDOWN and e.button in GRIP_BUTTONS:
            self._grip = GRIP_BUTTONS[e.button]
        elif e.type == pygame.JOYAXISMOTION and e.axis in self.pad_axes:
            channel, sign = self.pad_axes[e.axis]
            v = float(np.clip(e.value, -1.0, 1.0))  # the dead zone rescaled away: small speeds stay reachable
            self._axes[channel] = sign * (0.0 if abs(v) < DEAD_ZONE else np.sign(v) * (abs(v) - DEAD_ZONE) /
                                          (1 - DEAD_ZONE))
        elif e.type == pygame.JOYHATMOTION:
            for i, channel in self.pad_hat.items():
                self._axes[channel] = float(e.value[i])

    def _press(self, name: str, down: bool, pressed: set[str], *, hold: bool) -> None:
        if down:
            pressed.add(name)
            if hold:
                self._held.add(name)
        else:
            self._held.discard(name)

    def _stick(self) -> np.ndarray:
        """One value in [−1, 1] per channel (the gripper: its latched command)."""
        if self.kind == "gamepad":
            v = np.array([self._axes[c] for c in self.channels])
        else:
            v = np.array([sum(s for c, s in self._keys if c == ch) for ch in self.channels], dtype=np.float64)
            v *= SLOW_FACTOR if self._shift else 1.0
        if "grip" in self.channels:
            v[self.channels.index("grip")] = self._grip
        return v
