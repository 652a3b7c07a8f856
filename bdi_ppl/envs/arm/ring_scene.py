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

Two scenes (:data:`SCENES`), served by one function :func:`scene_clearance` (env, expert, ``near`` hook):

* ``"over"`` (``ur5e_ring_threading``): the pegs above; the ring starts beside the neighbour, below its top, and
  goes over it at ``SAFE_Z``;
* ``"round"`` (``ur5e_ring_threading_v1``): the pegs stand on one line along x (y = ``ROUND_LINE_Y``): the
  target at ``ROUND_TARGET_XY`` = (−0.62, −0.06), the neighbour ``ROUND_SETBACK`` = 14 cm in front of it (+x) at
  ``ROUND_NEIGHBOUR_XY`` = (−0.48, −0.06), ``ROUND_NEIGHBOUR_TOP`` = 20 cm tall (8 cm above the ring's centre at
  the approach height, above the gripper's palm: it is passed round, not over); the ring's nominal start
  ``ROUND_START_RING`` is ``ROUND_START_AHEAD`` = 12 cm in front of the neighbour, in line with it, at the
  approach height ``ROUND_APPROACH_Z`` = 12 cm (the ring's bottom 3.5 cm above the target's top), so the two
  ways round it meet where the start is (a demonstration whose command jumps with the state). Its clearance is
  the nearer of the ring's (:func:`ring_clearance`) and the gripper's (:func:`gripper_peg_clearance`: the
  gripper as the shaft scene's tcp-centred boxes ``GRIPPER_BOXES``, the pegs as cylinders), since the palm
  (11 cm wide along y) passes the neighbour closer than the ring does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ROUND_APPROACH_Z", "ROUND_GOAL_RING", "ROUND_LINE_Y", "ROUND_NEIGHBOUR_TOP", "ROUND_NEIGHBOUR_XY",
           "ROUND_PEGS", "ROUND_SETBACK", "ROUND_START_AHEAD", "ROUND_START_RING", "ROUND_TARGET_XY", "SCENES",
           "gripper_peg_clearance", "scene_clearance", "scene_goal", "scene_pegs", "scene_start", "GOAL_RING",
           "NEIGHBOUR_TOP", "NEIGHBOUR_XY", "PEG_RADIUS", "PEGS", "RING_HEIGHT", "RING_INNER",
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
# The scenes (module docstring): "over" (the pegs above) and "round" (ur5e_ring_threading_v1)
SCENES = ("over", "round")
ROUND_LINE_Y = -0.06
ROUND_SETBACK = 0.14  # the neighbour's axis in front of (+x) the target's (m)
ROUND_START_AHEAD = 0.12  # the ring's nominal start centre in front of (+x) the neighbour's axis (m)
ROUND_TARGET_XY = np.array([-0.62, ROUND_LINE_Y])
ROUND_NEIGHBOUR_XY = np.array([ROUND_TARGET_XY[0] + ROUND_SETBACK, ROUND_LINE_Y])
ROUND_NEIGHBOUR_TOP = 0.20
ROUND_APPROACH_Z = 0.12
ROUND_PEGS: tuple[tuple[str, np.ndarray, float], ...] = (("target", ROUND_TARGET_XY, TARGET_TOP),
                                                        ("neighbour", ROUND_NEIGHBOUR_XY, ROUND_NEIGHBOUR_TOP))
ROUND_START_RING = np.array([ROUND_NEIGHBOUR_XY[0] + ROUND_START_AHEAD, ROUND_LINE_Y, ROUND_APPROACH_Z])
ROUND_GOAL_RING = np.array([ROUND_TARGET_XY[0], ROUND_TARGET_XY[1], TARGET_TOP - THREAD_DEPTH - 0.005])


def _check_scene(scene: str) -> str:
    if scene not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}; got {scene!r}")
    return scene


def scene_pegs(scene: str) -> tuple[tuple[str, np.ndarray, float], ...]:
    """The (name, xy, top) of ``scene``'s pegs (m): ``"over"``: :data:`PEGS`; ``"round"``: :data:`ROUND_PEGS`."""
    return PEGS if _check_scene(scene) == "over" else ROUND_PEGS


def scene_start(scene: str) -> np.ndarray:
    """The ring's nominal start centre (m) in ``scene``."""
    return (START_RING if _check_scene(scene) == "over" else ROUND_START_RING).copy()


def scene_goal(scene: str) -> np.ndarray:
    """The ring's goal centre (m) in ``scene``: 3.5 cm down the target peg."""
    return (GOAL_RING if _check_scene(scene) == "over" else ROUND_GOAL_RING).copy()


def gripper_peg_clearance(tcp: np.ndarray, pegs: tuple[tuple[str, np.ndarray, float], ...] = ROUND_PEGS
                          ) -> np.ndarray:
    """Distance (m) from the gripper at ``tcp`` ``[..., 3]`` (the shaft scene's tcp-centred boxes
    :data:`~bdi_ppl.envs.arm.shaft_scene.GRIPPER_BOXES`: fingers + palm, coupling + wrist; the tool down) to the
    nearest of ``pegs`` (vertical cylinders of radius ``PEG_RADIUS`` on the table); 0 where they overlap. Per box
    and peg: the horizontal gap (the axis's distance to the box's xy rectangle − the radius) and the vertical gap
    (the box's bottom above the peg's top), combined as a Euclidean distance."""
    from bdi_ppl.envs.arm.shaft_scene import GRIPPER_BOXES

    p = np.asarray(tcp, dtype=np.float64)
    out = np.full(p.shape[:-1], np.inf)
    for lo_r, hi_r in GRIPPER_BOXES:
        lo, hi = p + lo_r, p + hi_r
        for _, xy, top in pegs:
            d = np.maximum(np.maximum(lo[..., :2] - xy, xy - hi[..., :2]), 0.0)
            g = np.maximum(np.linalg.norm(d, axis=-1) - PEG_RADIUS, 0.0)
            dz = np.maximum(lo[..., 2] - top, 0.0)
            out = np.minimum(out, np.hypot(g, dz))
    return out


def scene_clearance(scene: str, ring: np.ndarray, inner: float = RING_INNER) -> np.ndarray:
    """The clearance (m) at ring centres ``ring`` ``[..., 3]`` in ``scene`` (:data:`SCENES`); shape
    ``ring.shape[:-1]``.

    :param scene: ``"over"``: the ring's to the pegs (:func:`ring_clearance`, exactly); ``"round"``: the nearer
        of the ring's and the gripper's (:func:`gripper_peg_clearance`, the tcp at ``ring − RING_OFFSET``).
    :param ring: ring centres ``[..., 3]`` (m).
    :param inner: the ring's inner radius (m; default ``RING_INNER``).
    """
    _check_scene(scene)
    c = np.asarray(ring, dtype=np.float64)
    if c.shape[-1:] != (3,):
        raise ValueError(f"ring must be an array [..., 3] of ring centres (m); got shape {c.shape}")
    if isinstance(inner, bool) or not np.isfinite(inner) or not PEG_RADIUS < inner < RING_OUTER:
        raise ValueError(f"inner must be the ring's inner radius in ({PEG_RADIUS}, {RING_OUTER}) m; got {inner!r}")
    if scene == "over":
        return ring_clearance(c, inner=inner)
    return np.minimum(ring_clearance(c, ROUND_PEGS, inner=inner), gripper_peg_clearance(c - RING_OFFSET))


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
