"""Swept collision geometry against hand-computed cases (bdi_ppl/envs/geometry.py)."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.envs import make_task
from bdi_ppl.envs.geometry import (
    Box,
    exit_time,
    point_box_distance,
    segment_box_entry,
    segment_circle_entry,
    sweep_contact_time,
)
from bdi_ppl.envs.layouts import Aperture, get_layout

THIN = Box(1.0, -1.0, 1.1, 1.0)  # a 0.1 cm thin vertical wall
POINT = {"half_extents": (0.0, 0.0)}


def test_tunnelling_step_is_caught() -> None:
    # a 3 cm step from x = 0 to x = 3 jumps over the wall: both end points are free ...
    assert not THIN.contains((0.0, 0.0)) and not THIN.contains((3.0, 0.0))
    # ... but the swept test finds the contact at x = 1, t = 1/3
    assert sweep_contact_time((0.0, 0.0), (3.0, 0.0), [THIN], **POINT) == pytest.approx(1 / 3)
    # a disc of radius 0.25 touches it a quarter of a centimetre earlier
    assert sweep_contact_time((0.0, 0.0), (3.0, 0.0), [THIN], radius=0.25) == pytest.approx(0.25)
    # a 1.5 cm wide rectangle: its right edge reaches x = 1 when the centre is at 0.25
    assert sweep_contact_time((0.0, 0.0), (3.0, 0.0), [THIN], half_extents=(0.75, 0.7)) == pytest.approx(0.25 / 3)


def test_touching_counts_as_contact() -> None:
    # the step ends exactly on the wall face
    assert segment_box_entry((0.0, 0.0), (1.0, 0.0), THIN) == 1.0
    # and stopping 1e-9 short of it is free
    assert segment_box_entry((0.0, 0.0), (1.0 - 1e-9, 0.0), THIN) is None
    # a rectangle agent whose edge ends flush with the face
    assert sweep_contact_time((0.0, 0.0), (0.25, 0.0), [THIN], half_extents=(0.75, 0.5)) == 1.0


def test_grazing_along_a_face() -> None:
    box = Box(1.0, 0.25, 2.0, 1.0)
    # a disc of radius 0.25 sliding along y = 0 just touches the bottom face from x = 1 on
    assert sweep_contact_time((0.0, 0.0), (2.0, 0.0), [box], radius=0.25) == pytest.approx(0.5)
    # 0.01 cm lower it passes freely
    assert sweep_contact_time((0.0, -0.01), (2.0, 0.0), [box], radius=0.25) is None


def test_moving_parallel_to_a_wall() -> None:
    # parallel to the thin wall, 0.05 cm to its left: a point never touches, a 0.1 cm disc does
    assert sweep_contact_time((0.95, -3.0), (0.0, 6.0), [THIN], **POINT) is None
    # (the rounded corner at (1, -1) is met when sqrt(0.05² + dy²) = 0.1)
    t_disc = (2.0 - np.sqrt(0.1**2 - 0.05**2)) / 6.0
    assert sweep_contact_time((0.95, -3.0), (0.0, 6.0), [THIN], radius=0.1) == pytest.approx(t_disc)
    # exactly flush (distance 0): contact where the wall begins, t = 2/6
    assert sweep_contact_time((1.0, -3.0), (0.0, 6.0), [THIN], **POINT) == pytest.approx(2.0 / 6.0)


def test_disc_corners_are_round() -> None:
    box = Box(1.0, 1.0, 2.0, 2.0)
    # the line x + y = 1.1 passes 0.636 cm from the corner (1, 1): a 0.5 cm disc misses, although
    # its centre enters the square-cornered grown box [0.5, 2.5]²
    assert segment_box_entry((0.0, 1.1), (1.1, -1.1), box.expanded(0.5, 0.5)) is not None
    assert sweep_contact_time((0.0, 1.1), (1.1, -1.1), [box], radius=0.5) is None
    # a 0.7 cm disc touches the corner
    assert sweep_contact_time((0.0, 1.1), (1.1, -1.1), [box], radius=0.7) is not None
    # head-on at the corner along the diagonal: contact when |c − (1, 1)| = 0.5
    t = segment_circle_entry((0.0, 0.0), (1.0, 1.0), (1.0, 1.0), 0.5)
    assert t == pytest.approx(1.0 - 0.5 / np.sqrt(2.0))


def test_already_overlapping_is_contact_at_zero() -> None:
    assert sweep_contact_time((1.05, 0.0), (0.0, 0.0), [THIN], **POINT) == 0.0
    assert sweep_contact_time((0.9, 0.0), (-1.0, 0.0), [THIN], radius=0.2) == 0.0


def test_earliest_of_several_walls() -> None:
    walls = [Box(3.0, -1.0, 3.1, 1.0), THIN]
    assert sweep_contact_time((0.0, 0.0), (4.0, 0.0), walls, **POINT) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="exactly one"):
        sweep_contact_time((0.0, 0.0), (1.0, 0.0), walls)


def test_exit_time() -> None:
    inner = Box(0.0, 0.0, 10.0, 10.0)
    assert exit_time((5.0, 5.0), (1.0, 1.0), inner) is None
    assert exit_time((9.0, 5.0), (2.0, 0.0), inner) == pytest.approx(0.5)
    assert exit_time((9.0, 9.5), (2.0, 2.0), inner) == pytest.approx(0.25)  # y leaves first
    assert exit_time((-1.0, 5.0), (0.0, 0.0), inner) == 0.0
    assert exit_time((9.0, 5.0), (1.0, 0.0), inner) is None  # ending on the boundary is inside


def test_distances() -> None:
    box = Box(0.0, 0.0, 1.0, 1.0)
    d = point_box_distance(np.array([[0.5, 0.5], [2.0, 0.5], [4.0, 5.0]]), box)
    assert d.tolist() == pytest.approx([0.0, 1.0, 5.0])
    lay = get_layout("wall_wide")
    # centre 1 cm above the wall top (y = 10.5), far from the gaps: 1.0 to the wall,
    # footprint clearance 1.0 − 0.7 = 0.3
    p = np.array([15.0, 11.5])
    assert lay.wall_distance(p)[0] == pytest.approx(1.0)
    assert lay.clearance(p)[0] == pytest.approx(0.3)
    ap = get_layout("aperture")
    assert ap.clearance(np.array([18.0, 12.0]))[0] == pytest.approx(0.75 - 0.25)


def test_near_aperture_predicate() -> None:
    lay = get_layout("wall_wide")
    pts = np.array([[7.5, 10.0], [7.5, 11.5], [7.5, 11.5 + 1e-6], [4.0, 10.0], [15.0, 17.0]])
    assert lay.near_aperture(pts).tolist() == [True, True, False, True, False]
    assert lay.near_aperture(pts, margin=0.0).tolist() == [True, False, False, False, False]


def test_env_step_cannot_tunnel() -> None:
    lay = get_layout("aperture").replace(walls=(THIN,), apertures=(Aperture(Box(1.0, 1.0, 1.1, 2.0), 0, 1),),
                                         routes=((0,),), start=(0.0, 0.0), goal=(5.0, 0.0),
                                         bounds=Box(-3.0, -3.0, 6.0, 3.0), max_action=5.0)
    env = make_task("aperture", **{f: getattr(lay, f) for f in
                                   ("walls", "apertures", "routes", "start", "goal", "bounds", "max_action")})
    env.reset(seed=0, options={"noise": "none", "start": (0.0, 0.0)})
    obs, reward, term, _, info = env.step(np.array([3.0, 0.0]))
    assert term and info["termination"] == "collision" and reward == -1.0
    assert obs.tolist() == pytest.approx([0.75, 0.0])  # stopped where the disc touches x = 1


def test_box_validation() -> None:
    with pytest.raises(ValueError, match="xmin <= xmax"):
        Box(1.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        Box(0.0, 0.0, np.inf, 1.0)
