"""HumanExpert's Figure 3.8 semantics with posted events: A sync, B follow (hand speed = agent speed),
B release stops and unsyncs, the hand-over gate asked once per step, the cue on auto -> expert."""

from __future__ import annotations

import numpy as np
import pygame
import pytest

from bdi_ppl.envs.layouts import get_layout
from bdi_ppl.teleop.human import HandoverGate, HumanExpert
from bdi_ppl.teleop.inputs import PygameInput, TeleopAborted


class Script:
    """Posts the queued event lists, one list per poll."""

    def __init__(self):
        self.queue: list[list[pygame.event.Event]] = []

    def __call__(self):
        for e in self.queue.pop(0) if self.queue else []:
            pygame.event.post(e)


class Cue:
    count = 0

    def play(self):
        self.count += 1


@pytest.fixture
def person(window):
    script = Script()
    inp = PygameInput(window.to_cm, "mouse", before_poll=script).open()
    human = HumanExpert(get_layout("aperture"), window, inp, cue=Cue(), fps=None, idle_timeout_s=0.3)
    return human, script, window


def ev(kind, **kw):
    return pygame.event.Event(kind, **kw)


def test_leader_following_moves_the_agent_by_the_hand_displacement(person):
    human, script, w = person
    s = np.array([5.0, 19.5])
    human.reset(s)
    hand = w.to_px([10.0, 10.0])  # anywhere: the sync registers the hand to the agent
    script.queue = [[ev(pygame.MOUSEMOTION, pos=hand, rel=(0, 0), buttons=(0, 0, 0)),
                     ev(pygame.MOUSEBUTTONDOWN, pos=hand, button=1)],
                    [ev(pygame.MOUSEMOTION, pos=(hand[0] + 10, hand[1] - 5), rel=(0, 0), buttons=(1, 0, 0))]]
    a = human.act(s)
    assert np.allclose(a, [10 / w.px_per_cm, 5 / w.px_per_cm])  # 10 px right, 5 px up = 0.4, 0.2 cm
    assert human.last.expert and human.steps == 1


def test_releasing_b_stops_the_agent_and_drops_the_sync(person):
    human, script, w = person
    s = np.array([5.0, 19.5])
    human.reset(s)
    hand = w.to_px(s)
    script.queue = [[ev(pygame.MOUSEBUTTONDOWN, pos=hand, button=1)],
                    [ev(pygame.MOUSEMOTION, pos=hand, rel=(0, 0), buttons=(1, 0, 0))],
                    [ev(pygame.MOUSEBUTTONUP, pos=hand, button=1)]]
    human.act(s)
    assert human.synced
    with pytest.raises(TeleopAborted, match="no input"):  # released: act waits (no step) until idle timeout
        human.act(s)
    assert not human.synced and human.steps == 1


def test_handover_gate_is_asked_once_per_step_and_the_cue_sounds(person):
    human, script, w = person
    calls = []

    def inner(state):
        calls.append(state.copy())
        return len(calls) >= 2  # auto first, then the expert is asked for

    gate = HandoverGate(inner, human)
    s = np.array([5.0, 19.5])
    gate.reset()
    human.reset(s)
    script.queue = [[ev(pygame.KEYDOWN, key=pygame.K_y, mod=0, unicode="y", scancode=0)]]
    assert np.array_equal(human.act(s), [0.0, 0.0]) and human.mode == "auto"  # Y held: the robot runs
    assert gate(s) is False and len(calls) == 1  # the loop's query gets the cached answer
    hand = w.to_px(s)
    script.queue = [[ev(pygame.MOUSEBUTTONDOWN, pos=hand, button=1)],
                    [ev(pygame.MOUSEMOTION, pos=hand, rel=(0, 0), buttons=(1, 0, 0))]]
    human.act(s)
    assert human.mode == "expert" and human.cue.count == 1 and gate(s) is True and len(calls) == 2
    assert human.would_intervene(s)


def test_bad_arguments_are_named(window):
    inp = PygameInput(window.to_cm, "mouse")
    with pytest.raises(ValueError, match="fps"):
        HumanExpert(get_layout("aperture"), window, inp, fps=0)
    with pytest.raises(ValueError, match="demonstrator"):
        HumanExpert(get_layout("aperture"), window, inp, demonstrator=" ")
    with pytest.raises(TypeError, match="gate must be callable"):
        HandoverGate(3, None)
