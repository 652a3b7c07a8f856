"""Exact 2-D geometry for the clearance-limited tasks: boxes, swept collision tests, distances (cm).

Collision detection is *continuous*: a step moves the agent's centre along the segment
``p + t·d, t ∈ [0, 1]`` and the first contact time is computed exactly against the Minkowski sum of
each wall with the agent's footprint (a box grown by the half extents for a rectangle agent; a
rounded box — two grown boxes plus four corner discs — for a disc agent). Contact sets are closed:
touching (distance exactly 0) is a contact. A fast agent therefore cannot tunnel through a thin wall.

>>> wall = Box(1.0, -1.0, 1.1, 1.0)            # a 0.1 cm thin wall
>>> sweep_contact_time((0.0, 0.0), (3.0, 0.0), [wall], half_extents=(0.0, 0.0))
0.3333333333333333
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Box",
    "segment_box_entry",
    "segment_circle_entry",
    "sweep_contact_time",
    "exit_time",
    "point_box_distance",
    "points_boxes_distance",
    "box_box_distance",
]


@dataclass(frozen=True)
class Box:
    """A closed axis-aligned rectangle ``[xmin, xmax] × [ymin, ymax]`` in cm."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    def __post_init__(self) -> None:
        vals = (self.xmin, self.ymin, self.xmax, self.ymax)
        if not all(math.isfinite(float(v)) for v in vals):
            raise ValueError(f"Box corners must be finite; got {vals}")
        if not (self.xmin <= self.xmax and self.ymin <= self.ymax):
            raise ValueError(f"Box needs xmin <= xmax and ymin <= ymax; got {vals}")

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax))

    @property
    def size(self) -> tuple[float, float]:
        return (self.xmax - self.xmin, self.ymax - self.ymin)

    def expanded(self, hx: float, hy: float) -> Box:
        """This box grown by ``hx`` on the left/right and ``hy`` on the bottom/top (may shrink if < 0)."""
        return Box(self.xmin - hx, self.ymin - hy, self.xmax + hx, self.ymax + hy)

    def contains(self, point: Sequence[float]) -> bool:
        """Closed containment of one point ``(x, y)``."""
        return self.xmin <= point[0] <= self.xmax and self.ymin <= point[1] <= self.ymax

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.xmin, self.ymin, self.xmax, self.ymax)


def segment_box_entry(p: Sequence[float], d: Sequence[float], box: Box | Sequence[float]) -> float | None:
    """First ``t ∈ [0, 1]`` at which ``p + t·d`` lies in the closed ``box`` (slab test), else None.

    ``box`` is a :class:`Box` or a tuple ``(xmin, ymin, xmax, ymax)``.

    >>> segment_box_entry((0.0, 0.0), (2.0, 0.0), Box(1.0, 0.0, 3.0, 1.0))   # grazes the bottom edge
    0.5
    """
    xmin, ymin, xmax, ymax = box.as_tuple() if isinstance(box, Box) else box
    t_enter, t_exit = 0.0, 1.0
    for pi, di, lo, hi in ((p[0], d[0], xmin, xmax), (p[1], d[1], ymin, ymax)):
        if di == 0.0:
            if pi < lo or pi > hi:
                return None
            continue
        t1, t2 = (lo - pi) / di, (hi - pi) / di
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_enter:
            t_enter = t1
        if t2 < t_exit:
            t_exit = t2
        if t_enter > t_exit:
            return None
    return t_enter


def segment_circle_entry(p: Sequence[float], d: Sequence[float], c: Sequence[float], r: float) -> float | None:
    """First ``t ∈ [0, 1]`` with ``|p + t·d − c| ≤ r`` (closed disc), else None."""
    fx, fy = p[0] - c[0], p[1] - c[1]
    cc = fx * fx + fy * fy - r * r
    if cc <= 0.0:
        return 0.0
    a = d[0] * d[0] + d[1] * d[1]
    if a == 0.0:
        return None
    b = fx * d[0] + fy * d[1]
    if b >= 0.0:  # moving away from the centre
        return None
    disc = b * b - a * cc
    if disc < 0.0:
        return None
    t = (-b - math.sqrt(disc)) / a
    return t if t <= 1.0 else None


def sweep_contact_time(
    p: Sequence[float],
    d: Sequence[float],
    walls: Sequence[Box],
    *,
    half_extents: Sequence[float] | None = None,
    radius: float | None = None,
) -> float | None:
    """Earliest contact time ``t ∈ [0, 1]`` of an agent whose centre moves ``p → p + d`` (cm).

    Give exactly one footprint: ``half_extents=(hx, hy)`` for an axis-aligned rectangle agent or
    ``radius=r`` for a disc agent. Returns None if the swept footprint touches no wall.
    """
    if (half_extents is None) == (radius is None):
        raise ValueError("give exactly one of half_extents (rectangle agent) or radius (disc agent)")
    hx, hy = (radius, radius) if radius is not None else (half_extents[0], half_extents[1])
    q0, q1 = p[0] + d[0], p[1] + d[1]
    # broad phase: the swept footprint lies inside this box, so walls outside it cannot be touched
    bx0, bx1 = min(p[0], q0) - hx, max(p[0], q0) + hx
    by0, by1 = min(p[1], q1) - hy, max(p[1], q1) + hy
    best: float | None = None
    for w in walls:
        if w.xmin > bx1 or w.xmax < bx0 or w.ymin > by1 or w.ymax < by0:
            continue
        if radius is None:
            t = segment_box_entry(p, d, (w.xmin - half_extents[0], w.ymin - half_extents[1],
                                         w.xmax + half_extents[0], w.ymax + half_extents[1]))
        else:
            t = _rounded_box_entry(p, d, w, float(radius))
        if t is not None and (best is None or t < best):
            best = t
            if best == 0.0:
                break
    return best


def _rounded_box_entry(p: Sequence[float], d: Sequence[float], w: Box, r: float) -> float | None:
    cands = [
        segment_box_entry(p, d, (w.xmin - r, w.ymin, w.xmax + r, w.ymax)),
        segment_box_entry(p, d, (w.xmin, w.ymin - r, w.xmax, w.ymax + r)),
    ]
    if r > 0.0:
        for cx in (w.xmin, w.xmax):
            for cy in (w.ymin, w.ymax):
                cands.append(segment_circle_entry(p, d, (cx, cy), r))
    ts = [t for t in cands if t is not None]
    return min(ts) if ts else None


def exit_time(p: Sequence[float], d: Sequence[float], inner: Box) -> float | None:
    """First ``t ∈ [0, 1]`` at which ``p + t·d`` leaves the closed convex box ``inner``, else None.

    ``inner`` is the region the agent's *centre* may occupy (the task bounds shrunk by the half
    extents). Because the box is convex, the segment stays inside iff its end point does. The
    returned time puts the centre on the boundary of ``inner``.
    """
    if not inner.contains(p):
        return 0.0
    q = (p[0] + d[0], p[1] + d[1])
    if inner.contains(q):
        return None
    t = 1.0
    for pi, qi, di, lo, hi in ((p[0], q[0], d[0], inner.xmin, inner.xmax), (p[1], q[1], d[1], inner.ymin, inner.ymax)):
        if qi > hi:
            t = min(t, (hi - pi) / di)
        elif qi < lo:
            t = min(t, (lo - pi) / di)
    return t


def point_box_distance(points: np.ndarray, box: Box) -> np.ndarray:
    """Euclidean distance ``[N]`` from ``points [N, 2]`` (cm) to the closed ``box`` (0 inside)."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    dx = np.maximum(np.maximum(box.xmin - pts[:, 0], pts[:, 0] - box.xmax), 0.0)
    dy = np.maximum(np.maximum(box.ymin - pts[:, 1], pts[:, 1] - box.ymax), 0.0)
    return np.hypot(dx, dy)


def points_boxes_distance(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distances ``[N, M]`` (cm) from ``points [N, 2]`` to boxes ``[M, 4]`` rows ``(xmin, ymin, xmax, ymax)``."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    b = np.asarray(boxes, dtype=np.float64)
    x, y = pts[:, :1], pts[:, 1:2]
    dx = np.maximum(np.maximum(b[None, :, 0] - x, x - b[None, :, 2]), 0.0)
    dy = np.maximum(np.maximum(b[None, :, 1] - y, y - b[None, :, 3]), 0.0)
    return np.hypot(dx, dy)


def box_box_distance(centers: np.ndarray, half_extents: Sequence[float], box: Box) -> np.ndarray:
    """Gap ``[N]`` (cm) between axis-aligned agent boxes centred at ``centers [N, 2]`` and ``box``.

    Equals the distance from the centre to ``box`` grown by the half extents (0 when overlapping).
    """
    return point_box_distance(centers, box.expanded(half_extents[0], half_extents[1]))
