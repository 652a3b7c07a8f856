"""``ur5e_shaft_reach``: reach one of two shafts between fixed obstacles with the UR5e (thesis 3.6, 4.5.2).

The scene (:mod:`~bdi_ppl.envs.arm.shaft_scene`): two shafts in pockets of black blocks (or, on the post
scene, free-standing behind a post; on the gap scene, behind a gap between two posts); the tcp starts above and
in front of them and must descend (into a pocket) onto a shaft's grasp point. Units: **metres**,
**seconds** (one step = one 20 Hz control period of :class:`~bdi_ppl.envs.arm.env.ArmEnv`).

Four variants, one env class (``variant``), each a registered task (:data:`SHAFT_REACH_VARIANTS`):

===========================  ===============================================  ==========  ===========
task / Gymnasium id           state (float64)                                  time limit  start noise
===========================  ===============================================  ==========  ===========
``ur5e_shaft_reach``          ``[6]``: ``tcp − G_0``, ``tcp − G_1``            400 steps   U(±5 mm)³
(``bdi_ppl/ur5e_shaft_        (4.5.2: "the relative 3D coordinate between
reach-v0``, chapter 4)        the robot arm and two shafts", Q = 6)
``ur5e_shaft_reach_ch3``      ``[12]``: joint angles (rad) ``q[6]``, tcp       150 steps   U(±5 cm)³
(``bdi_ppl/ur5e_shaft_        xyz, the target shaft's grasp point ``G_t``
reach_ch3-v0``, chapter 3)    (3.6: "the robot's joint angles and the 3D
                              coordinates of its arm and [the] target")
``ur5e_shaft_reach_ch3_v1``   as ``ur5e_shaft_reach_ch3``                      150 steps   U(±5 cm)³
(``bdi_ppl/ur5e_shaft_
reach_ch3-v1``, chapter 3)
``ur5e_shaft_reach_ch3_v2``   as ``ur5e_shaft_reach_ch3``                      150 steps   U(±5 cm)³
(``bdi_ppl/ur5e_shaft_
reach_ch3-v2``, chapter 3)
===========================  ===============================================  ==========  ===========

The first two stand on the ``"pockets"`` scene. ``"ch3_post"`` (the calibrated chapter-3 task) stands on the
``"post"`` scene: the shafts stand free, one post (2.4 cm square, 22.5 cm tall) stands on the target shaft's
row between the start and the shaft, and the nominal start (:func:`~bdi_ppl.envs.arm.shaft_scene.post_start`)
is 12 cm in front of the post, in line with it; touching the post is a collision like touching a block. Its
expert is :class:`~bdi_ppl.envs.arm.shaft_reach_expert.PostShaftReachExpert`. ``"ch3_gap"`` stands on the
``"gap"`` scene: two such posts stand either side of the target's row, their faces 17.5 mm from the fingers' box of
a tcp on the row (:func:`~bdi_ppl.envs.arm.shaft_scene.gap_posts`), the start as on the post scene; the target is
reached *through* the gap. Its expert is :class:`~bdi_ppl.envs.arm.shaft_reach_expert.GapShaftReachExpert`.

``G_j`` is shaft ``j``'s grasp point (m). The chapter-3 state names one target shaft (``target``, default
0; the thesis's ch. 3 robot reaches "a shaft"), the chapter-4 state both (its demonstrator reaches "each
shaft alternatively"). The start noise is added to the nominal start tcp (``START_TCP``; on the post and gap
scenes ``post_start(target)``) in x, y and z, the same for ``"train"`` and ``"test"`` (the thesis states one noise
per task).

**Action** ``[3]``: the tool velocity (m/s, world frame), ``±max_speed`` = 0.2 m/s per axis (clipped to
the Box; wrong shape / NaN raises, as :class:`~bdi_ppl.envs.arm.env.ArmEnv`); the orientation is held
(tool down, fingers open along y).

**Ends**: ``"success"`` — the tcp within ``success_tol`` (1 cm) of either shaft's grasp point (the
thesis: "whether the robot arm grasped the shaft"; the gripper is not part of the action, so reaching the
grasp pose counts); ``"collision"`` — any contact of the robot with a block (or a post) or the table
(the thesis: "when the robot arm collides with an obstacle, it is considered a failure"); ``"timeout"`` —
``max_steps``.
Touching a shaft is not a collision (it is the part to grasp). Replay: ``get_state`` / ``reset_to`` as
:class:`~bdi_ppl.envs.arm.env.ArmEnv` (no task variables beyond MuJoCo's).

>>> env = ShaftReachEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, env.task_name, env.max_steps
((6,), 'ur5e_shaft_reach', 400)
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from bdi_ppl.envs.arm.env import ArmEnv
from bdi_ppl.envs.arm.model import JOINT_LIMITS, ArmModelConfig, add_box_obstacle
from bdi_ppl.envs.arm.shaft_scene import (
    GRASP_POINTS,
    SHAFT_HEIGHT,
    SHAFT_RADIUS,
    SHAFT_X,
    SHAFT_Y,
    START_TCP,
    post_start,
    scene_clearance,
    scene_obstacles,
)

__all__ = ["SHAFT_REACH_VARIANTS", "ShaftReachEnv", "near_clearance", "target_from_state", "tcp_from_state"]

#: per variant: task name, time limit (steps), start-noise half-width (m), state dimension, scene
#: (:data:`~bdi_ppl.envs.arm.shaft_scene.SCENES`)
SHAFT_REACH_VARIANTS: dict[str, dict[str, Any]] = {
    "ch4": {"task_name": "ur5e_shaft_reach", "max_steps": 400, "start_noise": 0.005, "state_dim": 6,
            "scene": "pockets"},
    "ch3": {"task_name": "ur5e_shaft_reach_ch3", "max_steps": 150, "start_noise": 0.05, "state_dim": 12,
            "scene": "pockets"},
    "ch3_post": {"task_name": "ur5e_shaft_reach_ch3_v1", "max_steps": 150, "start_noise": 0.05, "state_dim": 12,
                 "scene": "post"},
    "ch3_gap": {"task_name": "ur5e_shaft_reach_ch3_v2", "max_steps": 150, "start_noise": 0.05, "state_dim": 12,
                "scene": "gap"},
}
#: the registry's "near a clearance" margin (m): the gripper within 3 cm of an obstacle or the table
NEAR_MARGIN = 0.03
_TCP_LO, _TCP_HI = np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])


def tcp_from_state(variant: str, states: np.ndarray) -> np.ndarray:
    """The tcp positions ``[..., 3]`` (m) of states ``[..., Q]`` of ``variant`` (``"ch4"``: ``s[0:3] + G_0``;
    the chapter-3 variants: ``s[6:9]``)."""
    s = np.asarray(states, dtype=np.float64)
    if variant not in SHAFT_REACH_VARIANTS:
        raise ValueError(f"variant must be one of {list(SHAFT_REACH_VARIANTS)}; got {variant!r}")
    q = SHAFT_REACH_VARIANTS[variant]["state_dim"]
    if s.shape[-1:] != (q,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., {q}] array for variant {variant!r}; got shape {s.shape}")
    return s[..., 0:3] + GRASP_POINTS[0] if variant == "ch4" else s[..., 6:9]


def target_from_state(variant: str, states: np.ndarray) -> np.ndarray:
    """The target shaft (int ``[...]``, 0 or 1) of chapter-3 states ``[..., 12]`` of ``variant``: the shaft whose
    grasp point ``G_t`` is ``s[9:12]`` (within 1 mm). Raises a ``ValueError`` for ``"ch4"`` (its state names
    no target) or a ``s[9:12]`` that is no grasp point."""
    tcp_from_state(variant, states)  # checks the variant and the shape
    if variant == "ch4":
        raise ValueError("variant must be a chapter-3 variant (its state holds the target); got 'ch4'")
    g = np.asarray(states, dtype=np.float64)[..., 9:12]
    d = np.linalg.norm(g[..., None, :] - GRASP_POINTS, axis=-1)
    if not np.all(d.min(axis=-1) < 1e-3):
        raise ValueError("states[..., 9:12] must be a shaft's grasp point (the chapter-3 state's target)")
    return np.argmin(d, axis=-1)


def near_clearance(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the gripper within ``NEAR_MARGIN`` (3 cm) of an obstacle of the task's scene
    (the blocks, or the state's target's post or posts) or the table."""
    variant = next((v for v, row in SHAFT_REACH_VARIANTS.items() if row["task_name"] == name), None)
    if variant is None:
        raise ValueError(f"name must be a shaft-reach task "
                         f"{[row['task_name'] for row in SHAFT_REACH_VARIANTS.values()]}; got {name!r}")
    scene = SHAFT_REACH_VARIANTS[variant]["scene"]
    target = target_from_state(variant, states) if scene != "pockets" else 0
    return scene_clearance(scene, tcp_from_state(variant, states), target) < NEAR_MARGIN


class ShaftReachEnv(ArmEnv):
    """The shaft-reach task (module docstring).

    :param variant: ``"ch4"`` (default; Q = 6, 400 steps, ±5 mm), ``"ch3"`` (Q = 12, 150 steps, ±5 cm),
        ``"ch3_post"`` (as ``"ch3"``, on the post scene) or ``"ch3_gap"`` (as ``"ch3"``, on the gap scene).
    :param target: the chapter-3 state's target shaft (0 or 1); ignored by ``"ch4"``.
    :param max_steps: time limit (default the variant's).
    :param start_noise: half-width (m) of the uniform start noise in train and test (default the variant's).
    :param success_tol: distance (m) from a grasp point that counts as reached.
    :param kwargs: further :class:`~bdi_ppl.envs.arm.env.ArmEnv` options (``render_mode``, ``controller``, …).
    """

    def __init__(self, variant: str = "ch4", target: int = 0, max_steps: int | None = None,
                 start_noise: float | None = None, success_tol: float = 0.01, **kwargs: Any) -> None:
        if variant not in SHAFT_REACH_VARIANTS:
            raise ValueError(f"variant must be one of {list(SHAFT_REACH_VARIANTS)}; got {variant!r}")
        if target not in (0, 1) or isinstance(target, bool):
            raise ValueError(f"target must be 0 or 1; got {target!r}")
        if not (np.isfinite(success_tol) and success_tol > 0):
            raise ValueError(f"success_tol must be a finite number > 0 (m); got {success_tol!r}")
        row = SHAFT_REACH_VARIANTS[variant]
        noise = row["start_noise"] if start_noise is None else start_noise
        if not (np.isfinite(noise) and 0 <= noise <= 0.05):
            raise ValueError(f"start_noise must be a half-width in [0, 0.05] m; got {start_noise!r}")
        for key in ("rot_axes", "gripper", "start_tcp"):
            if key in kwargs:
                raise ValueError(f"{key} is fixed by the shaft-reach task (xyz action from START_TCP)")
        self.variant, self.target, self.success_tol = variant, int(target), float(success_tol)
        self.task_name: str = row["task_name"]
        self.scene: str = row["scene"]
        kwargs.setdefault("model_config", ArmModelConfig(camera_pos=(0.35, 0.55, 0.75),
                                                         camera_target=(-0.55, -0.13, 0.1)))
        start = START_TCP.copy() if self.scene == "pockets" else post_start(self.target)
        super().__init__(max_steps=row["max_steps"] if max_steps is None else max_steps,
                         start_tcp=start, start_noise={"train": noise, "test": noise}, **kwargs)
        self.grasp_points = GRASP_POINTS.copy()

    # ------------------------------------------------------------------ hooks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        for name, lo, hi in scene_obstacles(self.scene, self.target):
            add_box_obstacle(spec, name, (lo + hi) / 2, (hi - lo) / 2)
        for j, y in enumerate(SHAFT_Y):
            g = spec.worldbody.add_geom()
            g.name, g.type = f"shaft{j}", mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [SHAFT_RADIUS, SHAFT_HEIGHT / 2, 0.0]
            g.pos = [SHAFT_X, y, SHAFT_HEIGHT / 2]
            g.rgba = (0.8, 0.75, 0.2, 1.0) if j == 0 else (0.2, 0.6, 0.85, 1.0)

    def observation(self) -> np.ndarray:
        tcp = self.tcp_position()
        if self.variant == "ch4":
            return np.r_[tcp - self.grasp_points[0], tcp - self.grasp_points[1]]
        return np.r_[self.joint_positions(), tcp, self.grasp_points[self.target]]

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.variant == "ch4":
            g0, g1 = GRASP_POINTS
            return np.r_[_TCP_LO - g0, _TCP_LO - g1], np.r_[_TCP_HI - g0, _TCP_HI - g1]
        return np.r_[JOINT_LIMITS[:, 0], _TCP_LO, _TCP_LO], np.r_[JOINT_LIMITS[:, 1], _TCP_HI, _TCP_HI]

    def is_success(self) -> bool:
        d = np.linalg.norm(self.grasp_points - self.tcp_position(), axis=1)
        return bool(d.min() < self.success_tol)

    # ------------------------------------------------------------------ helpers
    def tcp_of(self, state: np.ndarray) -> np.ndarray:
        """The tcp position (m) of a state of this env's variant (:func:`tcp_from_state`)."""
        return tcp_from_state(self.variant, state)

    def clearance(self) -> float:
        """The gripper's distance (m) to the nearest obstacle (block or post) or the table (the scene's box model,
        :func:`~bdi_ppl.envs.arm.shaft_scene.scene_clearance`)."""
        return float(scene_clearance(self.scene, self.tcp_position(), self.target))
