"""``ur5e_ring_threading``: put a held ring over a peg without touching the neighbouring peg (thesis section 3.6).

The scene (:mod:`~bdi_ppl.envs.arm.ring_scene`): a target peg, a taller neighbouring peg between it and the
start, and a ring (2 mm radial clearance to the peg) **held by the gripper from the start**: a weld
(:meth:`~bdi_ppl.envs.arm.grasp.WeldGrasp.engage`) at the fixed offset ``RING_OFFSET`` from the tcp, which the
task never releases (there is no gripper action). Units: **metres**, **seconds** (one step = one 20 Hz
control period of :class:`~bdi_ppl.envs.arm.env.ArmEnv`).

Two variants (:data:`RING_THREADING_VARIANTS`, ``variant``), each a registered task: ``"v0"``
(``ur5e_ring_threading``, ``bdi_ppl/ur5e_ring_threading-v0``: the ``"over"`` scene, the ring starts beside the
neighbouring peg and goes over it) and ``"round"`` (``ur5e_ring_threading_v1``, ``bdi_ppl/ur5e_ring_threading-v1``,
the calibrated one: the neighbour stands in line between the start and the target and is passed round, its
expert :class:`~bdi_ppl.envs.arm.ring_threading_expert.RoundRingThreadingExpert`). State, action, start noise,
time limit, clearance and ends are the same; the pegs, the start and the goal are the scene's
(:mod:`~bdi_ppl.envs.arm.ring_scene`).

**State** ``[12]`` (float64): the joint angles ``q[6]`` (rad), the tcp xyz and the target peg's top centre
xyz (the thesis: "the robot's joint angles and the 3D coordinates of its arm and each task's target assembly
part (e.g., a shaft, a peg)", 12-D). The ring's centre is ``tcp + RING_OFFSET``.

**Action** ``[3]``: the tool velocity (m/s, world frame), ``±max_speed`` = 0.2 m/s per axis (clipped to the
Box; wrong shape / NaN raises, as :class:`~bdi_ppl.envs.arm.env.ArmEnv`); the orientation is held.

**Start**: the ring's centre at the scene's ``START_RING`` / ``ROUND_START_RING`` + U(±2 cm)³ (the thesis's
ε_s0 ~ U(−0.02 m, 0.02 m) on the end-effector position), the same in ``"train"`` and ``"test"``.

**Ends**: ``"success"`` — the ring threaded: its centre within 3 mm of the target peg's axis and at least
``THREAD_DEPTH`` = 3 cm below the peg's top (the peg then passes through the hole); ``"collision"`` — any
contact of the robot or the ring with a peg or the table (the neighbouring peg is the thesis's failure; we
count the target peg too: with 2 mm clearance, touching it is the bump a real insertion must avoid);
``"timeout"`` — ``max_steps`` = 200 (the thesis's time limit). Replay: ``get_state`` / ``reset_to`` as
:class:`~bdi_ppl.envs.arm.env.ArmEnv` (the weld's relative pose is part of its grasp state).

>>> env = RingThreadingEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, env.max_steps, info["held"]
((12,), 200, True)
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from bdi_ppl.envs.arm.env import ArmEnv
from bdi_ppl.envs.arm.grasp import add_graspable
from bdi_ppl.envs.arm.model import FINGER_STROKE, JOINT_LIMITS, OBSTACLE_PREFIX, ArmModelConfig
from bdi_ppl.envs.arm.ring_scene import (
    PEG_RADIUS,
    RING_HEIGHT,
    RING_INNER,
    RING_OFFSET,
    RING_OUTER,
    RING_SEGMENTS,
    SIM_GRASP_OFFSET,
    SIM_PEG_TOP,
    SIM_PEG_XY,
    SIM_PEGS,
    SIM_RING_NOISE,
    SIM_RING_START,
    SIM_START_TCP,
    SIM_TAB_HEIGHT,
    SIM_TAB_X,
    TARGET_TOP,
    THREAD_DEPTH,
    ring_clearance,
    scene_clearance,
    scene_pegs,
    scene_start,
)

__all__ = ["NEAR_MARGIN", "RING_THREADING_VARIANTS", "RingThreadingEnv", "RingThreadingSimEnv", "near_peg", "near_sim",
           "ring_from_state", "sim_is_held", "sim_ring_from_state"]

#: the registry's "near a clearance" margin (m) of the "over" scene: the ring within 2 cm of a peg
NEAR_MARGIN = 0.02
#: per variant: task name, scene (:data:`~bdi_ppl.envs.arm.ring_scene.SCENES`), the ``near`` hook's margin (m) on
#: :func:`~bdi_ppl.envs.arm.ring_scene.scene_clearance` (the round scene's gripper passes the neighbour 2 cm away:
#: 3 cm, as the post scene of the shaft reach)
RING_THREADING_VARIANTS: dict[str, dict[str, Any]] = {
    "v0": {"task_name": "ur5e_ring_threading", "scene": "over", "near_margin": NEAR_MARGIN},
    "round": {"task_name": "ur5e_ring_threading_v1", "scene": "round", "near_margin": 0.03},
}
_VARIANT_OF_TASK = {v["task_name"]: k for k, v in RING_THREADING_VARIANTS.items()}
_FINGER_OPENING = 0.005  # m per finger: the handle (8 mm wide) sits between the fingers with 1 mm to spare
_TCP_LO, _TCP_HI = np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])
#: ``ur5e_ring_threading_sim``'s contact bits (MuJoCo collides geoms a and b when ``contype_a & conaffinity_b`` or
#: ``contype_b & conaffinity_a``; every other geom keeps MuJoCo's default 1 / 1): the floor sends ``_FLOOR_BIT`` and
#: accepts the default bit, so it still meets every default geom; the ring's geoms send nothing and accept the
#: default bit (the peg, the fingers, the arm; not the floor); the floor proxy accepts only ``_FLOOR_BIT``.
_DEFAULT_BIT, _FLOOR_BIT = 1, 2
#: how far (m) the floor proxy's bottom reaches below the ring's: on 3 soft contacts the resting ring sinks 50 µm
#: deeper than on its segments' 72 (MuJoCo's contacts are springs; more of them are stiffer), so the proxy is that
#: much taller downwards and the ring rests at the height it had (4.998 mm; tests/envs/arm/test_ring_threading.py)
_PROXY_SINK = 5.0e-5


def ring_from_state(states: np.ndarray) -> np.ndarray:
    """The ring centres ``[..., 3]`` (m) of states ``[..., 12]``: ``tcp + RING_OFFSET``."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1:] != (12,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., 12] array; got shape {s.shape}")
    return s[..., 6:9] + RING_OFFSET


def near_peg(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook of the held-ring variants: the :func:`~bdi_ppl.envs.arm.ring_scene.scene_clearance`
    of task ``name``'s scene below its margin (``ur5e_ring_threading``: the ring within ``NEAR_MARGIN`` = 2 cm of a
    peg; ``ur5e_ring_threading_v1``: the ring or the gripper within 3 cm of one)."""
    if name not in _VARIANT_OF_TASK:
        raise ValueError(f"name must be a held-ring task, one of {list(_VARIANT_OF_TASK)}; got {name!r}")
    v = RING_THREADING_VARIANTS[_VARIANT_OF_TASK[name]]
    return scene_clearance(v["scene"], ring_from_state(states)) < v["near_margin"]


class RingThreadingEnv(ArmEnv):
    """The ring-threading task (module docstring).

    :param max_steps: time limit (default 200).
    :param start_noise: half-width (m) of the uniform start noise in train and test (default 0.02).
    :param clearance: the ring's radial clearance to the peg (m; default 0.002: the ring's inner radius is
        ``PEG_RADIUS + clearance``). The thesis's "only 2 mm" does not say radial or diametral; 0.001 reads it
        as diametral (docs/tasks/, "Calibrating the chapter-3 robot tasks on BC"). In (0, 0.005] m.
    :param variant: ``"v0"`` (``ur5e_ring_threading``, the ``"over"`` scene) or ``"round"``
        (``ur5e_ring_threading_v1``: the neighbour in line between the start and the target, passed round;
        :mod:`~bdi_ppl.envs.arm.ring_scene`) (:data:`RING_THREADING_VARIANTS`).
    :param kwargs: further :class:`~bdi_ppl.envs.arm.env.ArmEnv` options (``render_mode``, ``controller``, …).
    """

    task_name = "ur5e_ring_threading"

    def __init__(self, max_steps: int = 200, start_noise: float = 0.02, clearance: float = RING_INNER - PEG_RADIUS,
                 variant: str = "v0", **kwargs: Any) -> None:
        if variant not in RING_THREADING_VARIANTS:
            raise ValueError(f"variant must be one of {list(RING_THREADING_VARIANTS)}; got {variant!r}")
        self.variant = variant
        self.task_name = RING_THREADING_VARIANTS[variant]["task_name"]
        self.scene = RING_THREADING_VARIANTS[variant]["scene"]
        self.pegs = scene_pegs(self.scene)
        self.target_xy = self.pegs[0][1].copy()
        if not (np.isfinite(start_noise) and 0 <= start_noise <= 0.02):
            raise ValueError(f"start_noise must be a half-width in [0, 0.02] m; got {start_noise!r}")
        if isinstance(clearance, bool) or not (np.isfinite(clearance) and 0 < clearance <= 0.005):
            raise ValueError(f"clearance must be the ring's radial clearance in (0, 0.005] m; got {clearance!r}")
        self.radial_clearance = float(clearance)
        self.ring_inner = PEG_RADIUS + self.radial_clearance
        for key in ("rot_axes", "gripper", "start_tcp", "translation_axes"):
            if key in kwargs:
                raise ValueError(f"{key} is fixed by the ring-threading task (xyz action, ring held from the start)")
        kwargs.setdefault("model_config", ArmModelConfig(camera_pos=(0.05, 0.45, 0.45),
                                                         camera_target=(-0.5, -0.02, 0.08)))
        super().__init__(max_steps=max_steps, start_tcp=scene_start(self.scene) - RING_OFFSET,
                         start_noise={"train": start_noise, "test": start_noise}, **kwargs)
        self.ring_body = self.model.body("ring").id
        self.target_top = np.array([self.target_xy[0], self.target_xy[1], TARGET_TOP])

    # ------------------------------------------------------------------ hooks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        for name, xy, top in self.pegs:
            g = spec.worldbody.add_geom()
            g.name, g.type = f"{OBSTACLE_PREFIX}_{name}_peg", mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [PEG_RADIUS, top / 2, 0.0]
            g.pos = [xy[0], xy[1], top / 2]
            g.rgba = (0.85, 0.7, 0.2, 1.0) if name == "target" else (0.15, 0.15, 0.15, 1.0)
        ring = spec.worldbody.add_body()
        ring.name = "ring"
        ring.pos = list(scene_start(self.scene))
        ring.gravcomp = 1.0  # held rigidly: the soft weld does not sag
        ring.add_freejoint()
        mid, half_r = (self.ring_inner + RING_OUTER) / 2, (RING_OUTER - self.ring_inner) / 2
        half_t = RING_OUTER * np.tan(np.pi / RING_SEGMENTS)  # tangential half-length: the segments close the ring
        for k in range(RING_SEGMENTS):
            th = 2 * np.pi * k / RING_SEGMENTS
            g = ring.add_geom()
            g.name, g.type = f"ring{k}", mujoco.mjtGeom.mjGEOM_BOX
            g.size = [half_r, half_t, RING_HEIGHT / 2]
            g.pos = [mid * np.cos(th), mid * np.sin(th), 0.0]
            g.quat = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
            g.mass = 0.005
            g.rgba = (0.75, 0.2, 0.2, 1.0)
        h = ring.add_geom()  # the handle the fingers hold: from the ring's rim to the tcp
        h.name, h.type = "ring_handle", mujoco.mjtGeom.mjGEOM_BOX
        h_lo, h_hi = RING_OUTER - 0.001, -RING_OFFSET[0] + 0.008
        h.size = [(h_hi - h_lo) / 2, 0.004, 0.004]
        h.pos = [(h_hi + h_lo) / 2, 0.0, 0.0]
        h.mass = 0.01
        h.rgba = (0.75, 0.2, 0.2, 1.0)
        for body in ("gripper", "finger_left", "finger_right"):  # the held ring never pushes the gripper
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = body, "ring"
        add_graspable(spec, "ring")

    def reset_scene(self, noise: str) -> None:
        self.hold_from_start(self.ring_body, RING_OFFSET, _FINGER_OPENING)

    def observation(self) -> np.ndarray:
        return np.concatenate((self.joint_positions(), self.tcp_position(), self.target_top))

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.r_[JOINT_LIMITS[:, 0], _TCP_LO, _TCP_LO], np.r_[JOINT_LIMITS[:, 1], _TCP_HI, _TCP_HI]

    def is_success(self) -> bool:
        c = self.ring_position()
        return bool(np.linalg.norm(c[:2] - self.target_xy) < 0.003 and c[2] <= TARGET_TOP - THREAD_DEPTH)

    # ------------------------------------------------------------------ helpers
    def ring_position(self) -> np.ndarray:
        """The ring's centre (m), from MuJoCo (the welded body)."""
        return self.data.xpos[self.ring_body].copy()

    def clearance(self) -> float:
        """The scene's clearance (m) at the ring (:func:`~bdi_ppl.envs.arm.ring_scene.scene_clearance`: on the
        ``"over"`` scene the ring's distance to the nearest peg)."""
        return float(scene_clearance(self.scene, self.ring_position(), inner=self.ring_inner))


# ------------------------------------------------------------------------------------------------ 3.5.2's version
_SIM_TCP_LO, _SIM_TCP_HI = np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])


def sim_ring_from_state(states: np.ndarray) -> np.ndarray:
    """The ring centres ``[..., 3]`` (m) of ``ur5e_ring_threading_sim`` states ``[..., 16]`` (``s[10:13]``)."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1:] != (16,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., 16] array; got shape {s.shape}")
    return s[..., 10:13]


def sim_is_held(states: np.ndarray) -> np.ndarray:
    """Whether the ring is in the closed fingers in states ``[..., 16]``: the fingers closed to ≤ 6 mm and the tcp
    within 6 mm of the ring's grasp point (``ring + SIM_GRASP_OFFSET``)."""
    s = np.asarray(states, dtype=np.float64)
    ring = sim_ring_from_state(s)
    return (s[..., 9] <= 0.006) & (np.linalg.norm(s[..., 6:9] - ring - SIM_GRASP_OFFSET, axis=-1) < 0.006)


def near_sim(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook of ``ur5e_ring_threading_sim``: before the grasp the tcp within 2 cm of the
    ring's grasp point; holding it, the ring within 2 cm of the peg."""
    s = np.asarray(states, dtype=np.float64)
    ring = sim_ring_from_state(s)
    held = sim_is_held(s)
    grasp = np.linalg.norm(s[..., 6:9] - ring - SIM_GRASP_OFFSET, axis=-1) < 0.02
    return np.where(held, ring_clearance(ring, SIM_PEGS) < NEAR_MARGIN, grasp)


class RingThreadingSimEnv(ArmEnv):
    """``ur5e_ring_threading_sim``: the simulation version of thesis 3.5.2 — grasp a ring lying at a random
    position on the table and thread it onto a fixed peg.

    **State** ``[16]`` (float64): joint angles ``q[6]`` (rad), tcp xyz, the finger opening (m per finger), the
    ring's centre xyz, the peg's top centre xyz (the thesis's 51-D robosuite state holds "the robot's joint angles
    and the ring's position"; ours keeps those and adds the tcp, the opening and the peg). **Action** ``[6]``: tool
    velocity xyz (m/s, ±0.2), angular rates about world y and z (rad/s, ±1; the thesis's "rotation (e.g., y,
    z-axes)"), gripper command in [−1, 1] (−1 open … +1 closed; the weld grasp of
    :mod:`~bdi_ppl.envs.arm.grasp` engages when both pads touch the ring's tab, and releases at ≤ 0). **Start**:
    the ring at ``SIM_RING_START`` + U(±3 cm)² on the table (fixed orientation, tab towards +x), the tcp at
    ``SIM_START_TCP`` + U(±2 cm)³, the fingers open. **Ends**: ``"success"`` — the ring threaded (centre within
    3 mm of the peg's axis, ≥ 3 cm below its top); ``"timeout"`` — 200 steps, the only task failure (the thesis:
    "the time limit (200 steps) is this task's only failure condition"): the peg and the table are ordinary
    contacts, not obstacles. The arm touching itself still ends the episode as ``"collision"`` (the base env's
    self-collision stop).

    The lying ring meets the floor through one massless cylinder, ``ring_floor_proxy`` (the ring's outer radius and
    height, centred on it; invisible): its 16 box segments, arm and tab made 72 floor contacts at every substep
    until the grasp (and for all of a failing episode), the cylinder makes at most 4. Contact bits keep the ring's
    real geoms against the peg, the fingers and the arm and the proxy against nothing but the floor
    (``_DEFAULT_BIT``, ``_FLOOR_BIT``); the ring's mass, inertia and resting height are unchanged.

    >>> env = RingThreadingSimEnv()
    >>> obs, info = env.reset(seed=0, options={"noise": "none"})
    >>> obs.shape, env.action_space.shape, env.max_steps, info["held"]
    ((16,), (6,), 200, False)
    """

    task_name = "ur5e_ring_threading_sim"

    def __init__(self, max_steps: int = 200, start_noise: float = 0.02, ring_noise: float = SIM_RING_NOISE,
                 **kwargs: Any) -> None:
        if not (np.isfinite(start_noise) and 0 <= start_noise <= 0.02):
            raise ValueError(f"start_noise must be a half-width in [0, 0.02] m; got {start_noise!r}")
        if not (np.isfinite(ring_noise) and 0 <= ring_noise <= 0.05):
            raise ValueError(f"ring_noise must be a half-width in [0, 0.05] m; got {ring_noise!r}")
        for key in ("rot_axes", "gripper", "start_tcp", "translation_axes", "floor_is_obstacle"):
            if key in kwargs:
                raise ValueError(f"{key} is fixed by the ring-threading simulation task")
        self.ring_noise = float(ring_noise)
        kwargs.setdefault("model_config", ArmModelConfig(camera_pos=(0.1, 0.45, 0.5),
                                                         camera_target=(-0.48, 0.0, 0.05)))
        super().__init__(max_steps=max_steps, rot_axes=(1, 2), gripper=True, start_tcp=SIM_START_TCP.copy(),
                         floor_is_obstacle=False, start_noise={"train": start_noise, "test": start_noise}, **kwargs)
        self.ring_body = self.model.body("ring").id
        self.peg_top = np.array([SIM_PEG_XY[0], SIM_PEG_XY[1], SIM_PEG_TOP])

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_MULTICCD)  # the ring lies flat on the table
        g = spec.worldbody.add_geom()
        g.name, g.type = "peg", mujoco.mjtGeom.mjGEOM_CYLINDER
        g.size = [PEG_RADIUS, SIM_PEG_TOP / 2, 0.0]
        g.pos = [SIM_PEG_XY[0], SIM_PEG_XY[1], SIM_PEG_TOP / 2]
        g.rgba = (0.85, 0.7, 0.2, 1.0)
        floor = spec.geom("floor")  # None with ArmModelConfig(floor=False)
        if floor is not None:  # still meets every default geom (the arm, the fingers), and the ring's proxy
            floor.contype, floor.conaffinity = _FLOOR_BIT, _DEFAULT_BIT
        ring = spec.worldbody.add_body()
        ring.name = "ring"
        ring.pos = list(SIM_RING_START)
        ring.add_freejoint()
        p = ring.add_geom()  # the ring's only contact with the floor (class docstring)
        p.name, p.type = "ring_floor_proxy", mujoco.mjtGeom.mjGEOM_CYLINDER
        p.size = [RING_OUTER, (RING_HEIGHT + _PROXY_SINK) / 2, 0.0]
        p.pos = [0.0, 0.0, -_PROXY_SINK / 2]  # top at the ring's top, bottom _PROXY_SINK below the ring's bottom
        p.mass = 0.0  # the body's inertial stays the segments', arm's and tab's
        p.contype, p.conaffinity = 0, _FLOOR_BIT
        p.solref = [0.004, 1.0]  # as the segments'
        p.group, p.rgba = 3, (0.75, 0.2, 0.2, 0.0)  # not drawn (the renderer draws groups 0-2)
        mid, half_r = (RING_INNER + RING_OUTER) / 2, (RING_OUTER - RING_INNER) / 2
        half_t = RING_OUTER * np.tan(np.pi / RING_SEGMENTS)
        for k in range(RING_SEGMENTS):
            th = 2 * np.pi * k / RING_SEGMENTS
            s = ring.add_geom()
            s.name, s.type = f"ring{k}", mujoco.mjtGeom.mjGEOM_BOX
            s.size = [half_r, half_t, RING_HEIGHT / 2]
            s.pos = [mid * np.cos(th), mid * np.sin(th), 0.0]
            s.quat = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
            s.mass = 0.005
            s.solref = [0.004, 1.0]
            s.rgba = (0.75, 0.2, 0.2, 1.0)
            s.contype, s.conaffinity = 0, _DEFAULT_BIT
        arm_lo, arm_hi = RING_OUTER - 0.001, SIM_TAB_X
        a = ring.add_geom()  # the arm from the rim to the tab, at the ring's height
        a.name, a.type = "ring_arm", mujoco.mjtGeom.mjGEOM_BOX
        a.size = [(arm_hi - arm_lo) / 2, 0.004, RING_HEIGHT / 2]
        a.pos = [(arm_hi + arm_lo) / 2, 0.0, 0.0]
        a.mass, a.rgba, a.solref = 0.005, (0.75, 0.2, 0.2, 1.0), [0.004, 1.0]
        a.contype, a.conaffinity = 0, _DEFAULT_BIT
        t = ring.add_geom()  # the vertical tab the fingers close on
        t.name, t.type = "ring_tab", mujoco.mjtGeom.mjGEOM_BOX
        t.size = [0.006, 0.004, SIM_TAB_HEIGHT / 2]
        t.pos = [SIM_TAB_X, 0.0, SIM_TAB_HEIGHT / 2 - RING_HEIGHT / 2]
        t.mass, t.rgba, t.solref = 0.01, (0.75, 0.2, 0.2, 1.0), [0.004, 1.0]
        t.friction = [1.0, 0.005, 0.0001]
        t.contype, t.conaffinity = 0, _DEFAULT_BIT
        eq = add_graspable(spec, "ring")
        eq.solref = [0.004, 1.0]  # a stiff weld: ≈ 0.2 mm sag instead of ≈ 4 mm at MuJoCo's default

    def reset_scene(self, noise: str) -> None:
        m, d = self.model, self.data
        half = self.ring_noise if noise != "none" else 0.0
        off = self.np_random.uniform(-half, half, size=2) if half > 0 else np.zeros(2)
        adr = m.jnt_qposadr[m.body_jntadr[self.ring_body]]
        d.qpos[adr:adr + 3] = SIM_RING_START + np.r_[off, 0.0]
        d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]

    def observation(self) -> np.ndarray:
        return np.concatenate((self.joint_positions(), self.tcp_position(), (self.gripper_opening(),),
                               self.ring_position(), self.peg_top))

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.r_[JOINT_LIMITS[:, 0], _SIM_TCP_LO, 0.0, _SIM_TCP_LO, _SIM_TCP_LO]
        hi = np.r_[JOINT_LIMITS[:, 1], _SIM_TCP_HI, FINGER_STROKE, _SIM_TCP_HI, _SIM_TCP_HI]
        return lo, hi

    def is_success(self) -> bool:
        c = self.ring_position()
        return bool(np.linalg.norm(c[:2] - SIM_PEG_XY) < 0.003 and c[2] <= SIM_PEG_TOP - THREAD_DEPTH)

    def ring_position(self) -> np.ndarray:
        """The ring's centre (m)."""
        return self.data.xpos[self.ring_body].copy()
