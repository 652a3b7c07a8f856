"""One human study session: window, input, (practice), a loop with the person as the expert, the recording
(``.npz``, saved after every episode) and its Minari export — what ``bdi-ppl teleop`` runs.

The task is any registered 2-D or UR5e task. A 2-D task gets :class:`~bdi_ppl.teleop.window.TeleopWindow`
(mouse leader-following, keyboard or gamepad); a UR5e task gets :class:`~bdi_ppl.teleop.arm_window.ArmWindow`
(MuJoCo's 3-D view, offscreen in the pygame window or in MuJoCo's passive viewer; keyboard or gamepad only,
one channel per action coordinate, :mod:`~bdi_ppl.teleop.velocity`). The practice curriculum is built from a
2-D layout, so it is for the 2-D tasks only.

Run folder ``out``:

* ``recording.npz`` — every episode the person took part in (:mod:`bdi_ppl.teleop.recorder`);
* ``practice.npz`` — the practice episodes (with ``practice=True``);
* ``result.json`` — the loop's metrics (as a study's per-seed result) and the session's settings;
* ``minari/`` — the recording as a Minari dataset (unless ``$MINARI_DATASETS_PATH`` says elsewhere).

Everything that can be checked is checked before the run folder is made — the task (one of
:func:`teleop_tasks`), the loop, the method, the input device (a gamepad must be plugged in), the display
and the window itself — so a session that cannot start creates nothing.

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

__all__ = ["run_teleop", "SessionStopped", "SessionOutcome", "INPUTS", "render_screenshot", "open_task_window",
           "teleop_tasks"]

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


def teleop_tasks() -> list[str]:
    """The registered tasks a person can teleoperate: the 2-D tasks and the UR5e tasks."""
    import bdi_ppl.envs  # noqa: F401  (registers the tasks)
    from bdi_ppl.envs.registry import TASKS

    return [name for name, spec in TASKS.items() if spec.layout or name.startswith("ur5e_")]


def _check_task(task: str):
    from bdi_ppl.envs.registry import get_task

    names = teleop_tasks()
    if task not in names:
        raise ValueError(f"task must be a 2-D or UR5e task, one of {names}; got {task!r}")
    return get_task(task)


def _input_kind(spec: Any, input_kind: str | None) -> tuple[str, bool]:
    """``(device kind, scripted)`` of ``input_kind`` for the task (default: mouse for a 2-D task, keyboard for
    an arm task; a scripted person on an arm task uses the gamepad, whose sticks are proportional)."""
    if input_kind is None:
        input_kind = "mouse" if spec.layout else "keyboard"
    if input_kind not in INPUTS:
        raise ValueError(f"input_kind must be one of {INPUTS}; got {input_kind!r}")
    if input_kind == "mouse" and not spec.layout:
        raise ValueError(f"input_kind 'mouse' (leader-following) is for the 2-D tasks only; task {spec.name!r} is "
                         "driven as a velocity joystick: use input_kind 'keyboard' or 'gamepad'")
    scripted = input_kind.startswith("scripted")
    if scripted:
        return ("mouse" if input_kind == "scripted" and spec.layout else "gamepad"), True
    return input_kind, False


def open_task_window(env: Any, *, viewer: str = "window", render_every: int = 1, input_kind: str = "keyboard",
                     shadows: bool = False) -> Any:
    """The opened window for a task env: a 2-D task's :class:`~bdi_ppl.teleop.window.TeleopWindow`, a UR5e
    task's :class:`~bdi_ppl.teleop.arm_window.ArmWindow` (``viewer``, ``render_every``, ``shadows``, and the
    input device ``input_kind`` whose controls it lists)."""
    from bdi_ppl.teleop.arm_window import VIEWERS, ArmWindow
    from bdi_ppl.teleop.window import TeleopWindow

    if viewer not in VIEWERS:
        raise ValueError(f"viewer must be one of {VIEWERS}; got {viewer!r}")
    layout = getattr(env.unwrapped, "layout", None)
    if layout is not None:
        if viewer != "window":
            raise ValueError(f"viewer {viewer!r} is for the UR5e tasks; a 2-D task is drawn in its own window")
        return TeleopWindow(layout).open()
    return ArmWindow(env, render_every=render_every, viewer=viewer, input_kind=input_kind, shadows=shadows).open()


def _person(env: Any, window: Any, kind: str, scripted: bool, rng: np.random.Generator, **human_options: Any):
    """The :class:`~bdi_ppl.teleop.human.HumanExpert` at ``window`` with its input (a scripted person's
    events posted before every poll when ``scripted``)."""
    from bdi_ppl.teleop.human import HumanExpert
    from bdi_ppl.teleop.inputs import PygameInput
    from bdi_ppl.teleop.scripted import ScriptedPerson
    from bdi_ppl.teleop.velocity import velocity_mapping

    layout = getattr(env.unwrapped, "layout", None)
    mapping = velocity_mapping(env)
    inputs = PygameInput(window.to_cm, kind, channels=mapping.channels,
                         joystick=object() if scripted and kind == "gamepad" else None).open()
    human = HumanExpert(layout if layout is not None else mapping, window, inputs, **human_options)
    if scripted:
        inputs.before_poll = ScriptedPerson(human, rng, kind=kind, env=env)
    return human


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
               input_kind: str | None = None, practice: bool = False, seed: int = 0, fps: float | None = 20.0,
               require_y: bool = True, idle_timeout_s: float | None = None,
               loop_options: dict[str, Any] | None = None, hyperparameters: dict[str, Any] | None = None,
               export_minari: bool = True, viewer: str = "window", render_every: int = 1,
               shadows: bool = False) -> SessionOutcome:
    """Run a session (see the module docstring). ``input_kind`` is one of :data:`INPUTS` (default: mouse on
    a 2-D task, keyboard on a UR5e task; ``scripted``: the task's expert posts the events — mouse events on a
    2-D task, gamepad events on a UR5e task — for trying the interface headless); ``loop_options`` go to the
    loop's config (``num_initial_demos``, ``pairs_per_iteration``, ...), ``hyperparameters`` to the method;
    ``viewer``, ``render_every`` and ``shadows`` to a UR5e task's :class:`~bdi_ppl.teleop.arm_window.ArmWindow`.
    Nothing is created (no run folder) unless the window opens."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.methods import LOOPS, build_method
    from bdi_ppl.teleop.cue import ToneCue
    from bdi_ppl.teleop.human import HumanMethod
    from bdi_ppl.teleop.inputs import TeleopAborted, check_gamepad
    from bdi_ppl.teleop.practice import run_practice
    from bdi_ppl.teleop.recorder import Recorder

    spec = _check_task(task)
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}; got {loop!r}")
    kind, scripted = _input_kind(spec, input_kind)
    if practice and not spec.layout:
        raise ValueError(f"practice: the section 5.3 curriculum is built from a 2-D task's layout; task {task!r} "
                         "has none (run without practice)")
    cfg = _loop_config(loop, dict(loop_options or {}))
    meth = build_method(loop, method, hyperparameters)  # an unknown method name lists the known ones
    if kind == "gamepad" and not scripted:
        check_gamepad()
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"out must be a folder; {folder} is a file")
    env = make_task(task)
    layout = getattr(env.unwrapped, "layout", None)
    rng_person, rng_practice = spawn(seed + 7919, 2)
    try:
        window = open_task_window(env, viewer=viewer, render_every=render_every,
                                  input_kind="keyboard" if kind == "mouse" else kind, shadows=shadows)
    except BaseException:
        env.close()
        raise
    try:
        human = _person(env, window, kind, scripted, rng_person, cue=ToneCue(), fps=None if scripted else fps,
                        require_y=require_y, idle_timeout_s=idle_timeout_s, demonstrator=demonstrator,
                        takeover_cue=ToneCue(frequency_hz=440.0, duration_s=0.25),
                        show_noise=loop == "disturbance")
        human.test_episodes = getattr(cfg, "test_episodes", None) or None
        folder.mkdir(parents=True, exist_ok=True)
        settings = {"loop": loop, "method": method, "input": input_kind or kind, "seed": seed}
        outcome = SessionOutcome(folder, None, None)
        recorder = None
        try:
            if practice:
                outcome.practice = run_practice(human, layout, folder / "practice.npz", rng_practice,
                                                metadata=settings)
                if not outcome.practice[-1].passed:
                    raise SessionStopped(f"practice stopped at level {outcome.practice[-1].name!r} without "
                                         f"5 successes in a row; practice episodes are in {folder / 'practice.npz'}")
            recorder = Recorder(env, human, folder / "recording.npz", metadata=settings, phase=loop)
            if loop == "onpolicy":
                from bdi_ppl.loops.onpolicy import run_onpolicy_loop

                result = run_onpolicy_loop(recorder, human, HumanMethod(meth, human), cfg, seed)
            else:
                from bdi_ppl.loops.disturbance import run_disturbance_loop

                result = run_disturbance_loop(recorder, human, HumanMethod(meth, human), cfg, seed)
        except (TeleopAborted, KeyboardInterrupt) as e:
            why = str(e) if isinstance(e, TeleopAborted) else "interrupted (Ctrl-C or kill)"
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
    """One frame of the window mid-episode, drawn headless if need be (``SDL_VIDEODRIVER=dummy``, and
    ``MUJOCO_GL=egl`` for a UR5e task): a scripted person demonstrating under a constant injected disturbance
    (σ = 10 % of the action bound per coordinate: 0.1 cm/step on a 2-D task, 0.02 m/s on a UR5e task's
    translation), so the trace, the hand and the noise arrow show. Writes a PNG."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.rollout import run_episode
    from bdi_ppl.envs.wrappers import DisturbanceInjection
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.velocity import velocity_mapping

    spec = _check_task(task)
    env = make_task(task)
    variance = (0.1 * np.asarray(velocity_mapping(env).scale)) ** 2
    kind, _ = _input_kind(spec, "scripted")
    window = open_task_window(env, input_kind="keyboard" if kind == "mouse" else kind)
    try:
        human = _person(env, window, kind, True, np.random.default_rng(seed), fps=None, demonstrator="scripted")
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            rec = Recorder(env, human, Path(tmp) / "shot.npz")
            run_episode(DisturbanceInjection(rec, variance, np.random.default_rng(seed)), human, seed=seed,
                        max_steps=steps)
        return window.screenshot(path)
    finally:
        window.close()
        env.close()
