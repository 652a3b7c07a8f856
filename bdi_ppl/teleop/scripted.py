"""A scripted "person": the task's waypoint expert driving the window through pygame's event queue.

It posts the events a person's hand would make (mouse motion and clicks, or gamepad buttons and stick
motion) before each poll of :class:`~bdi_ppl.teleop.inputs.PygameInput`, so the whole interface — event
handling, A/B/Y hand-over, leader-following, recording — runs headless (``SDL_VIDEODRIVER=dummy``) as it
does with a person. Used by the tests, by ``bdi-ppl teleop --input scripted`` and for the README's
screenshot. In expert / demonstrate mode it syncs (A) and then holds B and moves the hand so that the agent
makes the waypoint expert's action; in auto mode it lets go of B and holds Y.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bdi_ppl.envs.experts import WaypointExpert
from bdi_ppl.teleop.inputs import DEAD_ZONE

__all__ = ["ScriptedPerson"]


class ScriptedPerson:
    """:param human: the :class:`~bdi_ppl.teleop.human.HumanExpert` whose window it drives.
    :param rng: the waypoint expert's generator. :param kind: ``"mouse"`` or ``"gamepad"``.
    :param expert_options: :class:`~bdi_ppl.envs.experts.WaypointExpert` options (e.g. ``noise_scale=0``)."""

    def __init__(self, human: Any, rng: np.random.Generator, *, kind: str = "mouse", **expert_options: Any) -> None:
        if kind not in ("mouse", "gamepad"):
            raise ValueError(f"kind must be 'mouse' or 'gamepad'; got {kind!r}")
        self.human, self.kind = human, kind
        self.expert = WaypointExpert(human.layout, rng, **expert_options)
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
        m = h.layout.max_action
        if self.kind == "mouse":
            p_sync, h_sync = self._anchor
            self._hand_px = h.window.to_px(h_sync + (s[:2] + self._a - p_sync))
            self._post(pygame.MOUSEMOTION, pos=self._hand_px, rel=(0, 0), buttons=(1, 0, 0))
        else:
            v = np.clip(self._a / m, -1.0, 1.0)
            v = np.where(v == 0, 0.0, np.sign(v) * (DEAD_ZONE + np.abs(v) * (1 - DEAD_ZONE)))  # past the dead zone
            self._post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=float(v[0]))
            self._post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=1, value=float(-v[1]))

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
