"""The shaft-insertion scene's geometry (thesis section 4.5.3), shared by the env, its expert and the registry's
``near`` hook. All lengths in metres, in the robot base frame (z up, the table top z = 0).

The thesis: "inserting the assembly supplies (e.g., shaft) into one of the holes (on both side of white 'L'
shaped base)"; "the clearance for inserting shaft is smaller (only 1 mm)"; the shaft is grasped by the robot
from the start. It gives no dimensions; ours:

* the **base**: an L lying on the table, ``BASE_HEIGHT`` = 4 cm tall, its outer corner at ``BASE_CORNER`` =
  (−0.62, −0.24); one leg along +x, one along +y, each ``LEG_LENGTH`` = 12 cm long and ``LEG_WIDTH`` = 7 cm
  wide. Near each leg's end a vertical through-hole: a square of half-width ``HOLE_HALF`` = 7 mm, so the
  shaft (radius ``SHAFT_RADIUS`` = 6 mm) has **1 mm** clearance to each face. The hole centres are
  ``HOLES[0]`` = (−0.535, −0.205) (the x leg) and ``HOLES[1]`` = (−0.585, −0.155) (the y leg). Their midpoint
  (−0.56, −0.18) is on the base's solid corner, so a policy that averages the two routes puts the shaft onto
  the base between the holes (Figure 4.8 c, "uni-modal failure"). The base is 8 boxes
  (:func:`base_boxes`), named ``obstacle_base…``;
* the **shaft**: a cylinder of radius 6 mm and ``SHAFT_LENGTH`` = 10.5 cm, axis vertical, held between the
  fingers (a weld, :mod:`~bdi_ppl.envs.arm.grasp`) from the start: its top 2 cm above the tcp, its **tip**
  ``SHAFT_TIP_BELOW`` = 8.5 cm below the tcp (6 cm below the finger tips, so the fingers stay 2.5 cm above
  the base at full depth);
* the hole **mouth** ``M_j``: the hole's centre at the base's top; the **approach point** ``A_j`` of the tip
  ``APPROACH_HEIGHT`` = 4 cm above the mouth; the **goal** of the tip ``INSERT_GOAL`` = 3.5 cm below the
  mouth (the success test asks for ``INSERT_DEPTH`` = 2.5 cm);
* the start: the tip at ``START_TIP`` = (−0.49, −0.11, 0.215): 10 cm from the holes' midpoint along the L's
  diagonal (the two holes are symmetric about it), 17.5 cm above the base.

:func:`mouth_clearance` is the tip's distance to the nearest mouth (0 once below the base's top inside a hole's
square): what the expert slows down by and the ``near`` hook thresholds. The env's contacts are MuJoCo's.
"""

from __future__ import annotations

import numpy as np

__all__ = ["APPROACH_HEIGHT", "BASE_CORNER", "BASE_HEIGHT", "HOLES", "HOLE_HALF", "INSERT_DEPTH", "INSERT_GOAL",
           "LEG_LENGTH", "LEG_WIDTH", "MOUTHS", "SHAFT_LENGTH", "SHAFT_RADIUS", "SHAFT_TIP_BELOW", "START_TIP",
           "approach_point", "base_boxes", "goal_point", "mouth_clearance"]

BASE_CORNER = np.array([-0.62, -0.24])
BASE_HEIGHT = 0.04
LEG_LENGTH = 0.12
LEG_WIDTH = 0.07
SHAFT_RADIUS = 0.006
HOLE_HALF = SHAFT_RADIUS + 0.001  # 1 mm clearance to each face of the square hole
SHAFT_LENGTH = 0.105
SHAFT_TIP_BELOW = 0.085  # tcp → tip (m, straight down at the held orientation)
#: hole centres (xy) [2, 2]: near the end of the x leg and of the y leg
HOLES = BASE_CORNER + np.array([[LEG_LENGTH - LEG_WIDTH / 2, LEG_WIDTH / 2],
                                [LEG_WIDTH / 2, LEG_LENGTH - LEG_WIDTH / 2]])
#: the mouths M_j (hole centre at the base's top) [2, 3]
MOUTHS = np.c_[HOLES, np.full(2, BASE_HEIGHT)]
APPROACH_HEIGHT = 0.04
INSERT_DEPTH = 0.025
INSERT_GOAL = 0.035
_DIAGONAL = np.array([1.0, 1.0]) / np.sqrt(2.0)
START_TIP = np.r_[HOLES.mean(axis=0) + 0.10 * _DIAGONAL, BASE_HEIGHT + 0.175]


def approach_point(j: int) -> np.ndarray:
    """``A_j``: the tip ``APPROACH_HEIGHT`` above mouth ``j`` (m)."""
    return MOUTHS[j] + np.array([0.0, 0.0, APPROACH_HEIGHT])


def goal_point(j: int) -> np.ndarray:
    """The tip's goal in hole ``j``: ``INSERT_GOAL`` below its mouth (m)."""
    return MOUTHS[j] - np.array([0.0, 0.0, INSERT_GOAL])


def _frame(lo: np.ndarray, hi: np.ndarray, hole: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rectangle ``lo``–``hi`` (xy) minus a square of half-width ``HOLE_HALF`` at ``hole``, as 4 boxes."""
    h0, h1 = hole - HOLE_HALF, hole + HOLE_HALF
    return [(lo, np.array([h0[0], hi[1]])), (np.array([h1[0], lo[1]]), hi),
            (np.array([h0[0], lo[1]]), np.array([h1[0], h0[1]])), (np.array([h0[0], h1[1]]), np.array([h1[0], hi[1]]))]


def base_boxes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The L base as ``(name, lower corner, upper corner)`` boxes (m): each leg a frame around its hole."""
    c, a, w = BASE_CORNER, LEG_LENGTH, LEG_WIDTH
    legs = [(c, c + [a, w], HOLES[0]), (c + [0.0, w], c + [w, a], HOLES[1])]
    out = []
    for k, (lo, hi, hole) in enumerate(legs):
        for i, (blo, bhi) in enumerate(_frame(np.asarray(lo), np.asarray(hi), hole)):
            out.append((f"base{k}{i}", np.r_[blo, 0.0], np.r_[bhi, BASE_HEIGHT]))
    return out


def mouth_clearance(tip: np.ndarray) -> np.ndarray:
    """Distance (m) from the shaft tip ``[..., 3]`` to the nearest hole mouth; 0 where the tip is below the base's
    top inside a hole's square (in the hole, 1 mm from its faces); shape ``tip.shape[:-1]``."""
    p = np.asarray(tip, dtype=np.float64)
    d = np.linalg.norm(p[..., None, :] - MOUTHS, axis=-1)  # [..., 2]
    inside = (p[..., None, 2] <= BASE_HEIGHT) & np.all(np.abs(p[..., None, :2] - HOLES) <= HOLE_HALF, axis=-1)
    return np.where(inside, 0.0, d).min(axis=-1)
