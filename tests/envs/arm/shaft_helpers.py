"""Helpers shared by the chapter-3 shaft-reach scene tests (post and gap)."""

from __future__ import annotations

import numpy as np

from bdi_ppl.envs.arm.shaft_scene import GRASP_POINTS, GRIPPER_BOXES

#: the fingers' box's half width along y (m), ``GRIPPER_BOXES[0]``
FINGERS_HALF_Y = float(GRIPPER_BOXES[0][1][1])


def ch3_state(tcp: np.ndarray, target: int = 0) -> np.ndarray:
    """A chapter-3 state with the tcp at ``tcp`` (the joint angles do not matter to the experts or the hook)."""
    return np.r_[np.zeros(6), tcp, GRASP_POINTS[target]]
