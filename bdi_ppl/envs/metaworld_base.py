"""A thin Gymnasium adapter over metaworld 3.1.1's v3 envs, the base of the package's metaworld tasks
(:mod:`~bdi_ppl.envs.metaworld_insertion`, :mod:`~bdi_ppl.envs.metaworld_assembly`). Units are **metres** and
**environment steps** (metaworld's own; one step = 5 MuJoCo substeps of 2.5 ms).

**Action** ``[4]``: metaworld's action in its Box ``[−1, 1]⁴`` — xyz hand displacement in units of
``action_scale`` = 1 cm per step, and gripper effort (−1 open, +1 close). Float64 here (the package's
dtype); it is clipped to the Box and cast to float32 for metaworld; a wrong shape or NaN/inf raises.

**Tasks.** Metaworld randomises the object start and the goal side (a box, a peg) per *task* (its
``rand_vec``). ``reset(options={"noise": ...})``: ``"none"`` uses the fixed ``nominal_task``; ``"train"``
(default) / ``"test"`` draw a task uniformly from metaworld's reset range (``object_range`` replaces its object
part), from two disjoint child streams
``SeedSequence(seed).spawn(2)`` (train = child 0, test = child 1) that are re-created whenever ``reset`` gets a
``seed``, so train and test tasks never share draws and the same seed gives the same task sequence.
Metaworld's global-``np.random`` task sampling (``MT1``) is not used; tasks are installed with
``env.set_task`` exactly as ``MT1`` encodes them (:func:`metaworld_task`).

**Ends.** ``"success"`` — metaworld's ``info["success"]``; a task's own end (:meth:`MetaworldTaskEnv._task_termination`,
e.g. the assembly's ``"collision"``; terminated, reward −1), checked first; ``"out_of_bounds"`` — the main object
leaves ``object_workspace`` or the physics becomes non-finite; these set ``terminated``. ``"timeout"`` —
``max_steps`` steps (``truncated``). ``info["termination"]`` is one of these or None, ``info["is_success"]`` a
bool; the reward is metaworld's (v2, 0…10) otherwise.

**Replay** (DESIGN.md §8): ``get_state()`` returns the task, MuJoCo's full integration state
(``mj_getState(..., mjSTATE_INTEGRATION)``: qpos, qvel, warm-start, controls, mocap pose, …), the
frame-stacking buffer and the step count; ``reset_to(state)`` reinstalls the task, resets, and
restores them. Replays from one saved state are bit-identical (any env instance, any number of times)
and match the *original* continuation to ~1e-14 m, not bit-for-bit (solver internals not in the state).
"""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from metaworld.types import Task

__all__ = ["MetaworldTaskEnv", "NOISE_MODES", "TERMINATIONS", "metaworld_task"]

NOISE_MODES = ("train", "test", "none")
TERMINATIONS = ("success", "out_of_bounds", "timeout")
_MJ_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def metaworld_task(env_cls: type, env_name: str, rand_vec: np.ndarray) -> Task:
    """A metaworld ``Task`` for ``env_cls`` encoded exactly as ``metaworld.MT1`` does."""
    data = {"rand_vec": np.asarray(rand_vec, dtype=np.float64), "env_cls": env_cls, "partially_observable": False}
    return Task(env_name=env_name, data=pickle.dumps(data))


class MetaworldTaskEnv(gym.Env):
    """A thin Gymnasium adapter over one metaworld v3 env (see the module docstring); a task subclasses it and
    sets the class attributes below and, where its state or ends differ, :meth:`_compact` /
    :meth:`_task_termination`.

    :param max_steps: episode length limit (steps).
    :param render_mode: ``None`` or ``"rgb_array"`` (MuJoCo offscreen; set ``MUJOCO_GL=egl``).
    :param camera_name: metaworld camera for rendering (``"corner"``, ``"corner2"``… ``"corner4"``, ``"topview"``,
        ``"behindGripper"``, ``"gripperPOV"``); None: the class's :attr:`render_camera`.
    :param render_width: image width (pixels), metaworld's ``width``.
    :param render_height: image height (pixels), metaworld's ``height`` (the same names as the UR5e envs').
    :param object_range: ``(low xyz, high xyz)`` (m) of the object's start for the ``"train"`` / ``"test"`` tasks,
        replacing metaworld's (e.g. assembly's fixed ring start); within ``object_workspace``. None: metaworld's.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}
    task_name: str = ""  # the registry's name
    metaworld_cls: type | None = None  # metaworld's env class
    metaworld_name: str = ""  # metaworld's env name (its Task's env_name)
    nominal_task: np.ndarray = np.zeros(6)  # the task of noise "none": object xyz, goal-side xyz (m)
    object_workspace: tuple[np.ndarray, np.ndarray] = (np.full(3, -np.inf), np.full(3, np.inf))
    object_dims: tuple[int, int] = (4, 7)  # the state slice the workspace test reads
    terminations: tuple[str, ...] = TERMINATIONS
    #: the camera when ``camera_name`` is None: a corner view of the table that shows the hand, the object and the
    #: goal side (metaworld's default free camera looks at the arm from the front, the objects small behind it)
    render_camera: str | None = "corner4"

    def __init__(self, max_steps: int = 300, render_mode: str | None = None,
                 camera_name: str | None = None, render_width: int = 480, render_height: int = 480,
                 object_range: tuple[Any, Any] | None = None) -> None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be an int >= 1; got {max_steps!r}")
        for what, v in (("render_width", render_width), ("render_height", render_height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{what} must be an int >= 1; got {v!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}; got {render_mode!r}")
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        if self.metaworld_cls is None:
            raise TypeError(f"{type(self).__name__} must set metaworld_cls (a task subclass of MetaworldTaskEnv)")
        camera = camera_name if camera_name is not None else self.render_camera
        self._mw = self.metaworld_cls(render_mode=render_mode, camera_name=camera, width=int(render_width),
                                      height=int(render_height))
        self._upside_down = self._camera_upside_down(camera)
        self._mw.max_path_length = self.max_steps + 1  # we truncate ourselves
        lo, hi = self.observation_bounds()
        self.observation_space = spaces.Box(low=lo, high=hi, dtype=np.float64)
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(4,), dtype=np.float64)
        rs = self._mw._random_reset_space  # metaworld's rand_vec range: object xyz, goal-side xyz (m)
        low, high = np.array(rs.low, dtype=np.float64), np.array(rs.high, dtype=np.float64)
        if object_range is not None:
            low[:3], high[:3] = self._check_object_range(object_range)
        self.task_space = spaces.Box(low=low, high=high, dtype=np.float64)
        self._streams: dict[str, np.random.Generator] | None = None
        self._task_vec = np.array(self.nominal_task, dtype=np.float64)
        self._full: np.ndarray | None = None
        self._steps, self._termination = 0, None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode. ``options["noise"]`` ∈ {"train", "test", "none"} (default "train") picks
        the task (module docstring); ``options["task"]`` (object xyz, goal-side xyz in m) sets it explicitly."""
        super().reset(seed=seed)
        options = dict(options or {})
        if unknown := sorted(set(options) - {"noise", "task"}):
            raise ValueError(f"options has unknown key(s) {unknown}; known: ['noise', 'task']")
        noise = options.get("noise", "train")
        if noise not in NOISE_MODES:
            raise ValueError(f"options['noise'] must be one of {NOISE_MODES}; got {noise!r}")
        if seed is not None or self._streams is None:
            root = seed if seed is not None else int(self.np_random.integers(2**63))
            train, test = (np.random.default_rng(c) for c in np.random.SeedSequence(root).spawn(2))
            self._streams = {"train": train, "test": test}
        if "task" in options:
            task = self._check_task(options["task"])
        elif noise == "none":
            task = np.array(self.nominal_task, dtype=np.float64)
        else:
            task = self._streams[noise].uniform(self.task_space.low, self.task_space.high)
        return self._reset_task(task), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._full is None:
            raise RuntimeError("call reset() before step()")
        if self._termination is not None:
            raise RuntimeError(f"episode already ended ({self._termination}); call reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be a finite array of shape (4,); got {a!r}")
        a = np.clip(a, -1.0, 1.0)
        full, reward, _, _, mw_info = self._mw.step(a.astype(np.float32))
        self._full = np.asarray(full, dtype=np.float64)
        self._steps += 1
        obs = self._compact()
        terminated = truncated = False
        lo, hi = self.object_workspace
        obj = obs[self.object_dims[0]:self.object_dims[1]]
        if not (np.all(np.isfinite(self._mw.data.qpos)) and np.all(np.isfinite(self._full))):
            self._termination, terminated = "out_of_bounds", True
        elif (end := self._task_termination()) is not None:
            self._termination, terminated = end, True
            reward = -1.0
        elif mw_info["success"]:
            self._termination, terminated = "success", True
        elif np.any(obj < lo) or np.any(obj > hi):
            self._termination, terminated = "out_of_bounds", True
        elif self._steps >= self.max_steps:
            self._termination, truncated = "timeout", True
        info = {**self._info(), "applied_action": a, "metaworld": mw_info}
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: metaworld's camera image ``[render_height, render_width, 3]`` uint8, world-up at the top:
        a camera whose image "up" axis points below the horizon (metaworld's ``corner*`` cameras) renders the scene
        upside down, so its image is turned by 180° (the view of the same camera rolled upright; a vertical flip
        alone would mirror it)."""
        if self.render_mode is None:
            return None
        img = self._mw.render()
        return np.ascontiguousarray(img[::-1, ::-1]) if self._upside_down else img

    def _camera_upside_down(self, camera: str | None) -> bool:
        """Whether the named fixed camera's image "up" axis (its frame's y, world coordinates at the start) points
        downwards; False for the free camera (None)."""
        if camera is None:
            return False
        m, d = self._mw.model, self._mw.data
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            raise ValueError(f"camera_name must be a camera of {self.metaworld_name!r}; got {camera!r}")
        mujoco.mj_forward(m, d)
        return bool(d.cam_xmat[cid].reshape(3, 3)[2, 1] < 0.0)

    def close(self) -> None:
        self._mw.close()

    # ------------------------------------------------------------------ replay (robomimic style)
    def get_state(self) -> dict[str, Any]:
        """The full simulator state: ``task`` [6] (peg xyz, box xyz; m), ``physics`` (MuJoCo's
        ``mjSTATE_INTEGRATION`` vector), ``prev_obs`` [18] (metaworld's frame stack), ``full_obs``
        [39], ``step`` and ``termination``. Restore it exactly with :meth:`reset_to`."""
        if self._full is None:
            raise RuntimeError("call reset() before get_state()")
        m, d = self._mw.model, self._mw.data
        physics = np.empty(mujoco.mj_stateSize(m, _MJ_STATE))
        mujoco.mj_getState(m, d, physics, _MJ_STATE)
        return {"task": self._task_vec.copy(), "physics": physics, "prev_obs": self._mw._prev_obs.copy(),
                "full_obs": self._full.copy(), "step": int(self._steps), "termination": self._termination}

    def reset_to(self, state: dict[str, Any]) -> np.ndarray:
        """Restore a state from :meth:`get_state`; returns the observation."""
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict from get_state(); got {type(state).__name__}")
        if missing := sorted({"task", "physics", "prev_obs", "full_obs", "step"} - set(state)):
            raise ValueError(f"state is missing key(s) {missing}")
        term = state.get("termination")
        if term is not None and term not in self.terminations:
            raise ValueError(f"state['termination'] must be None or one of {self.terminations}; got {term!r}")
        m, physics = self._mw.model, np.asarray(state["physics"], dtype=np.float64)
        if physics.shape != (n := mujoco.mj_stateSize(m, _MJ_STATE),):
            raise ValueError(f"state['physics'] must have shape ({n},); got {physics.shape}")
        self._reset_task(self._check_task(state["task"]))
        mujoco.mj_setState(m, self._mw.data, physics, _MJ_STATE)
        mujoco.mj_forward(m, self._mw.data)
        self._mw._prev_obs = np.array(state["prev_obs"], dtype=np.float64)
        self._full = np.array(state["full_obs"], dtype=np.float64)
        self._mw._last_stable_obs = self._full.copy()
        self._steps = self._mw.curr_path_length = int(state["step"])
        self._termination = term
        return self._compact()

    # ------------------------------------------------------------------ helpers
    def full_observation(self) -> np.ndarray:
        """The current 39-D metaworld observation (hand, gripper, peg pos+quat, previous frame, goal)."""
        if self._full is None:
            raise RuntimeError("call reset() first")
        return self._full.copy()

    @property
    def task(self) -> np.ndarray:
        """The current task ``rand_vec`` [6]: object start xyz, goal-side xyz (m)."""
        return self._task_vec.copy()

    def _check_object_range(self, object_range: Any) -> tuple[np.ndarray, np.ndarray]:
        try:
            lo, hi = (np.asarray(b, dtype=np.float64) for b in object_range)
        except (TypeError, ValueError):
            raise ValueError(f"object_range must be (low xyz, high xyz); got {object_range!r}") from None
        wlo, whi = self.object_workspace
        if (lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))
                or np.any(lo > hi) or np.any(lo < wlo) or np.any(hi > whi)):
            raise ValueError(f"object_range must be finite (low xyz, high xyz) with low <= high inside the object "
                             f"workspace {wlo.tolist()} … {whi.tolist()}; got {object_range!r}")
        return lo, hi

    def _check_task(self, task: Any) -> np.ndarray:
        t = np.asarray(task, dtype=np.float64)
        if t.shape != (6,) or not np.all(np.isfinite(t)):
            raise ValueError(f"task must be a finite (object xyz, goal-side xyz) of shape (6,); got {task!r}")
        if np.linalg.norm(t[:2] - t[3:5]) < 0.1:  # metaworld would resample forever
            raise ValueError(f"task's object and goal side must be >= 0.1 m apart in xy; got {t.tolist()}")
        return t

    def _reset_task(self, task: np.ndarray) -> np.ndarray:
        self._task_vec = task.copy()
        self._mw.set_task(metaworld_task(self.metaworld_cls, self.metaworld_name, task))
        full, _ = self._mw.reset()
        self._full = np.asarray(full, dtype=np.float64)
        self._steps, self._termination = 0, None
        return self._compact()

    # ------------------------------------------------------------------ hooks for tasks
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of :meth:`_compact` (default: hand box, opening 0…1, the object workspace ± 1 m, goal box)."""
        hand, goal = self._mw._HAND_SPACE, self._mw.goal_space
        lo, hi = self._object_box()
        return np.r_[hand.low, 0.0, lo, goal.low], np.r_[hand.high, 1.0, hi, goal.high]

    def _object_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Where an object's position in the state is clipped to (post-end only): the workspace ± 1 m."""
        return self.object_workspace[0] - 1.0, self.object_workspace[1] + 1.0

    def _compact(self) -> np.ndarray:
        """The state from metaworld's 39-D observation (default ``[10]``: hand xyz, gripper opening, the main
        object's xyz, the goal xyz)."""
        f = self._full
        return np.r_[f[0:3], np.clip(f[3], 0.0, 1.0), np.clip(f[4:7], *self._object_box()), f[36:39]].astype(
            np.float64)

    def _task_termination(self) -> str | None:
        """A task-specific end after this step (e.g. ``"collision"``; terminated, reward −1), or None (default)."""
        return None

    def _info(self) -> dict[str, Any]:
        return {"termination": self._termination, "is_success": self._termination == "success",
                "step": self._steps, "task": self._task_vec.copy()}
