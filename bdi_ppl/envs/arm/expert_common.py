"""What the UR5e tasks' risk-sensitive experts share (:mod:`~bdi_ppl.envs.arm.shaft_reach_expert`,
:mod:`~bdi_ppl.envs.arm.table_sweep_expert`, :mod:`~bdi_ppl.envs.arm.ring_threading_expert`): the validation
of their configs, the smooth slow-to-fast speed blend, norm clipping, the distance to a path segment, the lane
law that passes an obstacle on one side (:func:`lane_command`), and the signal-dependent motor noise of
:meth:`act` (std ``κ‖u‖``, section 3.4.1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np

__all__ = ["check_expert_config", "smoothstep", "clip_norm", "lane_command", "segment_distance", "with_motor_noise"]

#: the arm's control period (s), with which a P gain must stay below 1 per step
CONTROL_PERIOD = 0.05


def check_expert_config(cfg: Any, positive: Sequence[str] = ("align_tol",)) -> None:
    """Every field a finite number ≥ 0; ``fast_clearance > slow_clearance``; the ``positive`` fields > 0; the
    goal and lateral P gains below 1 per control period. Raises ``ValueError`` naming the field."""
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise ValueError(f"{f.name} must be a finite number >= 0; got {v!r}")
    if cfg.fast_clearance <= cfg.slow_clearance:
        raise ValueError(f"fast_clearance ({cfg.fast_clearance}) must exceed slow_clearance "
                         f"({cfg.slow_clearance})")
    if any(getattr(cfg, name) <= 0 for name in positive):
        raise ValueError(f"{' and '.join(positive)} must be > 0")
    if cfg.goal_gain * CONTROL_PERIOD >= 1 or cfg.lateral_gain * CONTROL_PERIOD >= 1:
        raise ValueError("goal_gain and lateral_gain times the 0.05 s control period must be < 1")


def smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def clip_norm(v: np.ndarray, max_norm: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (max_norm / n) if n > max_norm and n > 0 else v


def lane_command(p: np.ndarray, y_lane: float, z_lane: float, v: float, lane_gap: float, gain: float) -> np.ndarray:
    r"""The lane law of the experts that pass an obstacle on one side (the post scene's shaft reach, the round
    scene's ring threading): at position ``p`` (m), towards the lane's line ``(y_lane, z_lane)`` in front of the
    obstacle, moving forward (−x) only as fast as it is in its lane:

    .. math::
        u = \mathrm{clip\_norm}\big((−v\,\max(0, 1 − |y_L − p_y| / \mathrm{lane\_gap}),\;
            k (y_L − p_y),\; k (z_L − p_z)),\; v\big).
    """
    e_y = y_lane - p[1]
    return clip_norm(np.array([-v * max(0.0, 1.0 - abs(e_y) / lane_gap), gain * e_y, gain * (z_lane - p[2])]), v)


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from ``p`` to the segment ``a``–``b`` (any dimension)."""
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den == 0.0 else min(max(float((p - a) @ ab) / den, 0.0), 1.0)
    return float(np.linalg.norm(p - a - t * ab))


def with_motor_noise(u: np.ndarray, noise_scale: float, rng: np.random.Generator, max_speed: float) -> np.ndarray:
    """``clip(u + ε)``, ``ε ~ N(0, (κ‖u‖)² I)``: the expert's signal-dependent motor noise."""
    sd = noise_scale * float(np.linalg.norm(u))
    a = u + sd * rng.standard_normal(u.shape[0]) if sd > 0 else u
    return np.clip(a, -max_speed, max_speed)
