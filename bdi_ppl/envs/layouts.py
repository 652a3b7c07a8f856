"""The geometry of the three 2-D clearance-limited tasks, in ONE place (all lengths in cm, time in steps).

The thesis gives widths, agent sizes, time limits and start noise but no full coordinates; the
layouts below are designed to have exactly the stated numbers and character:

* ``aperture`` (section 3.5.1, Figure 3.3): a disc of radius 0.25 moves *clockwise* from the
  top-left room, right through a 3.0 cm aperture in a vertical wall, then down through a 1.5 cm
  aperture in a horizontal wall, to a goal in the bottom room. 200 steps, start noise U(−2, 2).
* ``wall_wide`` (section 4.4.1, Figure 4.5): a 1.5 × 1.4 rectangle moves down from the top centre
  through either of two 5.0 cm apertures of one horizontal wall to the bottom centre. 400 steps,
  test noise U(−0.05, 0.05), first-order inertia.
* ``wall_complex`` (Figure 4.6): the first wall with 2.0 cm apertures plus a second wall below it
  with four 2.0 cm apertures; each first-layer aperture branches into two second-layer ones
  (4 optimal routes). 1500 steps, test noise U(−0.1, 0.1).

Agent orientation on the wall tasks: the thesis says the agent is 1.4 cm wide and 1.5 cm high *and*
that a 2.0 cm aperture leaves 0.5 cm clearance; both hold only if the 1.5 cm side lies across the
gap. The agent crosses horizontal walls, so its x extent is 1.5 cm and its y extent 1.4 cm
(``agent_size = (1.5, 1.4)``): total clearance 5.0 − 1.5 = 3.5 cm (wide) and 2.0 − 1.5 = 0.5 cm
(complex, 0.25 cm a side).

>>> lay = get_layout("wall_complex")
>>> [round(a.width, 2) for a in lay.apertures], round(lay.apertures[0].width - lay.agent_size[0], 2)
([2.0, 2.0, 2.0, 2.0, 2.0, 2.0], 0.5)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import numpy as np

from bdi_ppl.checks import check_bool, check_int, check_number
from bdi_ppl.envs.geometry import Box, points_boxes_distance, sweep_contact_time

__all__ = ["Aperture", "Layout", "LAYOUTS", "TASK_NAMES", "get_layout"]


@dataclass(frozen=True)
class Aperture:
    """A gap in a wall. ``box`` spans the gap (``width`` across) and the wall thickness; the agent
    crosses it along coordinate ``axis`` (0 = x, 1 = y) in direction ``direction`` (+1 / −1)."""

    box: Box
    axis: int
    direction: int
    name: str = ""

    def __post_init__(self) -> None:
        if self.axis not in (0, 1):
            raise ValueError(f"axis must be 0 (x) or 1 (y); got {self.axis}")
        if self.direction not in (-1, 1):
            raise ValueError(f"direction must be +1 or -1; got {self.direction}")

    @property
    def lateral_axis(self) -> int:
        return 1 - self.axis

    @property
    def width(self) -> float:
        """Gap width across the crossing direction (cm)."""
        return self.box.size[self.lateral_axis]

    @property
    def center(self) -> tuple[float, float]:
        return self.box.center


@dataclass(frozen=True)
class Layout:
    """Everything geometric about a task. ``walls`` are closed boxes; ``routes`` list the optimal
    paths as sequences of indices into ``apertures`` (in crossing order)."""

    name: str
    bounds: Box
    walls: tuple[Box, ...]
    apertures: tuple[Aperture, ...]
    routes: tuple[tuple[int, ...], ...]
    start: tuple[float, float]
    goal: tuple[float, float]
    goal_radius: float
    agent_shape: str  # "disc" or "rect"
    agent_size: tuple[float, float]  # disc: (2r, 2r); rect: (x extent, y extent)
    max_steps: int
    train_noise: float  # half-width of the uniform start perturbation per coordinate (cm)
    test_noise: float
    inertia_alpha: float  # v ← v + α(u − v); 1.0 = no inertia
    max_action: float  # |u_i| ≤ max_action (cm/step)
    notes: str = field(default="", compare=False)
    # the robot's execution error: the executed command is u + ε, ε ~ N(0, (σ0 + κ‖u‖)² I) (cm/step)
    execution_noise_std: float = 0.0  # σ0, speed-independent part
    execution_noise_scale: float = 0.0  # κ, signal-dependent part (per unit commanded speed)
    # observation: the position (x, y), or with observe_velocity the position and the velocity (x, y, v_x, v_y)
    observe_velocity: bool = False

    def __post_init__(self) -> None:
        if self.agent_shape not in ("disc", "rect"):
            raise ValueError(f"agent_shape must be 'disc' or 'rect'; got {self.agent_shape!r}")
        if self.agent_shape == "disc" and self.agent_size[0] != self.agent_size[1]:
            raise ValueError(f"a disc agent needs agent_size (2r, 2r); got {self.agent_size}")
        check_number("inertia_alpha", self.inertia_alpha, low=0.0, high=1.0, low_open=True)
        check_int("max_steps", self.max_steps)
        for name in ("goal_radius", "max_action"):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        for name in ("train_noise", "test_noise", "execution_noise_std", "execution_noise_scale"):
            check_number(name, getattr(self, name), low=0.0)
        check_bool("observe_velocity", self.observe_velocity)
        for name in ("start", "goal"):
            point = getattr(self, name)
            if not isinstance(point, (tuple, list)) or len(point) != 2:
                raise ValueError(f"{name} must be a point (x, y) in cm; got {point!r}")
            for v in point:
                check_number(f"{name}'s coordinates", v)
        for r in self.routes:
            if not r or any(not 0 <= i < len(self.apertures) for i in r):
                raise ValueError(f"route {r} must index apertures 0..{len(self.apertures) - 1}")

    # ------------------------------------------------------------------ footprint
    @property
    def half_extents(self) -> tuple[float, float]:
        return (0.5 * self.agent_size[0], 0.5 * self.agent_size[1])

    @property
    def radius(self) -> float | None:
        return 0.5 * self.agent_size[0] if self.agent_shape == "disc" else None

    @property
    def center_bounds(self) -> Box:
        """Where the agent's centre may be without leaving the task space."""
        hx, hy = self.half_extents
        return self.bounds.expanded(-hx, -hy)

    def replace(self, **overrides: object) -> Layout:
        """A copy with some fields changed (unknown names raise ValueError)."""
        known = {f.name for f in fields(self)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"unknown layout field(s) {bad}; known: {sorted(known)}")
        return replace(self, **overrides)

    # ------------------------------------------------------------------ geometry utilities
    def sweep(self, p: Sequence[float], d: Sequence[float]) -> float | None:
        """First wall-contact time ``t ∈ [0, 1]`` of a step moving the centre ``p → p + d``."""
        if self.agent_shape == "disc":
            return sweep_contact_time(p, d, self.walls, radius=self.radius)
        return sweep_contact_time(p, d, self.walls, half_extents=self.half_extents)

    @cached_property
    def _wall_array(self) -> np.ndarray:
        return np.array([w.as_tuple() for w in self.walls], dtype=np.float64).reshape(-1, 4)

    @cached_property
    def _aperture_array(self) -> np.ndarray:
        return np.array([a.box.as_tuple() for a in self.apertures], dtype=np.float64).reshape(-1, 4)

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance ``[N]`` (cm) from points ``[N, 2]`` (or one ``[2]``) to the nearest wall box."""
        return points_boxes_distance(points, self._wall_array).min(axis=1)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Gap ``[N]`` (cm) between the agent's footprint centred at ``points`` and the nearest wall
        (0 in contact). The task boundary is not a wall (leaving it is ``out_of_bounds``)."""
        if self.agent_shape == "disc":
            return np.maximum(self.wall_distance(points) - self.radius, 0.0)
        hx, hy = self.half_extents
        grown = self._wall_array + np.array([-hx, -hy, hx, hy])
        return points_boxes_distance(points, grown).min(axis=1)

    def in_contact(self, point: Sequence[float]) -> bool:
        """True if the footprint at ``point`` touches or overlaps a wall (closed sets)."""
        return self.sweep(point, (0.0, 0.0)) is not None

    def aperture_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance ``[N]`` (cm) from the agent centre to the nearest aperture box (0 inside one)."""
        return points_boxes_distance(points, self._aperture_array).min(axis=1)

    def near_aperture(self, points: np.ndarray, margin: float = 1.0) -> np.ndarray:
        """Bool ``[N]``: the agent centre is within ``margin`` cm of an aperture box.

        >>> lay = get_layout("wall_wide")
        >>> lay.near_aperture([[7.5, 10.0], [7.5, 11.4], [15.0, 17.0]]).tolist()
        [True, True, False]
        """
        return self.aperture_distance(points) <= margin


# ---------------------------------------------------------------------- builders
def _wall_line(axis: int, lo: float, hi: float, span: tuple[float, float],
               gaps: Sequence[tuple[float, float]]) -> tuple[Box, ...]:
    """Wall pieces of a straight wall of thickness ``[lo, hi]`` along ``axis``-normal, spanning
    ``span`` with ``gaps``. ``axis`` is the crossing axis (0: vertical wall, 1: horizontal)."""
    pieces, cur = [], span[0]
    for g0, g1 in sorted(gaps):
        if g0 > cur:
            pieces.append((cur, g0))
        cur = g1
    if cur < span[1]:
        pieces.append((cur, span[1]))
    if axis == 1:
        return tuple(Box(a, lo, b, hi) for a, b in pieces)
    return tuple(Box(lo, a, hi, b) for a, b in pieces)


def _gap_apertures(axis: int, direction: int, lo: float, hi: float,
                   gaps: Sequence[tuple[float, float]], prefix: str) -> tuple[Aperture, ...]:
    out = []
    for k, (g0, g1) in enumerate(gaps):
        box = Box(g0, lo, g1, hi) if axis == 1 else Box(lo, g0, hi, g1)
        out.append(Aperture(box, axis, direction, f"{prefix}{k}"))
    return tuple(out)


# ---------------------------------------------------------------------- the three tasks
# Aperture-passing (3.5.1): 24 × 24 cm. Vertical wall x ∈ [11.5, 12.5] above y = 12.5 with a
# 3.0 cm gap y ∈ [18, 21]; horizontal wall y ∈ [11.5, 12.5] across the whole width with a 1.5 cm
# gap x ∈ [17.25, 18.75]. Start (5, 19.5) ± 2 in the top-left room; goal (18, 5) in the bottom room.
_AP_GAP1 = (18.0, 21.0)
_AP_GAP2 = (17.25, 18.75)
APERTURE = Layout(
    name="aperture",
    bounds=Box(0.0, 0.0, 24.0, 24.0),
    walls=_wall_line(0, 11.5, 12.5, (12.5, 24.0), [_AP_GAP1]) + _wall_line(1, 11.5, 12.5, (0.0, 24.0), [_AP_GAP2]),
    apertures=_gap_apertures(0, +1, 11.5, 12.5, [_AP_GAP1], "vertical-3.0cm-")
    + _gap_apertures(1, -1, 11.5, 12.5, [_AP_GAP2], "horizontal-1.5cm-"),
    routes=((0, 1),),
    start=(5.0, 19.5),
    goal=(18.0, 5.0),
    goal_radius=1.0,
    agent_shape="disc",
    agent_size=(0.5, 0.5),
    max_steps=200,
    train_noise=2.0,
    test_noise=2.0,
    inertia_alpha=1.0,
    max_action=1.0,
    notes="section 3.5.1 / Figure 3.3: clockwise through a 3.0 cm then a 1.5 cm aperture",
)

# Wall-avoidance, wide (4.4.1, Figure 4.5): 30 × 20 cm; one horizontal wall y ∈ [9.5, 10.5] with
# two 5.0 cm gaps centred at x = 7.5 and x = 22.5. Start (15, 17), goal (15, 3).
_WIDE_GAPS = ((5.0, 10.0), (20.0, 25.0))
WALL_WIDE = Layout(
    name="wall_wide",
    bounds=Box(0.0, 0.0, 30.0, 20.0),
    walls=_wall_line(1, 9.5, 10.5, (0.0, 30.0), _WIDE_GAPS),
    apertures=_gap_apertures(1, -1, 9.5, 10.5, _WIDE_GAPS, "wide-"),
    routes=((0,), (1,)),
    start=(15.0, 17.0),
    goal=(15.0, 3.0),
    goal_radius=1.0,
    agent_shape="rect",
    agent_size=(1.5, 1.4),
    max_steps=400,
    train_noise=0.05,
    test_noise=0.05,
    inertia_alpha=0.5,
    max_action=1.0,
    notes="section 4.4.1 / Figure 4.5: two 5.0 cm apertures, 3.5 cm clearance",
)

# Wall-avoidance, complex (Figure 4.6): 30 × 26 cm; first wall y ∈ [17.5, 18.5] with 2.0 cm gaps
# centred at x = 7.5, 22.5; second wall y ∈ [8.5, 9.5] with four 2.0 cm gaps centred at
# x = 3.5, 11.5, 18.5, 26.5 (each first-layer gap branches to the two second-layer gaps on its
# side, 4 cm to either side). Start (15, 23), goal (15, 3).
_CX_GAPS1 = ((6.5, 8.5), (21.5, 23.5))
_CX_GAPS2 = ((2.5, 4.5), (10.5, 12.5), (17.5, 19.5), (25.5, 27.5))
WALL_COMPLEX = Layout(
    name="wall_complex",
    bounds=Box(0.0, 0.0, 30.0, 26.0),
    walls=_wall_line(1, 17.5, 18.5, (0.0, 30.0), _CX_GAPS1) + _wall_line(1, 8.5, 9.5, (0.0, 30.0), _CX_GAPS2),
    apertures=_gap_apertures(1, -1, 17.5, 18.5, _CX_GAPS1, "upper-")
    + _gap_apertures(1, -1, 8.5, 9.5, _CX_GAPS2, "lower-"),
    routes=((0, 2), (0, 3), (1, 4), (1, 5)),
    start=(15.0, 23.0),
    goal=(15.0, 3.0),
    goal_radius=1.0,
    agent_shape="rect",
    agent_size=(1.5, 1.4),
    max_steps=1500,
    train_noise=0.1,
    test_noise=0.1,
    inertia_alpha=0.5,
    max_action=1.0,
    notes="Figure 4.6: 2.0 cm apertures in two layers (2 + 4), 0.5 cm clearance, 4 routes",
)

# Aperture-passing with inertia (issue 12, docs/tasks/ "Calibrating the aperture task on BC"): the
# geometry of section 3.5.1 with the wall tasks' inertia α = 0.5, and the state the learners observe is
# the agent's whole state, position and velocity; its expert has motor noise κ = 0.07 (EXPERT_CONFIGS).
# Chosen by BC's robot-autonomous success alone (thesis 21 %), with the expert still ≥ 99 % successful.
APERTURE_V1 = replace(
    APERTURE, name="aperture_v1", inertia_alpha=0.5, observe_velocity=True,
    notes="section 3.5.1 geometry, inertia α = 0.5, state (x, y, v_x, v_y); calibrated on BC (issue 12)")

LAYOUTS: dict[str, Layout] = {lay.name: lay for lay in (APERTURE, WALL_WIDE, WALL_COMPLEX, APERTURE_V1)}
TASK_NAMES: tuple[str, ...] = tuple(LAYOUTS)


def get_layout(name: str | Layout, **overrides: object) -> Layout:
    """The layout called ``name`` (``"aperture"``, ``"wall_wide"``, ``"wall_complex"``), with
    optional field overrides, e.g. ``get_layout("wall_wide", inertia_alpha=0.3)``."""
    if isinstance(name, Layout):
        lay = name
    elif isinstance(name, str):
        if name not in LAYOUTS:
            raise ValueError(f"name must be one of {list(LAYOUTS)}; got {name!r}")
        lay = LAYOUTS[name]
    else:
        raise TypeError(f"name must be a task name or a Layout; got {type(name).__name__}")
    return lay.replace(**overrides) if overrides else lay
