"""Recording every human episode as :class:`~bdi_ppl.data.Demonstrations`, saved after every episode.

:class:`Recorder` wraps the task env *inside* whatever a loop wraps it in (``Intervention``,
``DisturbanceInjection``), so it sees the action that reached the task (the executed ``a* + ε``, or the
robot's action in auto mode) and the outcome; the :class:`~bdi_ppl.teleop.human.HumanExpert` tells it the
person's label ``a*``, whether the person was in control and when. Only episodes the person took part in
are recorded (those whose ``reset`` was followed by ``HumanExpert.reset``); the loops' robot-only test
episodes pass through.

The recording (``Demonstrations``) holds per step the state, the label ``a*``, the executed action, the
next state, the speed, the mode flag ``expert_mode`` (True: the person was in control); per episode the
success; and in ``metadata``:

* ``demonstrator``, ``task``, ``input``, ``loop``, ``method``, ``started`` (ISO time of the session start);
* ``teleop.timestamps`` — per step, seconds since the session start (aligned with the transitions);
* ``teleop.episodes`` — per episode ``seed``, ``noise``, ``termination`` (``"aborted: <why>"`` for an
  episode cut short by the person or a lost device), ``handover`` (an on-policy episode with a gate),
  ``phase`` (e.g. ``"practice:open"``) and ``length``.

After every episode the whole recording is written to ``path`` (via a temporary file and a rename, so a
crash never leaves a half-written file); :meth:`Recorder.abort` keeps an unfinished episode.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bdi_ppl.data import Demonstrations, position_speed
from bdi_ppl.envs.registry import position_dims, task_name_of

__all__ = ["Recorder", "step_timestamps"]


def step_timestamps(demos: Demonstrations) -> np.ndarray:
    """``[N]`` seconds since the session start of every transition of a recording."""
    ts = demos.metadata.get("teleop", {}).get("timestamps")
    if ts is None or len(ts) != demos.num_transitions:
        raise ValueError("demos is not a teleoperation recording (metadata['teleop']['timestamps'] missing or "
                         "not one per transition)")
    return np.asarray(ts, dtype=np.float64)


class Recorder(gym.Wrapper):
    """A wrapper that records a person's episodes on ``env``.

    :param env: the task env.
    :param human: the :class:`~bdi_ppl.teleop.human.HumanExpert`.
    :param path: where the recording is saved (``.npz``).
    :param metadata: recording-level metadata (``loop``, ``method``, ``input``...).
    :param phase: the phase written into each episode's entry.
    """

    def __init__(self, env: gym.Env, human: Any, path: str | Path, *, metadata: dict | None = None,
                 phase: str = "") -> None:
        super().__init__(env)
        self.human, self.path, self.phase = human, Path(path), phase
        if self.path.suffix != ".npz":
            self.path = self.path.with_suffix(".npz")
        human.recorder = self
        self.metadata = {"kind": "human teleoperation", "demonstrator": human.demonstrator,
                         "task": task_name_of(env),
                         "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **dict(metadata or {})}
        self.episodes: list[Demonstrations] = []
        self.entries: list[dict[str, Any]] = []
        self.timestamps: list[float] = []
        self._open: dict[str, Any] | None = None
        self._reset_info: dict[str, Any] = {}
        self._state: np.ndarray | None = None
        self._robot_run = 0  # robot-only (test) episodes since the person's last episode
        self._robot_steps = 0

    # ------------------------------------------------------------------ gym API
    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        if self._open is not None and self._open["states"]:
            self._finish(None, False, cut=True)  # the caller cut the previous episode short
        self._open = None
        obs, info = self.env.reset(**kwargs)
        self._robot_run, self._robot_steps = self._robot_run + 1, 0
        self._state = np.asarray(obs, dtype=np.float64).copy()
        self._reset_info = {"seed": kwargs.get("seed"), "noise": (kwargs.get("options") or {}).get("noise", "train")}
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        ep = self._open
        if ep is not None:
            last = self.human.last
            if last is None or last.step != len(ep["states"]):
                raise RuntimeError("Recorder: the env stepped without the person acting for this step "
                                   "(wrap the task env in Recorder inside the loop's wrappers)")
            executed = np.asarray(action, dtype=np.float64).reshape(-1).copy()
            ep["states"].append(self._state)
            ep["labels"].append(last.label)
            ep["executed"].append(executed)
            ep["next_states"].append(np.asarray(obs, dtype=np.float64).copy())
            ep["modes"].append(last.expert)
            ep["times"].append(last.time)
            self.human.observe(obs, executed, last)
        else:  # a robot-only episode (the loop testing its policy): the window shows its progress
            self._robot_steps += 1
            if callable(getattr(self.human, "robot_step", None)):
                self.human.robot_step(obs, self._robot_run, self._robot_steps)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        if ep is not None and (terminated or truncated):
            self._finish(info.get("termination"), bool(info.get("is_success", False)))
            self.human.episode_end(obs, info.get("termination"), bool(info.get("is_success", False)))
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ called by the HumanExpert
    def begin_episode(self, *, handover: bool) -> None:
        self._robot_run = 0
        self._open = {"states": [], "labels": [], "executed": [], "next_states": [], "modes": [], "times": [],
                      "handover": bool(handover)}

    # ------------------------------------------------------------------ recording
    def abort(self, reason: str) -> Path | None:
        """Keep the unfinished episode (if it has a step) as failed, ``termination = "aborted: <reason>"``,
        and save. Returns the file, or None if nothing was recorded."""
        if self._open is not None and self._open["states"]:
            self._finish(f"aborted: {reason}", False, cut=True)
        self._open = None
        return self.path if self.episodes else None

    def recording(self) -> Demonstrations:
        """Every finished (or aborted) episode so far, as one record."""
        if not self.episodes:
            raise ValueError("nothing recorded yet: no episode with the person has taken a step")
        cat = Demonstrations.concatenate(self.episodes)
        meta = {**self.metadata, "teleop": {"timestamps": list(self.timestamps), "episodes": list(self.entries)}}
        return Demonstrations(**{k: getattr(cat, k) for k in Demonstrations._ARRAYS}, metadata=meta)

    def save(self) -> Path:
        tmp = self.path.with_name(self.path.stem + ".partial.npz")
        self.recording().save(tmp)
        os.replace(tmp, self.path)
        return self.path

    def _finish(self, termination: str | None, success: bool, *, cut: bool = False) -> None:
        ep, self._open = self._open, None
        s, ns = np.array(ep["states"]), np.array(ep["next_states"])
        n = len(s)
        self.episodes.append(Demonstrations(
            states=s, actions=np.array(ep["labels"]), executed_actions=np.array(ep["executed"]), next_states=ns,
            speeds=position_speed(s, ns, pos_dims=position_dims(self.env)), expert_mode=np.array(ep["modes"], bool),
            episode=np.zeros(n, np.int64), success=np.array([success])))
        self.timestamps.extend(float(t) for t in ep["times"])
        self.entries.append({**self._reset_info, "termination": termination, "cut": cut,
                             "handover": ep["handover"], "phase": self.phase, "length": n})
        self.save()
