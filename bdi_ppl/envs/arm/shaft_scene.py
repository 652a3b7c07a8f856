"""The shaft-reach scenes' geometry (thesis sections 3.6 and 4.5.2), shared by the env, its experts and
the registry's ``near`` hook. All lengths in metres, in the robot base frame (z up, the table top z = 0).

Three scenes (:data:`SCENES`), all with the same two shafts:

* ``"pockets"`` (the tasks ``ur5e_shaft_reach`` and ``ur5e_shaft_reach_ch3``): black blocks surround the
  shafts so that each sits in a pocket the gripper must descend into (the thesis: "two shafts and robot arm
  are placed at fixed positions between the obstacles (black blocks)");
* ``"post"`` (``ur5e_shaft_reach_ch3_v1``): the shafts stand free; one post (:func:`post_box`) stands on the
  target shaft's row (its line along x, y = ``SHAFT_Y[target]``) between the start and the shaft, so the two
  ways round it meet where the start is in line with it (a demonstration whose command jumps with the state);
* ``"gap"`` (``ur5e_shaft_reach_ch3_v2``): the shafts stand free; two posts (:func:`gap_posts`) stand where the
  post scene has one, either side of the target's row, and leave a gap whose faces are ``GAP_CLEARANCE`` = 17.5 mm
  from the fingers' box of a tcp on the row — the thesis's "a shaft between obstacles" (1.1), whose clearance
  "narrows" (Figure 1.2). The clearance was set on the experts and the baselines only (README, "Shaft reach v2").

The thesis gives no dimensions; ours (pockets):

* shafts: cylinders of radius ``SHAFT_RADIUS`` = 8 mm, 10 cm tall, at ``(SHAFT_X, SHAFT_Y[j])`` =
  (−0.55, −0.27) and (−0.55, 0.01), i.e. ``CENTRE_Y`` ∓ 14 cm;
* a back wall and a front wall (x < −0.585 and x > −0.515, 5 cm thick, 50 cm long in y, 12 cm tall) leave
  a 7 cm slot along y; a centre block (12 cm along y — wider than the open fingers' 10.9 cm span, so they
  cannot straddle it — 12 cm tall) fills the slot between the shafts: the "obstacle between the two
  shafts" a mean-centred policy runs into (Figure 4.8 b);
* the gripper's fingers open along world y at the home orientation (the tool pointing down), so in the
  slot the palm (4 cm along x) has **15 mm** clearance to each wall, the outer fingers 25 mm to the
  centre block, and the coupling above the palm 15 mm above the wall tops at the grasp point;
* the **grasp point** ``G_j``: the tcp (the finger-pad centre) 15 mm below the shaft's top, on its axis
  (the fingers straddle the shaft; the palm is then 10 mm above it); the **approach point** ``A_j`` is
  ``APPROACH_Z`` = 17 cm above the table on the same axis (the finger tips 2.5 cm above the wall tops).

:func:`gripper_clearance` is the distance between the gripper and the nearest block or the table, with
the gripper as two tcp-centred boxes (fingers + palm; coupling + wrist) at the held orientation — what the
expert slows down by. The env's collisions are MuJoCo's contacts of the real geoms, not these boxes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["APPROACH_Z", "BLOCKS", "CENTRE_Y", "GAP_CLEARANCE", "GRASP_POINTS", "GRIPPER_BOXES", "POST_HALF",
           "POST_HEIGHT", "POST_SETBACK", "SCENES", "SHAFT_HEIGHT", "SHAFT_RADIUS", "SHAFT_X", "SHAFT_Y", "START_AHEAD",
           "START_TCP", "WALL_TOP", "approach_point", "gap_posts", "gripper_clearance", "post_box", "post_start",
           "scene_clearance", "scene_obstacles"]

#: the scenes of the shaft-reach variants
SCENES = ("pockets", "post", "gap")

SHAFT_X = -0.55
CENTRE_Y = -0.13
SHAFT_Y = (CENTRE_Y - 0.14, CENTRE_Y + 0.14)
SHAFT_RADIUS = 0.008
SHAFT_HEIGHT = 0.10
WALL_TOP = 0.12
SLOT_HALF = 0.035  # half the slot's width along x
GRASP_DEPTH = 0.015  # tcp below the shaft's top at the grasp point
APPROACH_Z = 0.17
#: grasp points G_0, G_1 [2, 3]
GRASP_POINTS = np.array([[SHAFT_X, y, SHAFT_HEIGHT - GRASP_DEPTH] for y in SHAFT_Y])
#: the nominal start of the tcp: 10 cm in front of (+x) the slot's centre, 21 cm above the wall tops
START_TCP = np.array([-0.45, CENTRE_Y, 0.33])
#: the black blocks as (name, lower corner, upper corner) [m]
BLOCKS: tuple[tuple[str, np.ndarray, np.ndarray], ...] = (
    ("back", np.array([SHAFT_X - SLOT_HALF - 0.05, CENTRE_Y - 0.25, 0.0]),
     np.array([SHAFT_X - SLOT_HALF, CENTRE_Y + 0.25, WALL_TOP])),
    ("front", np.array([SHAFT_X + SLOT_HALF, CENTRE_Y - 0.25, 0.0]),
     np.array([SHAFT_X + SLOT_HALF + 0.05, CENTRE_Y + 0.25, WALL_TOP])),
    ("centre", np.array([SHAFT_X - SLOT_HALF, CENTRE_Y - 0.06, 0.0]),
     np.array([SHAFT_X + SLOT_HALF, CENTRE_Y + 0.06, WALL_TOP])),
)
#: the gripper as boxes relative to the tcp (tool down, fingers open along y): (lower, upper) [m]
GRIPPER_BOXES = (
    (np.array([-0.02, -0.055, -0.025]), np.array([0.02, 0.055, 0.05])),  # fingers + palm
    (np.array([-0.045, -0.045, 0.05]), np.array([0.045, 0.045, 0.30])),  # coupling + wrist
)
_TABLE = (np.array([-2.0, -2.0, -1.0]), np.array([2.0, 2.0, 0.0]))
POST_HALF = 0.012  # half the post's side (m): 2.4 cm square
POST_HEIGHT = 0.225  # m
POST_SETBACK = 0.10  # the post's axis in front of (+x) the target shaft's axis (m)
START_AHEAD = 0.12  # the post scene's nominal start tcp in front of (+x) the post's axis (m)
GAP_CLEARANCE = 0.0175  # the gap scene: the fingers' box to each post's face, centred in the gap (m)


def approach_point(j: int) -> np.ndarray:
    """``A_j``: above shaft ``j`` at ``APPROACH_Z`` (m)."""
    return np.array([SHAFT_X, SHAFT_Y[j], APPROACH_Z])


def _check_target(target: int) -> int:
    if isinstance(target, bool) or target not in (0, 1):
        raise ValueError(f"target must be 0 or 1; got {target!r}")
    return int(target)


def post_box(target: int) -> tuple[np.ndarray, np.ndarray]:
    """The post of the post scene with target shaft ``target`` (0 or 1): its (lower, upper) corners (m), on the
    table, ``POST_SETBACK`` in front of the shaft's axis."""
    t = _check_target(target)
    c = np.array([SHAFT_X + POST_SETBACK, SHAFT_Y[t]])
    return np.r_[c - POST_HALF, 0.0], np.r_[c + POST_HALF, POST_HEIGHT]


def gap_posts(target: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The two posts of the gap scene with target shaft ``target``: (lower, upper) corners (m) of the post at −y and
    of the post at +y, ``POST_SETBACK`` in front of the shaft's axis, their inner faces ``GAP_CLEARANCE`` from the
    fingers' box of a tcp on the target's row."""
    t = _check_target(target)
    off = float(GRIPPER_BOXES[0][1][1]) + GAP_CLEARANCE + POST_HALF
    out = []
    for sign in (-1.0, 1.0):
        c = np.array([SHAFT_X + POST_SETBACK, SHAFT_Y[t] + sign * off])
        out.append((np.r_[c - POST_HALF, 0.0], np.r_[c + POST_HALF, POST_HEIGHT]))
    return out[0], out[1]


def post_start(target: int) -> np.ndarray:
    """The post scene's nominal start tcp (m): ``START_AHEAD`` in front of the post's axis, in line with it, at
    the height of ``START_TCP`` (the gripper 8 cm above the post's top)."""
    t = _check_target(target)
    return np.array([SHAFT_X + POST_SETBACK + START_AHEAD, SHAFT_Y[t], START_TCP[2]])


def scene_obstacles(scene: str, target: int = 0) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
    """The obstacle boxes of ``scene`` as (name, lower corner, upper corner) (m): ``"pockets"``: :data:`BLOCKS`
    (``target`` ignored); ``"post"``: the target's post (:func:`post_box`), named ``"post"``; ``"gap"``: the target's
    two posts (:func:`gap_posts`), named ``"post_lo"`` (−y) and ``"post_hi"`` (+y)."""
    if scene not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}; got {scene!r}")
    if scene == "pockets":
        return BLOCKS
    if scene == "gap":
        lo, hi = gap_posts(target)
        return (("post_lo", *lo), ("post_hi", *hi))
    return (("post", *post_box(target)),)


def _box_distance(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    gap = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.linalg.norm(gap, axis=-1)


def _clearance(tcp: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Distance (m) from the gripper boxes at ``tcp`` ``[..., 3]`` to the nearest of ``boxes`` ((lower, upper)
    corners, m; 0 where they overlap); shape ``tcp.shape[:-1]``."""
    p = np.asarray(tcp, dtype=np.float64)
    out = np.full(p.shape[:-1], np.inf)
    for lo_r, hi_r in GRIPPER_BOXES:
        for lo_b, hi_b in boxes:
            out = np.minimum(out, _box_distance(p + lo_r, p + hi_r, lo_b, hi_b))
    return out


def _scene_boxes(scene: str, target: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lower, upper) corners of what the gripper must clear in ``scene``: :func:`scene_obstacles` and the table."""
    return [(lo, hi) for _, lo, hi in scene_obstacles(scene, target)] + [_TABLE]


def gripper_clearance(tcp: np.ndarray) -> np.ndarray:
    """Distance (m) from the gripper boxes at ``tcp`` ``[..., 3]`` to the nearest block or the table top
    (0 where they overlap); shape ``tcp.shape[:-1]``: the pocket scene's :func:`scene_clearance`."""
    return _clearance(tcp, _scene_boxes("pockets"))


def scene_clearance(scene: str, tcp: np.ndarray, target: int | np.ndarray = 0) -> np.ndarray:
    """The gripper's clearance (m) at ``tcp`` ``[..., 3]`` in ``scene`` (:data:`SCENES`): to the nearest
    obstacle of :func:`scene_obstacles` or the table top (0 where they overlap); shape ``tcp.shape[:-1]``.

    :param scene: ``"pockets"`` (the blocks; ``target`` ignored), ``"post"`` (the target's post) or ``"gap"`` (the
        target's two posts).
    :param tcp: tcp positions ``[..., 3]`` (m).
    :param target: the target shaft (0 or 1), or one per position (an int array broadcastable to
        ``tcp.shape[:-1]``), for the post and gap scenes.
    """
    if scene not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}; got {scene!r}")
    p = np.asarray(tcp, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError(f"tcp must be an array [..., 3] (m); got shape {p.shape}")
    if scene == "pockets":
        return gripper_clearance(p)
    t = np.asarray(target)
    if t.dtype == bool or not np.issubdtype(t.dtype, np.integer) or not np.all(np.isin(t, (0, 1))):
        raise ValueError(f"target must be 0 or 1 (or an int array of them); got {target!r}")
    if t.ndim == 0:
        return _clearance(p, _scene_boxes(scene, int(t)))
    t = np.broadcast_to(t, p.shape[:-1])
    return np.where(t == 0, _clearance(p, _scene_boxes(scene, 0)), _clearance(p, _scene_boxes(scene, 1)))
