"""The ring-threading scene's geometry (thesis section 3.6), shared by the env, its expert and the registry's
``near`` hook. All lengths in metres, in the robot base frame (z up, the table top z = 0).

The thesis: "inserting a ring into a peg without bumping into another peg"; "the clearance for inserting the
ring is smaller (only 2 mm)"; the ring is held by the robot (its teleoperation follows "a ring grasped by a
human demonstrator"). It gives no other dimensions; ours:

* the **target peg**: a cylinder of radius ``PEG_RADIUS`` = 1 cm, ``TARGET_TOP`` = 8 cm tall, at
  ``TARGET_XY`` = (−0.50, −0.06);
* the **neighbouring peg**: the same radius, ``NEIGHBOUR_TOP`` = 15 cm tall, at ``NEIGHBOUR_XY`` = (−0.50, 0.02),
  between the start and the target: the ring has to pass over it (or around it), and bumping into it is
  the failure the thesis names;
* the **ring**: an annulus of inner radius ``RING_INNER`` = 12 mm (the 2 mm radial clearance to the peg),
  outer radius ``RING_OUTER`` = 20 mm, ``RING_HEIGHT`` = 1 cm, made of 16 box segments (flat inner faces
  12 mm from the axis), with a handle along +x that the fingers hold: the ring's centre is ``RING_OFFSET`` =
  (−45 mm, 0, 0) from the tcp, at the tcp's height, axis vertical (the tool points down);
* the ring's nominal start centre ``START_RING`` = (−0.50, 0.09, 0.14): beside the neighbouring peg, below
  its top; the **safe height** ``SAFE_Z`` = 0.19 m for the ring's centre (its bottom 3.5 cm above the
  neighbour's top); the **goal** ``GOAL_RING`` = (−0.50, −0.06, 0.045): 3.5 cm down the target peg (the
  success test asks for ``THREAD_DEPTH`` = 3 cm; the expert aims 5 mm deeper so it gets there).

:func:`ring_clearance` is the distance between the ring (as a solid annulus) and the nearest peg: what the
expert slows down by. The env's collisions are MuJoCo's contacts of the real geoms.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GOAL_RING", "NEIGHBOUR_TOP", "NEIGHBOUR_XY", "PEG_RADIUS", "PEGS", "RING_HEIGHT", "RING_INNER",
           "RING_OFFSET", "RING_OUTER", "RING_SEGMENTS", "SAFE_Z", "START_RING", "TARGET_TOP", "TARGET_XY",
           "THREAD_DEPTH", "ring_clearance", "SIM_GOAL_RING", "SIM_GRASP_OFFSET", "SIM_PEGS", "SIM_PEG_TOP",
           "SIM_PEG_XY", "SIM_RING_NOISE", "SIM_RING_START", "SIM_SAFE_Z", "SIM_START_TCP", "SIM_TAB_HEIGHT",
           "SIM_TAB_X"]

PEG_RADIUS = 0.01
TARGET_XY = np.array([-0.50, -0.06])
TARGET_TOP = 0.08
NEIGHBOUR_XY = np.array([-0.50, 0.02])
NEIGHBOUR_TOP = 0.15
#: (name, xy, top) of the pegs
PEGS: tuple[tuple[str, np.ndarray, float], ...] = (("target", TARGET_XY, TARGET_TOP),
                                                  ("neighbour", NEIGHBOUR_XY, NEIGHBOUR_TOP))
RING_INNER = PEG_RADIUS + 0.002
RING_OUTER = 0.02
RING_HEIGHT = 0.01
RING_SEGMENTS = 16
#: the ring's centre relative to the tcp (m, world frame at the held orientation)
RING_OFFSET = np.array([-0.045, 0.0, 0.0])
START_RING = np.array([-0.50, 0.09, 0.14])
SAFE_Z = 0.19
THREAD_DEPTH = 0.03
GOAL_RING = np.array([TARGET_XY[0], TARGET_XY[1], TARGET_TOP - THREAD_DEPTH - 0.005])


def ring_clearance(ring: np.ndarray, pegs: tuple[tuple[str, np.ndarray, float], ...] | None = None,
                   inner: float = RING_INNER) -> np.ndarray:
    """Distance (m) from the ring (a solid annulus of inner radius ``inner``, default ``RING_INNER``, centred at
    ``ring [..., 3]``, axis vertical) to the nearest peg of ``pegs`` (default the 3.6 scene's ``PEGS``); 0 where
    they overlap. Horizontally the gap is
    ``RING_INNER − PEG_RADIUS − d`` with the peg in the hole (``d`` the axis distance), ``d − RING_OUTER −
    PEG_RADIUS`` outside, 0 in between; vertically the gap from the ring's bottom to the peg's top; the two
    combine as a Euclidean distance."""
    c = np.asarray(ring, dtype=np.float64)
    out = np.full(c.shape[:-1], np.inf)
    for _, xy, top in PEGS if pegs is None else pegs:
        d = np.linalg.norm(c[..., :2] - xy, axis=-1)
        inside = np.maximum(inner - PEG_RADIUS - d, 0.0)
        outside = np.maximum(d - RING_OUTER - PEG_RADIUS, 0.0)
        g = np.where(d < inner - PEG_RADIUS, inside, outside)
        dz = np.maximum(c[..., 2] - RING_HEIGHT / 2 - top, 0.0)
        out = np.minimum(out, np.hypot(g, dz))
    return out


# ---------------------------------------------------------------------------------------------------------------
# The simulation version of 3.5.2 (``ur5e_ring_threading_sim``): the ring lies on the table at a random position
# and must be grasped first; one fixed peg, no neighbour. The ring has a vertical tab on an arm along +x that the
# open fingers straddle (they close along y); the tab's grasp point is ``SIM_TAB_OFFSET`` from the ring's centre.
SIM_PEG_XY = np.array([-0.50, -0.10])
SIM_PEG_TOP = 0.08
#: the ring's nominal centre on the table (z: half its height) and the half-width of its uniform xy randomisation
SIM_RING_START = np.array([-0.45, 0.10, RING_HEIGHT / 2])
SIM_RING_NOISE = 0.03
#: the tab (an 8 mm thick vertical plate, 4 cm tall from the table) and the tcp's grasp point on it, from the ring's
#: centre (m)
SIM_TAB_X = RING_OUTER + 0.015
SIM_TAB_HEIGHT = 0.04
SIM_GRASP_OFFSET = np.array([SIM_TAB_X, 0.0, 0.03 - RING_HEIGHT / 2])
#: the tcp's nominal start: 12 cm above the ring's nominal grasp point
SIM_START_TCP = SIM_RING_START + SIM_GRASP_OFFSET + np.array([0.0, 0.0, 0.12])
SIM_SAFE_Z = 0.12  # ring centre height for the transfer (its bottom 3.5 cm above the peg's top)
SIM_PEGS: tuple[tuple[str, np.ndarray, float], ...] = (("target", SIM_PEG_XY, SIM_PEG_TOP),)
SIM_GOAL_RING = np.array([SIM_PEG_XY[0], SIM_PEG_XY[1], SIM_PEG_TOP - THREAD_DEPTH - 0.005])
