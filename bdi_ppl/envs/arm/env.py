"""``ArmEnv``: a thin Gymnasium base for UR5e tasks in MuJoCo (the arm, its control, contacts and replay).

A task subclasses :class:`ArmEnv` and supplies its scene and its rules through hooks:

* ``build_scene(spec)`` — add obstacles (geoms named ``obstacle…``, e.g.
  :func:`~bdi_ppl.envs.arm.model.add_box_obstacle`), objects (free bodies;
  :func:`~bdi_ppl.envs.arm.grasp.add_graspable` makes one graspable) and markers;
* ``sample_start(noise)`` — the start: the tcp position (m) the arm is put at by inverse kinematics
  (orientation: the home pose's, tool pointing down), default ``start_tcp`` + U(−n, n)³ with
  ``n = start_noise[noise]`` (``reset(options={"noise": "train" | "test" | "none"})``), drawn from the
  env's seeded generator; ``reset_scene(noise)`` places the task's objects;
* ``observation()`` / ``observation_bounds()`` — the state (default: the tcp position, m);
* ``is_success()`` — the task's goal test (default: never); ``task_state()`` / ``set_task_state(s)`` — any
  task variables outside MuJoCo's state, for replay (default: none).

**Action** (float64): the tool velocity ``v`` (m/s, world frame, ``±max_speed``) on ``translation_axes``
(default all three; an axis left out is commanded 0, so the controller's pose reference holds it — the
table sweep's fixed tool height), then the angular rates
on ``rot_axes`` (rad/s, world axes 0/1/2 = x/y/z, ``±max_rot_speed``), then, with ``gripper=True``, the
gripper command in ``[−1, 1]`` (−1 open … +1 closed): the finger target moves towards
``FINGER_STROKE·(1 − g)/2`` (m per finger) at ``FINGER_SPEED`` (0.1 m/s), like a real gripper's closing speed.
An action of the wrong shape or with NaN/inf raises a ``ValueError`` naming ``action``; a finite action
outside the Box is **clipped** to it (``info["applied_action"]`` is what was executed). One step is one
control period: the :class:`~bdi_ppl.envs.arm.controller.CartesianVelocityController` computes the joint
command once, then ``n_substeps`` physics steps run (default 0.05 s = 25 × 2 ms).

**Contacts** are checked after *every* physics substep. A contact between the robot (arm links, gripper,
a held object) and an obstacle geom (name prefix ``obstacle``; the floor too when
``floor_is_obstacle``), or between two arm links that are not neighbours (self-collision), is a
**collision**. ``collision_response="terminate"`` (default) ends the episode with
``info["termination"] = "collision"`` (``terminated``, reward −1). ``"reverse"`` is the thesis's
impedance-style reaction (section 4.5.3): the episode goes on, and at the next steps the component of the
commanded velocity that points into the contact is replaced by a reverse velocity,

.. math::
    v ← v − (v·n) n − v_{rev}\\, n \\quad \\text{if } v·n > −v_{rev},

(``n``: the unit contact normal pointing from the robot into the obstacle, ``v_rev`` =
``reverse_speed``), for as long as the contact persists, and the controller's position reference drops its
error along ``n`` (it would push on otherwise); a task may override :meth:`react_to_contact`. The tool
then hovers at the surface, touching and backing off by about one step's travel.

**Ends**: ``"success"`` (``is_success()``; ``terminated``, reward +1), ``"collision"``, ``"timeout"``
(``max_steps`` steps; ``truncated``). ``info["termination"]`` is one of these or None, ``info["is_success"]``
a bool, ``info["contact"]`` the colliding geom names of this step or None, ``info["held"]`` whether an object
is held (:mod:`~bdi_ppl.envs.arm.grasp`).

**Replay** (DESIGN.md §8): :meth:`get_state` returns MuJoCo's ``mjSTATE_INTEGRATION`` vector (qpos, qvel,
servo references, controls, equality activations, warm start, …), the controller's pose reference, the
grasp welds' relative poses, the reaction state, the step count and ``task_state()``; :meth:`reset_to`
restores them. A replay from a saved state is bit-identical to the original continuation.

**Rendering**: ``render_mode="rgb_array"`` draws the fixed camera ``scene`` offscreen (``MUJOCO_GL=egl``) as
``[render_height, render_width, 3]`` uint8; ``mujoco.Renderer`` already returns it top row first (no flip needed,
``tests/envs/arm`` checks the sky is on top).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from bdi_ppl.envs.arm.controller import CartesianVelocityController, ControllerConfig, _clip
from bdi_ppl.envs.arm.grasp import WeldGrasp
from bdi_ppl.envs.arm.model import (
    BODY_NAMES,
    FINGER_SPEED,
    FINGER_STROKE,
    HOME_Q,
    OBSTACLE_PREFIX,
    ArmModelConfig,
    build_arm_spec,
    set_arm_pose,
    solve_ik,
)

__all__ = ["ArmEnv", "NOISE_MODES", "TERMINATIONS", "solve_ik"]

NOISE_MODES = ("train", "test", "none")
TERMINATIONS = ("success", "collision", "timeout")
COLLISION_RESPONSES = ("terminate", "reverse")
#: How often :meth:`ArmEnv.reset` draws a start again when the drawn one is in collision.
MAX_START_DRAWS = 100
_MJ_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


class ArmEnv(gym.Env):
    """The UR5e + gripper base environment (see the module docstring). With no hooks overridden it is an
    empty table: reach anywhere, never succeed.

    :param max_steps: episode length (control steps).
    :param translation_axes: world axes (non-empty subset of (0, 1, 2)) whose velocity is part of the action.
    :param rot_axes: world axes (subset of (0, 1, 2)) whose angular rate is part of the action.
    :param gripper: whether the action ends with a gripper command.
    :param max_speed: tool speed bound per axis (m/s).
    :param max_rot_speed: angular-rate bound (rad/s).
    :param start_tcp: nominal start of the tcp (m); default the home pose's tcp.
    :param start_noise: half-width (m) of the uniform start noise per noise mode ("train", "test").
    :param collision_response: ``"terminate"`` or ``"reverse"`` (module docstring).
    :param reverse_speed: ``v_rev`` (m/s) of the ``"reverse"`` response.
    :param floor_is_obstacle: a contact with the floor is a collision.
    :param controller: a :class:`ControllerConfig`; its ``control_dt`` must be a multiple of the timestep.
    :param model_config: an :class:`~bdi_ppl.envs.arm.model.ArmModelConfig`.
    :param render_mode: None or ``"rgb_array"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, max_steps: int = 200, rot_axes: tuple[int, ...] = (), gripper: bool = False,
                 max_speed: float = 0.2, max_rot_speed: float = 1.0, start_tcp: np.ndarray | None = None,
                 start_noise: dict[str, float] | None = None, collision_response: str = "terminate",
                 reverse_speed: float = 0.02, floor_is_obstacle: bool = True,
                 controller: ControllerConfig | None = None, model_config: ArmModelConfig | None = None,
                 render_mode: str | None = None, render_width: int = 480, render_height: int = 360,
                 translation_axes: tuple[int, ...] = (0, 1, 2)) -> None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be an int >= 1; got {max_steps!r}")
        rot_axes = tuple(int(a) for a in rot_axes)
        translation_axes = tuple(int(a) for a in translation_axes)
        if (not translation_axes or len(set(translation_axes)) != len(translation_axes)
                or any(a not in (0, 1, 2) for a in translation_axes)):
            raise ValueError(f"translation_axes must be distinct axes from (0, 1, 2); got {translation_axes!r}")
        self.translation_axes = translation_axes
        if len(set(rot_axes)) != len(rot_axes) or any(a not in (0, 1, 2) for a in rot_axes):
            raise ValueError(f"rot_axes must be distinct axes from (0, 1, 2); got {rot_axes!r}")
        for name, v in (("max_speed", max_speed), ("max_rot_speed", max_rot_speed), ("reverse_speed", reverse_speed)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0; got {v!r}")
        if collision_response not in COLLISION_RESPONSES:
            raise ValueError(f"collision_response must be one of {COLLISION_RESPONSES}; got {collision_response!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}; got {render_mode!r}")
        noise = {"train": 0.0, "test": 0.0, **(start_noise or {})}
        if set(noise) - {"train", "test"} or any(not (np.isfinite(v) and v >= 0) for v in noise.values()):
            raise ValueError(f"start_noise must map 'train'/'test' to half-widths >= 0 (m); got {start_noise!r}")
        self.max_steps, self.rot_axes, self.has_gripper = int(max_steps), rot_axes, bool(gripper)
        self.max_speed, self.max_rot_speed = float(max_speed), float(max_rot_speed)
        self.start_noise = {**noise, "none": 0.0}
        self.collision_response, self.reverse_speed = collision_response, float(reverse_speed)
        self.floor_is_obstacle = bool(floor_is_obstacle)
        self.render_mode, self._render_size = render_mode, (int(render_height), int(render_width))

        spec = build_arm_spec(model_config)
        self.build_scene(spec)
        self.model: mujoco.MjModel = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self.controller = CartesianVelocityController(self.model, "tcp", controller)
        n = self.controller.config.control_dt / self.model.opt.timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(f"controller.control_dt ({self.controller.config.control_dt}) must be a multiple of the "
                             f"timestep ({self.model.opt.timestep})")
        self.n_substeps = int(round(n))
        self.grasp = WeldGrasp(self.model)
        self.tcp_id = self.model.site("tcp").id
        self.gripper_act = self.model.actuator("gripper").id
        self._init_contact_masks()

        set_arm_pose(self.model, self.data)
        self.home_tcp = self.data.site_xpos[self.tcp_id].copy()
        self.home_R = self.data.site_xmat[self.tcp_id].reshape(3, 3).copy()
        self.start_tcp = self.home_tcp.copy() if start_tcp is None else np.asarray(start_tcp, dtype=np.float64)
        if self.start_tcp.shape != (3,) or not np.all(np.isfinite(self.start_tcp)):
            raise ValueError(f"start_tcp must be a finite (x, y, z) in m; got {start_tcp!r}")
        self.qpos0 = self.data.qpos.copy()  # objects' initial poses as built

        high = np.r_[np.full(len(translation_axes), self.max_speed), np.full(len(rot_axes), self.max_rot_speed),
                     np.ones(1 if gripper else 0)]
        self.action_space = spaces.Box(low=-high, high=high, dtype=np.float64)
        self._translation_idx, self._rot_idx = list(translation_axes), list(rot_axes)
        lo, hi = self.observation_bounds()
        self.observation_space = spaces.Box(low=np.asarray(lo, np.float64), high=np.asarray(hi, np.float64),
                                            dtype=np.float64)
        self._steps, self._termination, self._started = 0, None, False
        self._contact_normal: np.ndarray | None = None  # the "reverse" response's active normal
        self._renderer: mujoco.Renderer | None = None

    # ------------------------------------------------------------------ hooks for tasks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Add the task's obstacles, objects and markers to ``spec`` (default: nothing)."""

    def sample_start(self, noise: str) -> np.ndarray:
        """The start tcp position (m) for noise mode ``noise`` (default ``start_tcp`` + U(−n, n)³)."""
        half = self.start_noise[noise]
        return self.start_tcp + (self.np_random.uniform(-half, half, size=3) if half > 0 else 0.0)

    def reset_scene(self, noise: str) -> None:
        """Place the task's objects in ``self.data`` for noise mode ``noise`` (default: as built)."""

    def observation(self) -> np.ndarray:
        """The state (default: the tcp position, m)."""
        return self.tcp_position()

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of :meth:`observation` (default: the arm's reach box around the base, m)."""
        return np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])

    def is_success(self) -> bool:
        """The task's goal test, evaluated after every step (default: False)."""
        return False

    def task_state(self) -> dict[str, Any]:
        """Task variables outside MuJoCo's state, for :meth:`get_state` (default: none)."""
        return {}

    def set_task_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`task_state` (default: nothing)."""

    def react_to_contact(self, v: np.ndarray) -> np.ndarray:
        """The ``"reverse"`` response (module docstring): ``v`` (m/s) with its component into the active
        contact normal replaced by ``−reverse_speed``."""
        n = self._contact_normal
        if n is None:
            return v
        vn = float(v @ n)
        if vn > -self.reverse_speed:
            v = v - vn * n - self.reverse_speed * n
        return v

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options["noise"]`` ∈ {"train", "test", "none"} (default "train"). A start whose
        arm or held object touches the scene is drawn again, up to ``MAX_START_DRAWS`` times (e.g. the ring
        threading's ±2 cm start box reaches the neighbouring peg); the first draw of every start that was free
        before is unchanged."""
        super().reset(seed=seed)
        options = dict(options or {})
        if unknown := sorted(set(options) - {"noise"}):
            raise ValueError(f"options has unknown key(s) {unknown}; known: ['noise']")
        noise = options.get("noise", "train")
        if noise not in NOISE_MODES:
            raise ValueError(f"options['noise'] must be one of {NOISE_MODES}; got {noise!r}")
        m, d = self.model, self.data
        for _ in range(MAX_START_DRAWS):  # a start in collision is drawn again (seeded: the env's own generator)
            mujoco.mj_resetData(m, d)
            d.qpos[:] = self.qpos0
            self.grasp.reset(d)
            tcp = np.asarray(self.sample_start(noise), dtype=np.float64)
            q = self.arm_ik(tcp)
            set_arm_pose(m, d, q)
            self.reset_scene(noise)
            mujoco.mj_forward(m, d)
            if (hit := self.current_collision()) is None:
                break
        else:
            raise ValueError(f"no start free of collision in {MAX_START_DRAWS} draws (the last, tcp {tcp.tolist()}: "
                             f"{hit[0]} touches {hit[1]})")
        self.controller.reset(d)
        self._steps, self._termination, self._started = 0, None, True
        self._contact_normal = None
        return self.observation(), self._info(None)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._termination is not None:
            raise RuntimeError(f"episode already ended ({self._termination}); call reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be a finite array of shape {self.action_space.shape}; got {action!r}")
        a = _clip(a, self.action_space.low, self.action_space.high)  # = np.clip, without its per-call wrappers
        m, d = self.model, self.data
        nt = len(self.translation_axes)
        v = np.zeros(3)
        v[self._translation_idx] = a[:nt]
        if self.collision_response == "reverse":
            v = self.react_to_contact(v)
            if self._contact_normal is not None:
                self.controller.release_along(d, self._contact_normal)
        omega = np.zeros(3)
        omega[self._rot_idx] = a[nt:nt + len(self.rot_axes)]
        if self.has_gripper:
            g = float(a[-1])
            self.grasp.update(d, g)
            step = FINGER_SPEED * self.controller.config.control_dt
            target = FINGER_STROKE * (1.0 - g) / 2.0
            d.ctrl[self.gripper_act] += min(max(float(target - d.ctrl[self.gripper_act]), -step), step)
        self.controller.apply(d, self.controller.command(d, v, omega))
        self._sync_held_pairs()
        contact = None
        for _ in range(self.n_substeps):
            mujoco.mj_step(m, d)
            if contact is None and self._any_collision():
                contact = self.current_collision()
        mujoco.mj_forward(m, d)
        if self.collision_response == "reverse":
            now = self.current_collision()
            self._contact_normal = None if now is None else now[2]
        self._steps += 1
        reward, terminated, truncated = 0.0, False, False
        if contact is not None and self.collision_response == "terminate":
            self._termination, reward, terminated = "collision", -1.0, True
        elif self.is_success():
            self._termination, reward, terminated = "success", 1.0, True
        elif self._steps >= self.max_steps:
            self._termination, truncated = "timeout", True
        info = self._info(contact)
        info["applied_action"] = a
        return self.observation(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the fixed camera ``scene`` as ``[H, W, 3]`` uint8 (top row first)."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, *self._render_size)
        self._renderer.update_scene(self.data, camera="scene")
        return np.ascontiguousarray(self._renderer.render())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ replay
    def get_state(self) -> dict[str, Any]:
        """Everything needed for an exact replay (module docstring); restore with :meth:`reset_to`."""
        if not self._started:
            raise RuntimeError("call reset() before get_state()")
        physics = np.empty(mujoco.mj_stateSize(self.model, _MJ_STATE))
        mujoco.mj_getState(self.model, self.data, physics, _MJ_STATE)
        normal = None if self._contact_normal is None else self._contact_normal.copy()
        return {"physics": physics, "controller": self.controller.get_state(), "grasp": self.grasp.get_state(),
                "contact_normal": normal, "step": int(self._steps), "termination": self._termination,
                "task": self.task_state()}

    def reset_to(self, state: dict[str, Any]) -> np.ndarray:
        """Restore a state from :meth:`get_state`; returns the observation."""
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict from get_state(); got {type(state).__name__}")
        if missing := sorted({"physics", "controller", "grasp", "step"} - set(state)):
            raise ValueError(f"state is missing key(s) {missing}")
        physics = np.asarray(state["physics"], dtype=np.float64)
        if physics.shape != (n := mujoco.mj_stateSize(self.model, _MJ_STATE),) or not np.all(np.isfinite(physics)):
            raise ValueError(f"state['physics'] must be a finite array of shape ({n},); got {physics.shape}")
        term = state.get("termination")
        if term is not None and term not in TERMINATIONS:
            raise ValueError(f"state['termination'] must be None or one of {TERMINATIONS}; got {term!r}")
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, physics, _MJ_STATE)
        self.grasp.set_state(state["grasp"])
        self.controller.set_state(state["controller"])
        mujoco.mj_forward(self.model, self.data)
        # mj_forward's constraint solver rewrites the warm start (qacc_warmstart) from where it started;
        # set the saved one back so the next mj_step starts exactly as the original continuation did
        mujoco.mj_setState(self.model, self.data, physics, _MJ_STATE)
        normal = state.get("contact_normal")
        self._contact_normal = None if normal is None else np.array(normal, dtype=np.float64)
        self._steps, self._termination, self._started = int(state["step"]), term, True
        self.set_task_state(state.get("task", {}))
        return self.observation()

    # ------------------------------------------------------------------ helpers
    def tcp_position(self) -> np.ndarray:
        """The tcp site's position (m)."""
        return self.data.site_xpos[self.tcp_id].copy()

    def tcp_rotation(self) -> np.ndarray:
        """The tcp site's rotation matrix [3, 3]."""
        return self.data.site_xmat[self.tcp_id].reshape(3, 3).copy()

    def joint_positions(self) -> np.ndarray:
        """The six arm joint angles (rad)."""
        return self.data.qpos[self.controller.qadr].copy()

    def gripper_opening(self) -> float:
        """The opening per finger (m), 0 (closed) … ``FINGER_STROKE``."""
        return float(self.data.qpos[self.model.joint("finger_left").qposadr[0]])

    def arm_ik(self, tcp: np.ndarray, R: np.ndarray | None = None, q0: np.ndarray | None = None,
               tol: float = 1e-5) -> np.ndarray:
        """Joint angles (rad) putting the tcp at ``tcp`` (m) with rotation ``R`` (default the home one);
        raises ``ValueError`` if the pose is not reachable within ``tol``."""
        tcp = np.asarray(tcp, dtype=np.float64)
        if tcp.shape != (3,) or not np.all(np.isfinite(tcp)):
            raise ValueError(f"tcp must be a finite (x, y, z) in m; got {tcp!r}")
        self._scratch.qpos[:] = self.data.qpos
        q, err = solve_ik(self.model, self._scratch, self.tcp_id, tcp, self.home_R if R is None else R,
                          HOME_Q if q0 is None else q0)
        if err > tol:
            raise ValueError(f"tcp {tcp.tolist()} is not reachable with the requested orientation (error {err:.2g})")
        return q

    def hold_from_start(self, body: int, offset: np.ndarray, opening: float, k: int = 0) -> None:
        """For a task whose object is held from the start (call it in ``reset_scene``): the fingers at ``opening``
        (m per finger), the free body ``body`` at ``tcp + offset`` (m, world frame) with the identity orientation,
        then welded to the gripper (:meth:`~bdi_ppl.envs.arm.grasp.WeldGrasp.engage` of graspable object ``k``)."""
        m, d = self.model, self.data
        for side in ("left", "right"):
            d.qpos[m.joint(f"finger_{side}").qposadr[0]] = opening
        d.ctrl[self.gripper_act] = opening
        mujoco.mj_forward(m, d)
        adr = m.jnt_qposadr[m.body_jntadr[body]]
        d.qpos[adr:adr + 3] = self.tcp_position() + np.asarray(offset, dtype=np.float64)
        d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_forward(m, d)
        self.grasp.engage(d, k)

    def _init_contact_masks(self) -> None:
        """``self._pair[g1, g2]``: whether a contact between geoms g1 and g2 is a collision (robot–obstacle or
        arm links that are not neighbours); the held object's rows are switched on while it is held. The mask is
        symmetric; ``self._partners[g1]`` is the set of the geoms ``g2`` with ``_pair[g1, g2]``, what the contact
        check after every substep looks each contact up in (a set lookup per contact is cheaper than indexing the
        mask with the contacts' geom pairs); :meth:`_set_pairs` rebuilds it whenever the mask changes."""
        m = self.model
        link_of_body = np.full(m.nbody, -1)
        for k, name in enumerate(BODY_NAMES):
            link_of_body[m.body(name).id] = k
        for name in ("gripper", "finger_left", "finger_right"):  # the gripper moves with link 6
            link_of_body[m.body(name).id] = len(BODY_NAMES) - 1
        link = link_of_body[m.geom_bodyid]  # -1: not the robot
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
        self._obstacle = np.array([n.startswith(OBSTACLE_PREFIX) or (self.floor_is_obstacle and n == "floor")
                                   for n in names])
        robot = link >= 0
        hit = np.outer(robot, self._obstacle)
        selfhit = np.outer(robot, robot) & (np.abs(link[:, None] - link[None, :]) > 1)
        self._base_pair = hit | hit.T | selfhit
        self._pair = np.zeros_like(self._base_pair)
        self._set_pairs(self._base_pair)
        self._robot = robot
        self._geom_names = names
        self._held_for_pairs: int | None = None

    def _set_pairs(self, pair: np.ndarray) -> None:
        """Set the collision mask ``self._pair`` to ``pair`` [ngeom, ngeom] (symmetric) and rebuild its lookup
        ``self._partners`` (:meth:`_init_contact_masks`); the only place the mask changes."""
        self._pair[:] = pair
        self._partners: list[frozenset[int]] = [frozenset(np.flatnonzero(row).tolist()) for row in self._pair]

    def _sync_held_pairs(self) -> None:
        held = self.grasp.held_body
        if held == self._held_for_pairs:
            return
        pair = self._base_pair.copy()
        if held is not None:
            g = self.model.geom_bodyid == held
            hit = np.outer(g, self._obstacle)
            pair |= hit | hit.T
        self._set_pairs(pair)
        self._held_for_pairs = held

    def current_collision(self) -> tuple[str, str, np.ndarray] | None:
        """The first collision contact now (module docstring): (robot-side geom name, other geom name, unit
        normal from the robot side into the other), or None."""
        self._sync_held_pairs()
        d, n = self.data, self.data.ncon
        if n == 0:
            return None
        partners, pairs = self._partners, d.contact.geom[:n].tolist()
        i = next((k for k, (a, b) in enumerate(pairs) if b in partners[a]), None)
        if i is None:
            return None
        g1, g2 = pairs[i]
        normal = d.contact.frame[i, :3].copy()  # from geom1 to geom2
        held = self.grasp.held_body
        robot_side = self._robot[g1] or (held is not None and self.model.geom_bodyid[g1] == held)
        if not robot_side:
            g1, g2, normal = g2, g1, -normal
        return self._geom_names[g1], self._geom_names[g2], normal

    def _any_collision(self) -> bool:
        """Whether a contact now is a collision: ``_pair[g1, g2]`` for some contact, as a set lookup per contact."""
        n = self.data.ncon
        if n == 0:
            return False
        partners = self._partners
        for g1, g2 in self.data.contact.geom[:n].tolist():
            if g2 in partners[g1]:
                return True
        return False

    def _info(self, contact: tuple | None) -> dict[str, Any]:
        return {"termination": self._termination, "is_success": self._termination == "success",
                "step": self._steps, "contact": None if contact is None else contact[:2],
                "held": self.grasp.held_body is not None}
