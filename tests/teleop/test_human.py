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


def test_banner_names_the_keys_of_the_device_in_every_mode():
    from bdi_ppl.teleop.inputs import button_help

    for mode in ("expert", "demonstrate", "auto"):
        assert "a / Enter" in button_help("keyboard", mode) or "y" in button_help("keyboard", mode)
    assert "b / Space" in button_help("keyboard", "expert") and "= y" in button_help("keyboard", "auto")
    assert "left click" in button_help("mouse", "demonstrate") and "right button" in button_help("mouse", "auto")
    assert "pad B" in button_help("gamepad", "expert") and "pad Y" in button_help("gamepad", "auto")
    with pytest.raises(ValueError, match="kind"):
        button_help("tablet", "auto")


def test_takeover_cue_result_message_and_flash_length(person):
    human, script, w = person
    seen = []
    w_draw = w.draw
    w.draw = lambda frame: (seen.append(frame), w_draw(frame))
    human.takeover_cue = Cue()
    answers = iter([False, True, False])
    gate = HandoverGate(lambda s: next(answers), human)
    s = np.array([5.0, 19.5])
    gate.reset()
    human.reset(s)
    y = ev(pygame.KEYDOWN, key=pygame.K_y, mod=0, unicode="y", scancode=0)
    script.queue = [[y]]
    human.act(s)  # auto
    hand = w.to_px(s)
    script.queue = [[ev(pygame.MOUSEBUTTONDOWN, pos=hand, button=1)],
                    [ev(pygame.MOUSEMOTION, pos=hand, rel=(0, 0), buttons=(1, 0, 0))]]
    human.act(s)  # the hand-over: flash + notice
    assert seen[-1].flash and "YOUR TURN" in seen[-1].notice and seen[-1].notice_kind == "handover"
    assert human._flash_until - human.clock() > 0.5  # the border stays >= 0.5 s
    script.queue = [[ev(pygame.MOUSEBUTTONUP, pos=hand, button=1)]]
    human.act(s)  # the robot takes over (Y is still held)
    assert human.mode == "auto" and human.takeover_cue.count == 1 and human.cue.count == 1
    assert "THE ROBOT TAKES OVER" in seen[-1].notice and not seen[-1].flash
    human.episode_end(s, "collision", False)
    assert seen[-1].notice.startswith("FAILED: collision") and seen[-1].notice_kind == "failure"
    human.episode_end(s, "success", True)
    assert seen[-1].notice.startswith("SUCCESS")
    human._draw(s, False)  # the result stays until the next episode starts
    assert seen[-1].notice.startswith("SUCCESS")
    human.reset(s)
    human._drawn = None
    human._draw(s, False)
    assert seen[-1].notice == ""


def test_result_holds_about_a_second_or_until_a(person):
    human, script, w = person
    human.fps = 20.0
    s = np.array([5.0, 19.5])
    human.reset(s)
    t = human.clock()
    human.episode_end(s, "success", True)
    assert 0.9 < human.clock() - t < 2.0
    pygame.event.post(ev(pygame.KEYDOWN, key=pygame.K_a, mod=0, unicode="a", scancode=0))
    t = human.clock()
    human.episode_end(s, "success", True)
    assert human.clock() - t < 0.3


def test_a_refit_runs_in_a_thread_under_a_fitting_notice(person):
    import threading
    import time

    human, script, w = person
    seen = []
    w_draw = w.draw
    w.draw = lambda frame: (seen.append(frame), w_draw(frame))
    s = np.array([5.0, 19.5])
    human.reset(s)
    human.current_state = s
    main = threading.get_ident()
    value, worker = human.fit(lambda x: (time.sleep(0.5), x, threading.get_ident())[1:], 7)
    assert value == 7 and worker != main
    assert any("fitting the policy" in f.notice and "s so far" in f.notice for f in seen)
    with pytest.raises(ZeroDivisionError):  # an error in the fit reaches the loop
        human.fit(lambda: 1 / 0)


def test_idle_waiting_sleeps_and_does_not_redraw_an_unchanged_frame(window):
    import time

    inp = PygameInput(window.to_cm, "mouse").open()
    human = HumanExpert(get_layout("aperture"), window, inp, fps=20.0, idle_timeout_s=1.0)
    frames = []
    w_draw = window.draw
    window.draw = lambda frame: (frames.append(frame), w_draw(frame))
    s = np.array([5.0, 19.5])
    human.reset(s)
    wall, cpu = time.perf_counter(), time.process_time()
    with pytest.raises(TeleopAborted, match="no input"):
        human.act(s)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert len(frames) <= 4  # the first frame, then a redraw every 0.5 s at most
    assert cpu / wall < 0.5  # sleeping, not spinning (a loose bound: the machine may be busy)


def test_no_noise_line_in_the_onpolicy_loop(person):
    human, script, w = person
    human.show_noise = False
    seen = []
    w_draw = w.draw
    w.draw = lambda frame: (seen.append(frame), w_draw(frame))
    s = np.array([5.0, 19.5])
    human.reset(s)
    human._noise, human._noise_seen = np.array([0.3, 0.0]), True
    human._draw(s, False)
    assert "noise" not in seen[-1].status and seen[-1].noise is None
    human.show_noise = None  # shown once a disturbance was seen
    human._draw(s, True)
    assert "injected noise" in seen[-1].status and seen[-1].noise is not None
