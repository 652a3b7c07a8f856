"""``ur5e_ring_threading``: put a held ring over a peg without touching the neighbouring peg (thesis section 3.6).

The scene (:mod:`~bdi_ppl.envs.arm.ring_scene`): a target peg, a taller neighbouring peg between it and the
start, and a ring (2 mm radial clearance to the peg) **held by the gripper from the start**: a weld
(:meth:`~bdi_ppl.envs.arm.grasp.WeldGrasp.engage`) at the fixed offset ``RING_OFFSET`` from the tcp, which the
task never releases (there is no gripper action). Units: **metres**, **seconds** (one step = one 20 Hz
control period of :class:`~bdi_ppl.envs.arm.env.ArmEnv`).

**State** ``[12]`` (float64): the joint angles ``q[6]`` (rad), the tcp xyz and the target peg's top centre
xyz (the thesis: "the robot's joint angles and the 3D coordinates of its arm and each task's target assembly
part (e.g., a shaft, a peg)", 12-D). The ring's centre is ``tcp + RING_OFFSET``.

**Action** ``[3]``: the tool velocity (m/s, world frame), ``±max_speed`` = 0.2 m/s per axis (clipped to the
Box; wrong shape / NaN raises, as :class:`~bdi_ppl.envs.arm.env.ArmEnv`); the orientation is held.

**Start**: the ring's centre at ``START_RING`` + U(±2 cm)³ (the thesis's ε_s0 ~ U(−0.02 m, 0.02 m) on the
end-effector position), the same in ``"train"`` and ``"test"``.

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
    PEGS,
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
    START_RING,
    TARGET_TOP,
    TARGET_XY,
    THREAD_DEPTH,
    ring_clearance,
)

__all__ = ["NEAR_MARGIN", "RingThreadingEnv", "RingThreadingSimEnv", "near_peg", "near_sim", "ring_from_state",
           "sim_is_held", "sim_ring_from_state"]

#: the registry's "near a clearance" margin (m): the ring within 2 cm of a peg
NEAR_MARGIN = 0.02
_FINGER_OPENING = 0.005  # m per finger: the handle (8 mm wide) sits between the fingers with 1 mm to spare
_TCP_LO, _TCP_HI = np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])
TARGET_TOP_CENTRE = np.array([TARGET_XY[0], TARGET_XY[1], TARGET_TOP])


def ring_from_state(states: np.ndarray) -> np.ndarray:
    """The ring centres ``[..., 3]`` (m) of states ``[..., 12]``: ``tcp + RING_OFFSET``."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1:] != (12,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., 12] array; got shape {s.shape}")
    return s[..., 6:9] + RING_OFFSET


def near_peg(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the ring within ``NEAR_MARGIN`` (2 cm) of a peg."""
    return ring_clearance(ring_from_state(states)) < NEAR_MARGIN


class RingThreadingEnv(ArmEnv):
    """The ring-threading task (module docstring).

    :param max_steps: time limit (default 200).
    :param start_noise: half-width (m) of the uniform start noise in train and test (default 0.02).
    :param clearance: the ring's radial clearance to the peg (m; default 0.002: the ring's inner radius is
        ``PEG_RADIUS + clearance``). The thesis's "only 2 mm" does not say radial or diametral; 0.001 reads it
        as diametral (docs/envs.md, "Calibrating the chapter-3 robot tasks on BC"). In (0, 0.005] m.
    :param kwargs: further :class:`~bdi_ppl.envs.arm.env.ArmEnv` options (``render_mode``, ``controller``, …).
    """

    task_name = "ur5e_ring_threading"

    def __init__(self, max_steps: int = 200, start_noise: float = 0.02, clearance: float = RING_INNER - PEG_RADIUS,
                 **kwargs: Any) -> None:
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
        super().__init__(max_steps=max_steps, start_tcp=START_RING - RING_OFFSET,
                         start_noise={"train": start_noise, "test": start_noise}, **kwargs)
        self.ring_body = self.model.body("ring").id
        self.target_top = TARGET_TOP_CENTRE.copy()

    # ------------------------------------------------------------------ hooks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        for name, xy, top in PEGS:
            g = spec.worldbody.add_geom()
            g.name, g.type = f"{OBSTACLE_PREFIX}_{name}_peg", mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [PEG_RADIUS, top / 2, 0.0]
            g.pos = [xy[0], xy[1], top / 2]
            g.rgba = (0.85, 0.7, 0.2, 1.0) if name == "target" else (0.15, 0.15, 0.15, 1.0)
        ring = spec.worldbody.add_body()
        ring.name = "ring"
        ring.pos = list(START_RING)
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
        return np.r_[self.joint_positions(), self.tcp_position(), self.target_top]

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.r_[JOINT_LIMITS[:, 0], _TCP_LO, _TCP_LO], np.r_[JOINT_LIMITS[:, 1], _TCP_HI, _TCP_HI]

    def is_success(self) -> bool:
        c = self.ring_position()
        return bool(np.linalg.norm(c[:2] - TARGET_XY) < 0.003 and c[2] <= TARGET_TOP - THREAD_DEPTH)

    # ------------------------------------------------------------------ helpers
    def ring_position(self) -> np.ndarray:
        """The ring's centre (m), from MuJoCo (the welded body)."""
        return self.data.xpos[self.ring_body].copy()

    def clearance(self) -> float:
        """The ring's distance (m) to the nearest peg (:func:`~bdi_ppl.envs.arm.ring_scene.ring_clearance`)."""
        return float(ring_clearance(self.ring_position(), inner=self.ring_inner))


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
        ring = spec.worldbody.add_body()
        ring.name = "ring"
        ring.pos = list(SIM_RING_START)
        ring.add_freejoint()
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
        arm_lo, arm_hi = RING_OUTER - 0.001, SIM_TAB_X
        a = ring.add_geom()  # the arm from the rim to the tab, at the ring's height
        a.name, a.type = "ring_arm", mujoco.mjtGeom.mjGEOM_BOX
        a.size = [(arm_hi - arm_lo) / 2, 0.004, RING_HEIGHT / 2]
        a.pos = [(arm_hi + arm_lo) / 2, 0.0, 0.0]
        a.mass, a.rgba, a.solref = 0.005, (0.75, 0.2, 0.2, 1.0), [0.004, 1.0]
        t = ring.add_geom()  # the vertical tab the fingers close on
        t.name, t.type = "ring_tab", mujoco.mjtGeom.mjGEOM_BOX
        t.size = [0.006, 0.004, SIM_TAB_HEIGHT / 2]
        t.pos = [SIM_TAB_X, 0.0, SIM_TAB_HEIGHT / 2 - RING_HEIGHT / 2]
        t.mass, t.rgba, t.solref = 0.01, (0.75, 0.2, 0.2, 1.0), [0.004, 1.0]
        t.friction = [1.0, 0.005, 0.0001]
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
        return np.r_[self.joint_positions(), self.tcp_position(), self.gripper_opening(), self.ring_position(),
                     self.peg_top]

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
