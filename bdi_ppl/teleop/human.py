"""The person as an :class:`~bdi_ppl.protocols.Expert`, and the hand-over of Figure 3.8.

:class:`HumanExpert` has the scripted experts' interface (``reset(state)``, ``act(state)``,
``would_intervene(state)``), so :func:`~bdi_ppl.loops.onpolicy.run_onpolicy_loop` and
:func:`~bdi_ppl.loops.disturbance.run_disturbance_loop` run with a person unchanged. ``act`` shows the state
in the window and waits for the person:

* **A** synchronises: the hand's current position is registered to the agent's current position (the 2-D
  version of snapping the end effector to the hand-held ring; the agent does not jump).
* While **B** is held the agent follows the hand. Mouse (leader-following, chapter 3): the action is the
  hand's displacement since the sync minus the agent's, ``a = clip(p_sync + (h − h_sync) − p, ±max_action)``,
  so the hand's speed is the agent's speed (2-D tasks only). Keyboard / gamepad (velocity joystick, chapter 4):
  ``a = stick · scale`` with one stick channel per action coordinate — the task's
  :class:`~bdi_ppl.teleop.velocity.VelocityMapping` (x, y for a 2-D task; x, y, z, rotations and a gripper
  for a UR5e task). Releasing B stops the agent (``act`` does not return, so no step is taken)
  and the sync is lost: press A again.
* In auto mode the robot's policy acts, one step per ``act`` while **Y** is held (``require_y``, the
  thesis's safety button for verification runs). The agent is out of the person's hands, so the sync is
  dropped; the next hand-over starts with A again.

The mode comes from :class:`HandoverGate`, the on-policy loop's gate wrapped by :class:`HumanMethod`: the
gate is asked once per step, in ``act`` (before the person acts, so the window shows the mode of the step
being taken), and the loop's own query for that state gets the same answer. A switch auto → expert is the
hand-over request: the window's border turns red for ``flash_s`` (1 s), a notice says "YOUR TURN" and
:class:`~bdi_ppl.teleop.cue.ToneCue` sounds. The switch back (expert → auto) is the take-over: the banner turns
blue, a notice says "THE ROBOT TAKES OVER" and ``takeover_cue`` sounds (a lower tone). Without a gate (expert
demonstrations, disturbance injection) the person is always in control ("demonstrate").

What else the window tells the person: the banner's first line names each button's job and its key or button
on the input device in use (:func:`~bdi_ppl.teleop.inputs.button_help`); at the end of an episode "SUCCESS" or
"FAILED: <why>" stays on screen until the next episode starts (the person has ``result_hold_s``, 1 s, to read
it; A goes on at once); while the loop refits the policy (:meth:`HumanExpert.busy`, used by
:class:`HumanMethod`) the fit runs in a thread and the window shows "fitting the policy…" with the seconds
so far, and while it tests the policy on robot-only episodes it shows their progress
(:meth:`HumanExpert.robot_step`); the window stays responsive (Escape, closing it) throughout. The injected
disturbance is shown only where there is one (``show_noise``).

Waiting for the person costs little: the window is polled ``IDLE_HZ`` (30) times a second with a sleep in
between, and a frame is drawn again only when what it shows changed (or every ``REDRAW_S`` s).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bdi_ppl.data import Demonstrations
from bdi_ppl.envs.layouts import Layout
from bdi_ppl.protocols import Expert, Gate, Policy
from bdi_ppl.teleop.inputs import InputState, PygameInput, TeleopAborted, button_help, button_name
from bdi_ppl.teleop.velocity import VelocityMapping
from bdi_ppl.teleop.window import Frame, TeleopWindow

__all__ = ["HumanExpert", "HandoverGate", "HumanMethod", "StepInput"]

#: polls a second while waiting for the person (the loop sleeps in between)
IDLE_HZ = 30.0
#: an unchanged frame is drawn again after this long (s), e.g. after the window was uncovered
REDRAW_S = 0.5
#: the hand-over / take-over notices stay this long (s)
NOTICE_S = 1.5
#: frames a second of the "fitting…" / "testing…" progress notices
BUSY_HZ = 10.0


@dataclass(frozen=True)
class StepInput:
    """What the person did at one step: the action ``label`` (the task's units), whether the person was in control
    (``expert``), the time (s since the session started)."""

    label: np.ndarray
    expert: bool
    time: float
    step: int


class HumanExpert:
    """A person at the window, as an ``Expert`` (see the module docstring).

    :param task: a 2-D task's :class:`~bdi_ppl.envs.layouts.Layout` (its ``max_action``) or any task's
        :class:`~bdi_ppl.teleop.velocity.VelocityMapping` (:func:`~bdi_ppl.teleop.velocity.velocity_mapping`).
    :param window: an opened :class:`~bdi_ppl.teleop.window.TeleopWindow` (2-D) or
        :class:`~bdi_ppl.teleop.arm_window.ArmWindow` (UR5e); ``window.position(state)`` is what the trace draws.
    :param inputs: an opened :class:`~bdi_ppl.teleop.inputs.PygameInput`.
    :param cue: the audible hand-over cue (``play()``); None for none.
    :param takeover_cue: the audible cue when the robot takes over again; None for none.
    :param flash_s: how long the hand-over's red border shows (s, >= 0.5 to be seen).
    :param result_hold_s: how long the episode's "SUCCESS" / "FAILED" message holds the window before the next
        episode (s; A goes on at once; not with ``fps=None``, i.e. scripted input).
    :param show_noise: show the injected disturbance (its arrow and size); None: once one was seen.
    :param fps: steps per second while the person drives (None: as fast as the input comes, for scripts).
    :param require_y: in auto mode the robot moves only while Y is held.
    :param idle_timeout_s: give up (:class:`~bdi_ppl.teleop.inputs.TeleopAborted`) after this long waiting
        for the person within one step (None: wait; the person can close the window or press Escape).
    :param demonstrator: the person's id, written into the recording.
    """

    def __init__(self, task: Layout | VelocityMapping, window: TeleopWindow, inputs: PygameInput, *, cue: Any = None,
                 fps: float | None = 20.0, require_y: bool = True, idle_timeout_s: float | None = None,
                 demonstrator: str = "anonymous", clock: Callable[[], float] = time.monotonic,
                 takeover_cue: Any = None, flash_s: float = 1.0, result_hold_s: float = 1.0,
                 show_noise: bool | None = None) -> None:
        if isinstance(task, Layout):
            layout, mapping = task, VelocityMapping.planar_task(task.max_action, task.name)
        elif isinstance(task, VelocityMapping):
            layout, mapping = None, task
        else:
            raise TypeError(f"task must be a Layout or a VelocityMapping; got {type(task).__name__}")
        if inputs.leader_following and not mapping.planar:
            raise ValueError(f"inputs: mouse leader-following is for the 2-D tasks only; task {mapping.task!r} has "
                             f"action channels {mapping.channels}: use keyboard or gamepad input")
        if tuple(getattr(inputs, "channels", mapping.channels)) != mapping.channels:
            raise ValueError(f"inputs.channels {inputs.channels} must be the task's {mapping.channels}")
        if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
            raise ValueError(f"fps must be a number > 0 or None; got {fps!r}")
        if idle_timeout_s is not None and not idle_timeout_s > 0:
            raise ValueError(f"idle_timeout_s must be > 0 or None; got {idle_timeout_s!r}")
        if not isinstance(demonstrator, str) or not demonstrator.strip():
            raise ValueError(f"demonstrator must be a non-empty string; got {demonstrator!r}")
        for name, v in (("flash_s", flash_s), ("result_hold_s", result_hold_s)):
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number of seconds >= 0; got {v!r}")
        self.takeover_cue, self.flash_s, self.result_hold_s = takeover_cue, float(flash_s), float(result_hold_s)
        self.show_noise = show_noise
        self.test_episodes: int | None = None  # the loop's robot-only test episodes per test (for the progress)
        self.fits = 0
        self.layout, self.mapping, self.window, self.inputs, self.cue = layout, mapping, window, inputs, cue
        self.fps, self.require_y, self.idle_timeout_s = fps, require_y, idle_timeout_s
        self.demonstrator, self.clock = demonstrator, clock
        self.t0 = clock()
        self.recorder: Any = None  # set by Recorder
        self.mode = "demonstrate"
        self.synced = False
        self.steps = 0
        self.episodes = 0
        self.current_state: np.ndarray | None = None
        self.last: StepInput | None = None
        self._gate: HandoverGate | None = None
        self._next_gate: HandoverGate | None = None
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None
        self._b_held = False
        self._flash_until = -np.inf
        self._notice: tuple[str, str, float] | None = None  # (text, kind, shown until)
        self._drawn: tuple[Any, float] | None = None  # (what the last frame showed, when)
        self._busy_drawn = -np.inf
        self._noise_seen = False
        self._trace: list[tuple[np.ndarray, bool]] = []
        self._noise: np.ndarray | None = None
        self._last_step_time = -np.inf
        self._input: InputState | None = None

    # ------------------------------------------------------------------ Expert protocol
    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state``; a :class:`HandoverGate` reset just before makes it a hand-over
        episode."""
        s = self._check(state)
        self._gate, self._next_gate = self._next_gate, None
        self.mode = "demonstrate" if self._gate is None else "auto"
        self.synced, self._anchor, self._flash_until, self.steps = False, None, -np.inf, 0
        self._notice = None
        self._trace, self._noise = [(self._position(s), True)], None
        self.episodes += 1
        if self.recorder is not None:
            self.recorder.begin_episode(handover=self._gate is not None)

    def act(self, state: np.ndarray) -> np.ndarray:
        """Show ``state``, wait until the person drives (or lets the robot run), return the action."""
        s = self._check(state)
        self.current_state = s
        mode = self._mode_at(s)
        if mode == "expert" and self.mode != "expert":  # the hand-over request
            self._flash_until = self.clock() + self.flash_s
            a, b = (button_name(self.inputs.kind, k) for k in "AB")
            how = "click and keep the button down" if self.inputs.leader_following else f"press {a}, then hold {b}"
            self._say(f"YOUR TURN: the robot asks for help\n{how}", "handover", NOTICE_S)
            if self.cue is not None:
                self.cue.play()
        if mode == "auto" and self.mode != "auto":
            self.synced, self._anchor = False, None
            if self.mode == "expert":  # the robot takes over again: the hand-over request is over
                self._flash_until = -np.inf
                y = button_name(self.inputs.kind, "Y")
                self._say(f"THE ROBOT TAKES OVER\nhold {y} to let it run", "takeover", NOTICE_S)
                if self.takeover_cue is not None:
                    self.takeover_cue.play()
        self.mode = mode
        waited = self.clock()
        while True:
            inp = self.inputs.poll()
            self._input = inp
            just_synced = self._buttons(inp, s)
            following = self.synced and "B" in inp.held
            if mode == "auto":
                ready = following or not self.require_y or "Y" in inp.held
            else:
                ready = following and not just_synced
            self._draw(s, following)
            if ready:
                break
            if inp.pressed:  # a button press is input: the idle time counts from after its frame is drawn
                waited = self.clock()
            if self.idle_timeout_s is not None and self.clock() - waited > self.idle_timeout_s:
                raise TeleopAborted(f"no input from the person for {self.idle_timeout_s:g} s")
            self._idle()
        a = self._action(s, inp) if following else np.zeros(self.mapping.dim)
        self._pace()
        self.last = StepInput(a.copy(), mode != "auto", self._last_step_time - self.t0, self.steps)
        self.steps += 1
        return a

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's human gating: the person takes over by synchronising and holding B."""
        self._check(state)
        return bool(self.synced and self._input is not None and "B" in self._input.held)

    # ------------------------------------------------------------------ called by the Recorder
    def observe(self, next_state: np.ndarray, executed: np.ndarray, step: StepInput) -> None:
        """The step's outcome: extend the trace; the injected disturbance is executed − label."""
        self._trace.append((self._position(np.asarray(next_state, dtype=np.float64)), step.expert))
        self._noise = (np.asarray(executed, dtype=np.float64) - step.label) if step.expert else None
        self._noise_seen |= self._noise is not None and bool(np.any(self._noise != 0))

    def episode_end(self, final_state: np.ndarray, termination: str | None, success: bool | None = None) -> None:
        """Show "SUCCESS" or "FAILED: <termination>" until the next episode starts, and give the person
        ``result_hold_s`` to read it (A goes on at once)."""
        ok = termination == "success" if success is None else bool(success)
        self._flash_until = -np.inf
        text = "SUCCESS" if ok else f"FAILED: {termination or 'episode over'}"
        self._say(f"{text}\nnext episode in a moment", "success" if ok else "failure", np.inf)
        s = np.asarray(final_state, dtype=np.float64)
        status = f"{self.demonstrator}   episode {self.episodes} ended: {termination}"
        self._draw(s, False, status=status)
        if self.fps is None:
            return
        end = self.clock() + self.result_hold_s
        while self.clock() < end:
            if "A" in self.inputs.poll(scripted=False).pressed:
                break
            self._draw(s, False, status=status)
            time.sleep(1.0 / IDLE_HZ)

    def busy(self, message: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)`` in a worker thread while the window shows ``message`` with the seconds so
        far (and stays responsive: Escape or closing the window stops the session). Returns what ``fn``
        returns; raises what it raises."""
        out: dict[str, Any] = {}

        def work() -> None:
            try:
                out["value"] = fn(*args, **kwargs)
            except BaseException as e:  # re-raised in the caller's thread
                out["error"] = e

        worker = threading.Thread(target=work, name="bdi_ppl-teleop-busy", daemon=True)
        t0 = self.clock()
        worker.start()
        while True:
            worker.join(1.0 / BUSY_HZ)
            if not worker.is_alive():
                break
            self._busy(f"{message}\n{self.clock() - t0:.0f} s so far", force=True)
        if "error" in out:
            raise out["error"]
        return out["value"]

    def fit(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """A refit of the policy (``fn(*args, **kwargs)``) under a "fitting the policy…" notice."""
        self.fits += 1
        return self.busy(f"fitting the policy (fit {self.fits})...", fn, *args, **kwargs)

    def robot_step(self, state: np.ndarray, run: int, step: int) -> None:
        """A step of a robot-only (test) episode: the window shows the robot there and the tests' progress
        (at most ``BUSY_HZ`` frames a second)."""
        of = f" of {self.test_episodes}" if self.test_episodes else ""
        self._busy(f"testing the policy...\nrun {run}{of}, step {step}", np.asarray(state, dtype=np.float64))

    # ------------------------------------------------------------------ internals
    def _mode_at(self, s: np.ndarray) -> str:
        if self._gate is None:
            return "demonstrate"
        return "expert" if self._gate.decide(s) else "auto"

    def _buttons(self, inp: InputState, s: np.ndarray) -> bool:
        """A syncs; releasing B drops the sync. Returns True if this poll synced."""
        if self._b_held and "B" not in inp.held:
            self.synced, self._anchor = False, None
        self._b_held = "B" in inp.held
        if "A" in inp.pressed:
            if self.inputs.leader_following and inp.pointer is None:
                return False  # the hand has not been seen yet
            self.synced = True
            self._anchor = (s[:2].copy(), None if inp.pointer is None else inp.pointer.copy())
            return True
        return False

    def _position(self, s: np.ndarray) -> np.ndarray:
        where = getattr(self.window, "position", None)
        return np.array(where(s) if where is not None else s[:2], dtype=np.float64)

    def _action(self, s: np.ndarray, inp: InputState) -> np.ndarray:
        if self.inputs.leader_following:
            m = np.asarray(self.mapping.scale)
            p_sync, h_sync = self._anchor
            target = p_sync + (inp.pointer - h_sync)
            return np.clip(target - s[:2], -m, m)
        return self.mapping.action(inp.stick)

    def _say(self, text: str, kind: str, seconds: float) -> None:
        self._notice = (text, kind, self.clock() + seconds)

    def _busy(self, text: str, state: np.ndarray | None = None, *, force: bool = False) -> None:
        """A progress notice over the last state shown (or ``state``); watches for Escape / window closed."""
        now = self.clock()
        if not force and now - self._busy_drawn < 1.0 / BUSY_HZ:
            return
        self._busy_drawn = now
        self.inputs.poll(scripted=False)
        s = self.current_state if state is None else state
        if s is None:
            return
        trace = self._trace if state is None else []
        self.window.draw(Frame(self._position(s), "auto" if state is not None else self.mode,
                               f"{self.demonstrator}   please wait", trace, None, None, False,
                               self._help(), text, "busy"))
        self._drawn = None

    def _help(self) -> str:
        return button_help(self.inputs.kind, self.mode, verb="follow" if self.inputs.leader_following else "drive")

    def _draw(self, s: np.ndarray, following: bool, status: str | None = None) -> None:
        hand = None
        show_noise = self._noise_seen if self.show_noise is None else self.show_noise
        if following and self.inputs.leader_following and self._anchor is not None:
            hand = self._anchor[0] + (self._input.pointer - self._anchor[1])
        if status is None:
            what = "following" if following else ("synced: hold B" if self.synced else "press A to sync")
            if self.mode == "auto":
                what = "robot running" if following or not self.require_y or "Y" in self._input.held else "hold Y"
            noise = "" if self._noise is None or not show_noise else \
                f"   injected noise |e| = {np.linalg.norm(self._noise[list(self.mapping.translation)]):.3g} " \
                f"{self.mapping.units}"
            status = f"{self.demonstrator}   episode {self.episodes}  step {self.steps}   {what}{noise}"
        now = self.clock()
        notice = self._notice if self._notice is not None and now < self._notice[2] else None
        flash = now < self._flash_until
        frame = Frame(self._position(s), self.mode, status, self._trace, hand,
                      self._noise if show_noise else None, flash, self._help(), *(notice[:2] if notice else ("",)))
        shown = (frame.mode, frame.status, len(frame.trace), None if hand is None else tuple(hand), flash,
                 frame.notice, tuple(frame.position), frame.help)
        if self._drawn is not None and self._drawn[0] == shown and now - self._drawn[1] < REDRAW_S:
            return  # nothing changed: no need to draw it again
        self.window.draw(frame)
        self._drawn = (shown, now)

    def _idle(self) -> None:
        """Between polls while waiting for the person: sleep (no sleep with ``fps=None``, scripted input)."""
        if self.fps is not None:
            time.sleep(1.0 / IDLE_HZ)

    def _pace(self) -> None:
        """Wait for this step's slot: steps are ``1 / fps`` apart, on a fixed schedule (the env's step and the
        drawing happen within the period, not after it); a late step starts the schedule again from now."""
        now = self.clock()
        if self.fps is None:
            self._last_step_time = now
            return
        due = self._last_step_time + 1.0 / self.fps
        if due > now:
            time.sleep(due - now)
            self._last_step_time = due
        else:
            self._last_step_time = now

    @staticmethod
    def _check(state: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1 or s.shape[0] < 2 or not np.all(np.isfinite(s)):
            raise ValueError(f"state must be a finite 1-D array of the task's state (>= 2 entries); got shape "
                             f"{s.shape}")
        return s


class HandoverGate:
    """A gate whose decision the person's window knows before the person acts (see the module docstring).

    ``decide(s)`` asks the wrapped gate (once) and remembers the answer; the loop's ``gate(s)`` for the same
    state returns it. Any other attribute (a threshold gate's ``calibration``) is the wrapped gate's.
    """

    def __init__(self, gate: Gate, human: HumanExpert) -> None:
        if not callable(gate):
            raise TypeError(f"gate must be callable (state -> bool); got {type(gate).__name__}")
        self.gate, self.human = gate, human
        self._cached: tuple[np.ndarray, bool] | None = None

    def __getattr__(self, name: str) -> Any:
        if name in ("gate", "human", "_cached"):
            raise AttributeError(name)
        return getattr(self.gate, name)

    def reset(self) -> None:
        if callable(getattr(self.gate, "reset", None)):
            self.gate.reset()
        self._cached = None
        self.human._next_gate = self

    def decide(self, state: np.ndarray) -> bool:
        s = np.asarray(state, dtype=np.float64)
        mode = bool(self.gate(s))
        self._cached = (s.copy(), mode)
        return mode

    def __call__(self, state: np.ndarray, *args: Any) -> bool:
        c, self._cached = self._cached, None
        if c is not None and np.array_equal(c[0], np.asarray(state, dtype=np.float64)):
            return c[1]
        return bool(self.gate(state, *args))


class HumanMethod:
    """A loop's method seen through the person's window: an on-policy method's gates are
    :class:`HandoverGate`\\ s bound to ``human``; its fits (``fit``, and a disturbance method's
    ``next_disturbance``) are the wrapped method's, run under :meth:`HumanExpert.fit`'s "fitting…" notice.
    Any other attribute is the wrapped method's."""

    def __init__(self, method: Any, human: HumanExpert) -> None:
        self.method, self.human = method, human

    def __getattr__(self, name: str) -> Any:
        if name in ("method", "human"):
            raise AttributeError(name)
        return getattr(self.method, name)

    def fit(self, *args: Any, **kwargs: Any) -> Policy:
        return self.human.fit(self.method.fit, *args, **kwargs)

    def next_disturbance(self, *args: Any, **kwargs: Any) -> Any:
        return self.human.busy("estimating the disturbance...", self.method.next_disturbance, *args, **kwargs)

    def gate(self, iteration: int, policy: Policy, demos: Demonstrations, expert: Expert,
             rng: np.random.Generator) -> Gate:
        return HandoverGate(self.method.gate(iteration, policy, demos, expert, rng), self.human)
