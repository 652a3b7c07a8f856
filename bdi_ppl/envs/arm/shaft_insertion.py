"""``ur5e_shaft_insertion``: insert a held shaft into either hole of an L-shaped base (thesis section 4.5.3).

The scene (:mod:`~bdi_ppl.envs.arm.insertion_scene`): an L-shaped base on the table with a vertical square hole
near the end of each leg (1 mm clearance to the shaft); the shaft is **held by the gripper from the start** (a
weld at a fixed offset, never released; no gripper action). Units: **metres**, **seconds** (one step = one 20 Hz
control period of :class:`~bdi_ppl.envs.arm.env.ArmEnv`).

**State** ``[6]`` (float64): ``tip − M_0``, ``tip − M_1`` — the shaft tip relative to both hole mouths (4.5.3:
"the relative 3D coordinate between the robot arm and two holes", Q = 6; we take the held shaft's tip as "the
robot arm", since that is what has to enter the hole). The tip is the welded shaft body's (from MuJoCo).

**Action** ``[3]``: the tool velocity (m/s, world frame), ``±max_speed`` = 0.2 m/s per axis (clipped to the Box;
wrong shape / NaN raises, as :class:`~bdi_ppl.envs.arm.env.ArmEnv`); the orientation is held (shaft vertical).

**Start**: the tip at ``START_TIP`` + U(±5 mm)³ (4.5: ε_s0 ~ U(−0.005 m, 0.005 m)), train and test alike.

**Contact** is part of the task: the base and the table are obstacles, and a contact with them (the shaft, the
gripper or the arm) triggers the thesis's impedance-style reaction instead of ending the episode
(``collision_response="reverse"``, "adding reverse direction velocity when the shaft collides with the base"):
while the contact lasts, the command's component into the contact is replaced by ``reverse_speed`` = 0.01 m/s
(0.5 mm per step, half the clearance) away from it. ``info["contact"]`` names the touching geoms.

**Ends**: ``"success"`` — the shaft inserted: its tip at least ``INSERT_DEPTH`` = 2.5 cm below the base's top
inside either hole's square (terminated, +1; the thesis: "whether the shaft is in the hole at the end of the
episode"); ``"timeout"`` — ``max_steps`` = 400 (4.5's time limit; truncated) — the only failure: a shaft resting
on the base or jammed at a hole's edge runs out the time. Replay: ``get_state`` / ``reset_to`` as
:class:`~bdi_ppl.envs.arm.env.ArmEnv` (the weld's relative pose and the reaction's contact normal included).

>>> env = ShaftInsertionEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, env.max_steps, info["held"], env.collision_response
((6,), 400, True, 'reverse')
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from bdi_ppl.envs.arm.env import ArmEnv
from bdi_ppl.envs.arm.grasp import add_graspable
from bdi_ppl.envs.arm.insertion_scene import (
    BASE_HEIGHT,
    HOLE_HALF,
    HOLES,
    INSERT_DEPTH,
    MOUTHS,
    SHAFT_LENGTH,
    SHAFT_RADIUS,
    SHAFT_TIP_BELOW,
    START_TIP,
    base_boxes,
    mouth_clearance,
)
from bdi_ppl.envs.arm.model import ArmModelConfig, add_box_obstacle

__all__ = ["NEAR_MARGIN", "ShaftInsertionEnv", "near_hole", "tip_from_state"]

#: the registry's "near a clearance" margin (m): the tip within 3 cm of a hole mouth (or in a hole)
NEAR_MARGIN = 0.03
_TIP_OFFSET = np.array([0.0, 0.0, -SHAFT_TIP_BELOW])  # tcp → tip (world, held orientation)
_FINGER_OPENING = SHAFT_RADIUS + 0.0005  # m per finger: the fingers hug the shaft
_LO, _HI = np.array([-1.2, -1.2, -0.3]), np.array([1.2, 1.2, 1.4])


def tip_from_state(states: np.ndarray) -> np.ndarray:
    """The shaft tip positions ``[..., 3]`` (m) of states ``[..., 6]``: ``s[0:3] + M_0``."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1:] != (6,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., 6] array; got shape {s.shape}")
    return s[..., 0:3] + MOUTHS[0]


def near_hole(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the tip within ``NEAR_MARGIN`` (3 cm) of a hole mouth, or in a hole."""
    return mouth_clearance(tip_from_state(states)) < NEAR_MARGIN


class ShaftInsertionEnv(ArmEnv):
    """The shaft-insertion task (module docstring).

    :param max_steps: time limit (default 400).
    :param start_noise: half-width (m) of the uniform start noise in train and test (default 0.005).
    :param reverse_speed: the contact reaction's reverse velocity (m/s, default 0.01).
    :param kwargs: further :class:`~bdi_ppl.envs.arm.env.ArmEnv` options (``render_mode``, ``controller``, …).
    """

    task_name = "ur5e_shaft_insertion"

    def __init__(self, max_steps: int = 400, start_noise: float = 0.005, reverse_speed: float = 0.01,
                 **kwargs: Any) -> None:
        if not (np.isfinite(start_noise) and 0 <= start_noise <= 0.02):
            raise ValueError(f"start_noise must be a half-width in [0, 0.02] m; got {start_noise!r}")
        for key in ("rot_axes", "gripper", "start_tcp", "translation_axes", "collision_response"):
            if key in kwargs:
                raise ValueError(f"{key} is fixed by the shaft-insertion task (xyz action, shaft held, contact "
                                 f"reaction 'reverse')")
        kwargs.setdefault("model_config", ArmModelConfig(camera_pos=(-0.36, 0.0, 0.30),
                                                         camera_target=(-0.57, -0.19, 0.08)))
        super().__init__(max_steps=max_steps, start_tcp=START_TIP - _TIP_OFFSET, collision_response="reverse",
                         reverse_speed=reverse_speed, start_noise={"train": start_noise, "test": start_noise},
                         **kwargs)
        self.shaft_body = self.model.body("shaft").id
        self.mouths = MOUTHS.copy()

    # ------------------------------------------------------------------ hooks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        for name, lo, hi in base_boxes():
            add_box_obstacle(spec, name, (lo + hi) / 2, (hi - lo) / 2, rgba=(0.92, 0.92, 0.9, 1.0))
        for j, xy in enumerate(HOLES):  # thin dark markers on the table at the holes' bottoms (visual only)
            g = spec.worldbody.add_geom()
            g.name, g.type = f"hole{j}_marker", mujoco.mjtGeom.mjGEOM_BOX
            g.size, g.pos = [HOLE_HALF, HOLE_HALF, 0.0005], [xy[0], xy[1], 0.0005]
            g.contype = g.conaffinity = 0
            g.rgba = (0.15, 0.15, 0.15, 1.0)
        shaft = spec.worldbody.add_body()
        shaft.name = "shaft"
        shaft.pos = list(START_TIP + [0.0, 0.0, SHAFT_LENGTH / 2])
        shaft.gravcomp = 1.0  # held rigidly: the weld does not sag
        shaft.add_freejoint()
        g = shaft.add_geom()
        g.name, g.type = "shaft", mujoco.mjtGeom.mjGEOM_CYLINDER
        g.size = [SHAFT_RADIUS, SHAFT_LENGTH / 2, 0.0]
        g.mass = 0.05
        g.rgba = (0.75, 0.75, 0.8, 1.0)
        for body in ("gripper", "finger_left", "finger_right"):  # the held shaft never pushes the gripper
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = body, "shaft"
        eq = add_graspable(spec, "shaft")
        eq.solref = [0.004, 1.0]  # a stiff weld: the shaft's contacts with the hole must not bend it off the tcp

    def reset_scene(self, noise: str) -> None:
        self.hold_from_start(self.shaft_body, _TIP_OFFSET + [0.0, 0.0, SHAFT_LENGTH / 2], _FINGER_OPENING)

    def observation(self) -> np.ndarray:
        tip = self.tip_position()
        return np.r_[tip - self.mouths[0], tip - self.mouths[1]]

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        m0, m1 = MOUTHS
        return np.r_[_LO - m0, _LO - m1], np.r_[_HI - m0, _HI - m1]

    def is_success(self) -> bool:
        return self.inserted_hole() is not None and bool(self.tip_position()[2] <= BASE_HEIGHT - INSERT_DEPTH)

    # ------------------------------------------------------------------ helpers
    def tip_position(self) -> np.ndarray:
        """The shaft tip (m): the welded shaft body's axis end, from MuJoCo."""
        d = self.data
        return d.xpos[self.shaft_body] - d.xmat[self.shaft_body].reshape(3, 3)[:, 2] * (SHAFT_LENGTH / 2)

    def inserted_hole(self) -> int | None:
        """The hole (0 or 1) the tip is in (below the base's top, inside its square), or None."""
        tip = self.tip_position()
        if tip[2] > BASE_HEIGHT:
            return None
        inside = np.flatnonzero(np.all(np.abs(tip[:2] - HOLES) <= HOLE_HALF, axis=1))
        return int(inside[0]) if inside.size else None

    def clearance(self) -> float:
        """The tip's distance (m) to the nearest mouth (:func:`~bdi_ppl.envs.arm.insertion_scene.mouth_clearance`)."""
        return float(mouth_clearance(self.tip_position()))
