"""A scripted "person": the task's expert driving the window through pygame's event queue.

The expert is a 2-D task's waypoint expert, or any other task's registered expert (a UR5e task's scripted
expert, :func:`~bdi_ppl.envs.registry.make_expert`). It posts the events a person's hand would make (mouse
motion and clicks, or gamepad buttons, stick, D-pad and gripper-button events for every channel of the
task's :class:`~bdi_ppl.teleop.velocity.VelocityMapping`) before each poll of
:class:`~bdi_ppl.teleop.inputs.PygameInput`, so the whole interface — event
handling, A/B/Y hand-over, leader-following, recording — runs headless (``SDL_VIDEODRIVER=dummy``) as it
does with a person. Used by the tests, by ``bdi-ppl teleop --input scripted`` and for the README's
screenshot. In expert / demonstrate mode it syncs (A) and then holds B and moves the hand so that the agent
makes the expert's action (the D-pad channels are quantised to −1, 0, 1; the gripper button is pressed when
the expert's gripper command changes sign); in auto mode it lets go of B and holds Y.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bdi_ppl.envs.experts import WaypointExpert
from bdi_ppl.teleop.inputs import DEAD_ZONE, GRIP_BUTTONS

__all__ = ["ScriptedPerson"]


class ScriptedPerson:
    """:param human: the :class:`~bdi_ppl.teleop.human.HumanExpert` whose window it drives.
    :param rng: the expert's generator. :param kind: ``"mouse"`` (2-D tasks) or ``"gamepad"``.
    :param env: the task env; needed for a task without a 2-D layout (its registered expert is built on it).
    :param expert_options: the expert's options (e.g. ``noise_scale=0``)."""

    def __init__(self, human: Any, rng: np.random.Generator, *, kind: str = "mouse", env: Any = None,
                 **expert_options: Any) -> None:
        from bdi_ppl.envs.registry import make_expert

        if kind not in ("mouse", "gamepad"):
            raise ValueError(f"kind must be 'mouse' or 'gamepad'; got {kind!r}")
        if kind == "mouse" and human.layout is None:
            raise ValueError("kind 'mouse' (leader-following) is for the 2-D tasks only; use kind 'gamepad'")
        if human.layout is None and env is None:
            raise ValueError("env is needed for a task without a 2-D layout (its registered expert acts on it)")
        self.human, self.kind = human, kind
        self.expert = WaypointExpert(human.layout, rng, **expert_options) if human.layout is not None \
            else make_expert(env, rng, **expert_options)
        self._grip = 0.0
        self._key: tuple[int, int] | None = None
        self._episode = -1
        self._a = np.zeros(2)
        self._hand_px: tuple[int, int] | None = None
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None
        self._held: set[str] = set()

    def __call__(self) -> None:
        import pygame

        h = self.human
        s = h.current_state
        if s is None:
            return
        if h.episodes != self._episode:
            self._episode = h.episodes
            self.expert.reset(s)
        if self._key != (h.episodes, h.steps):  # a new step: the expert is queried once per step, in order
            self._key = (h.episodes, h.steps)
            self._a = self.expert.act(s)
        if h.mode == "auto":
            self._button("B", False)
            self._button("Y", True)
            return
        self._button("Y", False)
        if not h.synced:
            self._button("B", False)
            if self.kind == "mouse":
                self._hand_px = h.window.to_px(s[:2])
                self._post(pygame.MOUSEMOTION, pos=self._hand_px, rel=(0, 0), buttons=(0, 0, 0))
            self._anchor = (s[:2].copy(), h.window.to_cm(self._hand_px) if self.kind == "mouse" else None)
            self._button("A", True)
            self._button("B", True)
            return
        if self.kind == "mouse":
            p_sync, h_sync = self._anchor
            self._hand_px = h.window.to_px(h_sync + (s[:2] + self._a - p_sync))
            self._post(pygame.MOUSEMOTION, pos=self._hand_px, rel=(0, 0), buttons=(1, 0, 0))
        else:
            self._post_stick(h.mapping.command(self._a))

    def _post_stick(self, command: np.ndarray) -> None:
        """Gamepad events making the channel values ``command``: stick axes past the dead zone, the D-pad
        (quantised), the gripper button on a change of sign."""
        import pygame

        h = self.human
        value = dict(zip(h.mapping.channels, command, strict=True))
        for axis, (channel, sign) in h.inputs.pad_axes.items():
            v = sign * value[channel]
            v = 0.0 if v == 0 else np.sign(v) * (DEAD_ZONE + abs(v) * (1 - DEAD_ZONE))
            self._post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=axis, value=float(v))
        if h.inputs.pad_hat:
            hat = [0, 0]
            for i, channel in h.inputs.pad_hat.items():
                hat[i] = int(np.sign(value[channel])) if abs(value[channel]) >= 0.5 else 0
            self._post(pygame.JOYHATMOTION, joy=0, instance_id=0, hat=0, value=tuple(hat))
        if "grip" in value and np.sign(value["grip"]) != np.sign(self._grip) and value["grip"] != 0:
            self._grip = float(np.sign(value["grip"]))
            button = next(b for b, g in GRIP_BUTTONS.items() if g == self._grip)
            self._post(pygame.JOYBUTTONDOWN, joy=0, instance_id=0, button=button)
            self._post(pygame.JOYBUTTONUP, joy=0, instance_id=0, button=button)

    def _button(self, name: str, down: bool) -> None:
        import pygame

        if name != "A" and (name in self._held) == down:
            return
        (self._held.add if down else self._held.discard)(name)
        if self.kind == "mouse":
            button = {"A": 1, "B": 1, "Y": 3}[name]
            if name == "B" and down:
                return  # the left press (A) already holds B
            kind = pygame.MOUSEBUTTONDOWN if down else pygame.MOUSEBUTTONUP
            self._post(kind, pos=self._hand_px or (0, 0), button=button)
        else:
            kind = pygame.JOYBUTTONDOWN if down else pygame.JOYBUTTONUP
            self._post(kind, joy=0, instance_id=0, button={"A": 0, "B": 1, "Y": 3}[name])

    @staticmethod
    def _post(kind: int, **attrs: Any) -> None:
        import pygame

        pygame.event.post(pygame.event.Event(kind, **attrs))
