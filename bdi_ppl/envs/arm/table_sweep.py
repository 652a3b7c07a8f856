"""``ur5e_table_sweep``: sweep two gears off a table with the UR5e, in either order (thesis section 4.5.1).

The scene (:mod:`~bdi_ppl.envs.arm.sweep_scene`): a table with two free gears; the tool (the closed
gripper) moves at a fixed height just above the table and pushes the gears through MuJoCo contact (pushing
a gear is the task, not a collision). Units: **metres**, **seconds** (one step = one 20 Hz control period of
:class:`~bdi_ppl.envs.arm.env.ArmEnv`).

**State** ``[4]`` (float64): ``tool_xy − gear0_xy``, ``tool_xy − gear1_xy`` (the thesis: "the relative 2D
coordinate from the robotic arm to two gears", Q = 4; the tool is the tcp). A gear that fell off stays in
the state where it lies on the floor.

**Action** ``[2]``: the tool's xy velocity (m/s, world frame), ``±max_speed`` = 0.2 m/s per axis (clipped
to the Box; wrong shape / NaN raises); the tool's height ``SWEEP_Z`` and orientation are held by the
controller (``translation_axes=(0, 1)``: the z velocity is commanded 0, the pose reference keeps the start
height).

**Start**: the tool at ``START_TCP`` + U(±5 cm)² in x and y (the thesis's ε_s0 ~ U(−0.05 m, 0.05 m) on
each element of the state; the gears start at fixed coordinates, so all four relative coordinates move with
the tool), in both ``"train"`` and ``"test"``.

**Friction** (the thesis's reason BC fails: "the dynamic behavior of gears varying between the test
execution and training due to environmental variations (e.g., friction between gears and the table)").
The gear–table sliding friction is ``friction["train"]`` = 0.5 after ``reset(options={"noise": "train"})``
(and ``"none"``) and ``friction["test"]`` = 0.15 after ``"test"`` — the study loops demonstrate in
``"train"`` and evaluate in ``"test"``. 0.5 is a plastic gear on a wooden / laminate table; 0.15 a slick
(waxed or dusty) one. With the lower friction a gear that is hit by the tool slides 3.3× further
(``v²/2μg``) and rotates away from the pushing direction more easily, so the states after the first
contact differ from the demonstrated ones. (MuJoCo takes the larger friction of two geoms in contact, so
the table's geom friction is 0.01 and a gear's geom friction *is* the gear–table value; the tool's finger
pads have 1.5, so tool–gear contacts are unchanged by the switch.) ``friction=`` sets both values.

**Ends**: ``"success"`` — both gears off the table (their centres below the table top; the thesis scores
"the number of gears swept out of the table at the end of the test execution episode"; ``info
["gears_off"]`` is that number at every step); ``"collision"`` — the robot touching the table or the floor
(the tool is held 7 mm above the table, so only a failure of the height hold could cause it);
``"timeout"`` — ``max_steps`` = 400 (the chapter-4 robot experiments' time limit, thesis 4.5). Replay:
``get_state`` / ``reset_to`` restore the friction mode with MuJoCo's state (``task_state``).

>>> env = TableSweepEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, env.action_space.shape, env.max_steps, info["gears_off"]
((4,), (2,), 400, 0)
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from bdi_ppl.envs.arm.env import ArmEnv
from bdi_ppl.envs.arm.model import ArmModelConfig, add_box_obstacle
from bdi_ppl.envs.arm.sweep_scene import (
    GEAR_HEIGHT,
    GEAR_MASS,
    GEAR_RADIUS,
    GEAR_START,
    START_TCP,
    TABLE_CENTRE,
    TABLE_HALF,
    TABLE_Z,
    gear_clearance,
)

__all__ = ["DEFAULT_FRICTION", "NEAR_MARGIN", "TableSweepEnv", "near_gear"]

#: gear–table sliding friction per noise mode ("none" uses "train")
DEFAULT_FRICTION = {"train": 0.5, "test": 0.15}
#: the registry's "near a clearance" margin (m): the tool within 3 cm of a gear
NEAR_MARGIN = 0.03
_TABLE_FRICTION = 0.01
_BOUND = 5.0  # |relative coordinate| bound (m): a gear on the floor stays within the 4 × 4 m floor


def near_gear(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the tool within ``NEAR_MARGIN`` (3 cm) of either gear
    (:func:`~bdi_ppl.envs.arm.sweep_scene.gear_clearance`)."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1:] != (4,) or not np.all(np.isfinite(s)):
        raise ValueError(f"states must be a finite [..., 4] array for {name!r}; got shape {s.shape}")
    return np.minimum(gear_clearance(s[..., 0:2]), gear_clearance(s[..., 2:4])) < NEAR_MARGIN


class TableSweepEnv(ArmEnv):
    """The table-sweep task (module docstring).

    :param max_steps: time limit (default 400).
    :param start_noise: half-width (m) of the uniform xy start noise in train and test (default 0.05).
    :param friction: gear–table sliding friction per mode, ``{"train": μ, "test": μ}`` (default
        :data:`DEFAULT_FRICTION`; a partial dict updates it).
    :param kwargs: further :class:`~bdi_ppl.envs.arm.env.ArmEnv` options (``render_mode``, ``controller``, …).
    """

    task_name = "ur5e_table_sweep"

    def __init__(self, max_steps: int = 400, start_noise: float = 0.05, friction: dict[str, float] | None = None,
                 **kwargs: Any) -> None:
        if not (np.isfinite(start_noise) and 0 <= start_noise <= 0.05):
            raise ValueError(f"start_noise must be a half-width in [0, 0.05] m; got {start_noise!r}")
        fr = {**DEFAULT_FRICTION, **(friction or {})}
        if set(fr) != {"train", "test"} or any(not (np.isfinite(v) and 0 < v <= 2) for v in fr.values()):
            raise ValueError(f"friction must map 'train'/'test' to values in (0, 2]; got {friction!r}")
        for key in ("rot_axes", "gripper", "start_tcp", "translation_axes"):
            if key in kwargs:
                raise ValueError(f"{key} is fixed by the table-sweep task (xy action at a fixed height)")
        self.friction = {k: float(v) for k, v in fr.items()}
        self.friction_mode = "train"
        kwargs.setdefault("model_config", ArmModelConfig(camera_pos=(-1.1, 0.0, 0.7),
                                                         camera_target=(-0.5, 0.0, 0.1)))
        super().__init__(max_steps=max_steps, start_tcp=START_TCP.copy(), translation_axes=(0, 1),
                         start_noise={"train": start_noise, "test": start_noise}, **kwargs)
        self.gear_bodies = [self.model.body(f"gear{j}").id for j in range(2)]
        self.gear_geoms = [self.model.geom(f"gear{j}").id for j in range(2)]

    # ------------------------------------------------------------------ hooks
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        # several contact points per convex pair (a gear lies flat on the table, not on one point)
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_MULTICCD)
        table = add_box_obstacle(spec, "table", TABLE_CENTRE, TABLE_HALF, rgba=(0.75, 0.65, 0.5, 1.0))
        table.friction = [_TABLE_FRICTION, 0.005, 0.0001]
        for j, (x, y) in enumerate(GEAR_START):
            b = spec.worldbody.add_body()
            b.name = f"gear{j}"
            b.pos = [x, y, TABLE_Z + GEAR_HEIGHT / 2]
            b.add_freejoint()
            g = b.add_geom()
            g.name, g.type = f"gear{j}", mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [GEAR_RADIUS, GEAR_HEIGHT / 2, 0.0]
            g.mass = GEAR_MASS
            g.friction = [DEFAULT_FRICTION["train"], 0.005, 0.0001]
            g.solref = [0.004, 1.0]  # stiffer than MuJoCo's default 0.02 s: ≈ 0.2 mm sinking instead of 8 mm
            g.rgba = (0.2, 0.45, 0.9, 1.0) if j == 0 else (0.2, 0.75, 0.3, 1.0)

    def sample_start(self, noise: str) -> np.ndarray:
        half = self.start_noise[noise]
        off = self.np_random.uniform(-half, half, size=2) if half > 0 else np.zeros(2)
        return self.start_tcp + np.r_[off, 0.0]

    def reset_scene(self, noise: str) -> None:
        m, d = self.model, self.data
        for side in ("left", "right"):  # the closed fingers are the tool
            d.qpos[m.joint(f"finger_{side}").qposadr[0]] = 0.0
        d.ctrl[self.gripper_act] = 0.0
        self._set_friction("test" if noise == "test" else "train")

    def observation(self) -> np.ndarray:
        tool, gears = self.tcp_position()[:2], self.gear_positions()[:, :2]
        return np.r_[tool - gears[0], tool - gears[1]]

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(4, -_BOUND), np.full(4, _BOUND)

    def is_success(self) -> bool:
        return bool(self.gears_off_table().all())

    def task_state(self) -> dict[str, Any]:
        return {"friction_mode": self.friction_mode}

    def set_task_state(self, state: dict[str, Any]) -> None:
        mode = state.get("friction_mode", "train")
        if mode not in self.friction:
            raise ValueError(f"state['task']['friction_mode'] must be 'train' or 'test'; got {mode!r}")
        self._set_friction(mode)

    def _info(self, contact: tuple | None) -> dict[str, Any]:
        info = super()._info(contact)
        info["gears_off"] = int(self.gears_off_table().sum())
        return info

    # ------------------------------------------------------------------ helpers
    def _set_friction(self, mode: str) -> None:
        self.friction_mode = mode
        for g in self.gear_geoms:
            self.model.geom_friction[g, 0] = self.friction[mode]

    def gear_positions(self) -> np.ndarray:
        """The gears' centres ``[2, 3]`` (m)."""
        return self.data.xpos[self.gear_bodies].copy()

    def gears_off_table(self) -> np.ndarray:
        """Whether each gear is off the table (its centre below the table top) ``[2]`` bool."""
        return self.gear_positions()[:, 2] < TABLE_Z

    def gear_friction(self) -> float:
        """The current gear–table sliding friction."""
        return float(self.model.geom_friction[self.gear_geoms[0], 0])
