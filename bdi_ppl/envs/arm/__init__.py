"""The UR5e arm in MuJoCo (issue 13): a model of our own from the published DH table, masses and inertias
(:mod:`~bdi_ppl.envs.arm.model`, :mod:`~bdi_ppl.envs.arm.kinematics`), Cartesian velocity control by damped
least squares (:mod:`~bdi_ppl.envs.arm.controller`), weld grasping (:mod:`~bdi_ppl.envs.arm.grasp`) and a
Gymnasium base env that tasks subclass (:mod:`~bdi_ppl.envs.arm.env`). See "The UR5e arm" in ``docs/tasks/``.

``MUJOCO_GL`` defaults to ``egl`` here (offscreen rendering without a display), as in ``bdi_ppl.cli``; it only
takes effect if MuJoCo was not imported before.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from bdi_ppl.envs.arm.controller import CartesianVelocityController, ControllerConfig  # noqa: E402
from bdi_ppl.envs.arm.env import ArmEnv, solve_ik  # noqa: E402
from bdi_ppl.envs.arm.grasp import WeldGrasp, add_graspable  # noqa: E402
from bdi_ppl.envs.arm.kinematics import dh_fk, dh_frames  # noqa: E402
from bdi_ppl.envs.arm.model import (  # noqa: E402
    HOME_Q,
    ArmModelConfig,
    add_box_obstacle,
    build_arm_spec,
    set_arm_pose,
)

__all__ = ["HOME_Q", "ArmEnv", "ArmModelConfig", "CartesianVelocityController", "ControllerConfig", "WeldGrasp",
           "add_box_obstacle", "add_graspable", "build_arm_spec", "dh_fk", "dh_frames", "set_arm_pose", "solve_ik"]
