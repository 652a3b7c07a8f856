"""One human study session on a 2-D task: window, input, (practice), a loop with the person as the expert,
the recording (``.npz``, saved after every episode) and its Minari export — what ``bdi-ppl teleop`` runs.

Run folder ``out``:

* ``recording.npz`` — every episode the person took part in (:mod:`bdi_ppl.teleop.recorder`);
* ``practice.npz`` — the practice episodes (with ``practice=True``);
* ``result.json`` — the loop's metrics (as a study's per-seed result) and the session's settings;
* ``minari/`` — the recording as a Minari dataset (unless ``$MINARI_DATASETS_PATH`` says elsewhere).

If the person stops (window closed, Escape), the gamepad is unplugged or the run is interrupted, the
episode so far is kept in ``recording.npz`` (and exported) and :class:`SessionStopped` says where.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bdi_ppl.seeding import spawn

__all__ = ["run_teleop", "SessionStopped", "SessionOutcome", "INPUTS", "render_screenshot"]

INPUTS = ("mouse", "keyboard", "gamepad", "scripted", "scripted-gamepad")


class SessionStopped(RuntimeError):
    """The session ended early; the message says why and where the recording is."""


@dataclass
class SessionOutcome:
    folder: Path
    recording: Path | None
    minari: Path | None
    metrics: dict[str, Any] = field(default_factory=dict)
    practice: list[Any] = field(default_factory=list)


def _check_task(task: str):
    from bdi_ppl.envs.registry import get_task

    spec = get_task(task)
    if not spec.layout:
        raise ValueError(f"task must be a 2-D task for teleoperation; got {task!r} (the UR5e passive-viewer "
                         "teleoperation is not implemented yet)")
    return spec


def _loop_config(loop: str, options: dict[str, Any]):
    from bdi_ppl.loops.disturbance import DisturbanceLoopConfig
    from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig

    cls = OnPolicyLoopConfig if loop == "onpolicy" else DisturbanceLoopConfig
    known = set(cls.__dataclass_fields__)
    bad = sorted(set(options) - known)
    if bad:
        raise ValueError(f"loop_options has unknown key(s) {bad} for the {loop} loop; known: {sorted(known)}")
    return cls(**options)


def _export(recorder: Any, task: str, env: Any, folder: Path) -> Path | None:
    from bdi_ppl.envs.registry import get_task
    from bdi_ppl.teleop.minari_io import dataset_id_for, to_minari

    if not recorder.episodes:
        return None
    dataset_id = dataset_id_for(task, recorder.human.demonstrator)
    root = os.environ.get("MINARI_DATASETS_PATH")
    if root is None:
        root = str(folder / "minari")
        shutil.rmtree(Path(root) / dataset_id, ignore_errors=True)  # this run folder's own export, rewritten
    return to_minari(recorder.recording(), dataset_id, observation_space=env.observation_space,
                     action_space=env.action_space, env_id=get_task(task).env_id, datasets_path=root)


def run_teleop(task: str, loop: str, method: str, out: str | Path, *, demonstrator: str = "anonymous",
               input_kind: str = "mouse", practice: bool = False, seed: int = 0, fps: float | None = 20.0,
               require_y: bool = True, idle_timeout_s: float | None = None,
               loop_options: dict[str, Any] | None = None, hyperparameters: dict[str, Any] | None = None,
               export_minari: bool = True) -> SessionOutcome:
    """Run a session (see the module docstring). ``input_kind`` is one of :data:`INPUTS` (``scripted``: the
    task's waypoint expert posts the mouse events, for trying the interface headless); ``loop_options`` go to
    the loop's config (``num_initial_demos``, ``pairs_per_iteration``, ...), ``hyperparameters`` to the method."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.methods import LOOPS, build_method
    from bdi_ppl.teleop.cue import ToneCue
    from bdi_ppl.teleop.human import HumanExpert, HumanMethod
    from bdi_ppl.teleop.inputs import PygameInput, TeleopAborted
    from bdi_ppl.teleop.practice import run_practice
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.scripted import ScriptedPerson
    from bdi_ppl.teleop.window import TeleopWindow

    _check_task(task)
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}; got {loop!r}")
    if input_kind not in INPUTS:
        raise ValueError(f"input_kind must be one of {INPUTS}; got {input_kind!r}")
    cfg = _loop_config(loop, dict(loop_options or {}))
    meth = build_method(loop, method, hyperparameters)  # an unknown method name lists the known ones
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    env = make_task(task)
    layout = env.unwrapped.layout
    rng_person, rng_practice = spawn(seed + 7919, 2)
    window = TeleopWindow(layout).open()
    scripted = input_kind.startswith("scripted")
    kind = {"scripted": "mouse", "scripted-gamepad": "gamepad"}.get(input_kind, input_kind)
    try:
        inputs = PygameInput(window.to_cm, kind, joystick=object() if scripted and kind == "gamepad" else None).open()
        human = HumanExpert(layout, window, inputs, cue=ToneCue(), fps=None if scripted else fps,
                            require_y=require_y, idle_timeout_s=idle_timeout_s, demonstrator=demonstrator)
        if scripted:
            inputs.before_poll = ScriptedPerson(human, rng_person, kind=kind)
        settings = {"loop": loop, "method": method, "input": input_kind, "seed": seed}
        outcome = SessionOutcome(folder, None, None)
        recorder = None
        try:
            if practice:
                outcome.practice = run_practice(human, layout, folder / "practice.npz", rng_practice,
                                                metadata=settings)
                if not outcome.practice[-1].passed:
                    raise SessionStopped(f"practice stopped at level {outcome.practice[-1].name!r} without "
                                         "5 successes in a row; practice episodes are in {folder / 'practice.npz'}")
            recorder = Recorder(env, human, folder / "recording.npz", metadata=settings, phase=loop)
            if loop == "onpolicy":
                from bdi_ppl.loops.onpolicy import run_onpolicy_loop

                result = run_onpolicy_loop(recorder, human, HumanMethod(meth, human), cfg, seed)
            else:
                from bdi_ppl.loops.disturbance import run_disturbance_loop

                result = run_disturbance_loop(recorder, human, meth, cfg, seed)
        except (TeleopAborted, KeyboardInterrupt) as e:
            why = str(e) or type(e).__name__
            saved = recorder.abort(why) if recorder is not None else None
            if export_minari and recorder is not None and recorder.episodes:
                _export(recorder, task, env, folder)
            where = f"the recording so far ({len(recorder.episodes)} episode(s)) is saved in {saved}" if saved \
                else "nothing was recorded"
            raise SessionStopped(f"teleoperation stopped: {why}; {where}") from e
        outcome.recording = recorder.save() if recorder.episodes else None
        outcome.metrics = {**result.to_dict(), **settings, "task": task, "demonstrator": demonstrator,
                           "practice": [vars(p) for p in outcome.practice]}
        (folder / "result.json").write_text(json.dumps(outcome.metrics, indent=2, default=float))
        if export_minari:
            outcome.minari = _export(recorder, task, env, folder)
        return outcome
    finally:
        window.close()
        env.close()


def render_screenshot(task: str, path: str | Path, *, steps: int = 70, seed: int = 0) -> Path:
    """One frame of the window mid-episode, drawn headless if need be (``SDL_VIDEODRIVER=dummy``): a scripted
    person demonstrating under a constant injected disturbance (σ = 0.1 cm/step), so the trace, the hand and
    the noise arrow show. Writes a PNG."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.envs.wrappers import DisturbanceInjection
    from bdi_ppl.teleop.human import HumanExpert
    from bdi_ppl.teleop.inputs import PygameInput
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.scripted import ScriptedPerson
    from bdi_ppl.teleop.window import TeleopWindow

    _check_task(task)
    env = make_task(task)
    window = TeleopWindow(env.unwrapped.layout).open()
    try:
        inputs = PygameInput(window.to_cm, "mouse").open()
        human = HumanExpert(env.unwrapped.layout, window, inputs, fps=None, demonstrator="scripted")
        inputs.before_poll = ScriptedPerson(human, np.random.default_rng(seed))
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            rec = Recorder(env, human, Path(tmp) / "shot.npz")
            run_episode(DisturbanceInjection(rec, 0.01, np.random.default_rng(seed)), human, seed=seed,
                        max_steps=steps)
        return window.screenshot(path)
    finally:
        window.close()
        env.close()
