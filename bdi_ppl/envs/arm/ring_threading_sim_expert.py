"""A risk-sensitive scripted expert for ``ur5e_ring_threading_sim`` (thesis 3.5.2's algorithmic expert: grasp a ring
lying on the table, then thread it onto the peg): a subclass of the 3.6 expert of
:mod:`~bdi_ppl.envs.arm.ring_threading_expert` (its gains, its ``Expert`` protocol and nominal path), with its own
grasp phase, speed law, column rule and HG-DAgger oracle (:class:`RingThreadingSimExpert`).

>>> import numpy as np
>>> from bdi_ppl.envs.arm.ring_threading import RingThreadingSimEnv
>>> env = RingThreadingSimEnv(); obs, _ = env.reset(seed=0)
>>> ex = RingThreadingSimExpert(env, np.random.default_rng(0)); ex.reset(obs)
>>> a = ex.act(obs); a.shape, float(a[5]), ex.would_intervene(obs)
((6,), -1.0, False)
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from bdi_ppl.envs.arm.expert_common import clip_norm, segment_distance, smoothstep
from bdi_ppl.envs.arm.model import FINGER_STROKE
from bdi_ppl.envs.arm.ring_scene import (
    SIM_GOAL_RING,
    SIM_GRASP_OFFSET,
    SIM_PEG_TOP,
    SIM_PEG_XY,
    SIM_PEGS,
    SIM_RING_START,
    SIM_SAFE_Z,
    SIM_START_TCP,
    ring_clearance,
)
from bdi_ppl.envs.arm.ring_threading_expert import RingThreadingExpert, RingThreadingExpertConfig

__all__ = ["RingThreadingSimExpert", "RingThreadingSimExpertConfig", "make_ring_threading_sim_expert"]


@dataclass(frozen=True)
class RingThreadingSimExpertConfig(RingThreadingExpertConfig):
    """:class:`RingThreadingSimExpert`'s gains and speeds: those of the 3.6 expert, faster where the 200 steps need
    it (two precision phases: grasping and threading), plus the grasp's."""

    fast_speed: float = 0.18
    slow_speed: float = 0.03
    grasp_slow: float = 0.01  # tcp–grasp-point distance (m) below which the speed is slow_speed
    grasp_fast: float = 0.05  # … above which it is fast_speed
    grasp_tol: float = 0.002  # tcp–grasp-point distance (m) at which the fingers close
    grasp_align_tol: float = 0.005  # the grasp column's e_tol (m): the open fingers straddle the tab with ±3.7 cm
    pregrasp_height: float = 0.04  # the pre-grasp point above the grasp point (m)
    closing_tol: float = 0.0025  # would_intervene: fingers closing farther than this (m) from the grasp point
    stall_steps: int = 5  # would_intervene: a stall is a tcp displacement below stall_distance over this many steps …
    stall_distance: float = 0.001  # … (m), before the grasp with the fingers open


class RingThreadingSimExpert(RingThreadingExpert):
    """A risk-sensitive scripted expert for ``ur5e_ring_threading_sim`` (3.5.2's algorithmic expert: "two
    high-precision phases as a robot reaches to grasp a ring and inserts it into a peg").

    Stateless given the state (``[16]``, :class:`~bdi_ppl.envs.arm.ring_threading.RingThreadingSimEnv`):
    **before the grasp** (:func:`~bdi_ppl.envs.arm.ring_threading.sim_is_held` false) the gripper is commanded open
    (−1) and the tcp goes to the pre-grasp point ``pregrasp_height`` above the ring's grasp point (rising first
    when it is low and off the column), then down the column onto the grasp point as fast as it is aligned
    (the 3.6 expert's column rule with ``grasp_align_tol``); within ``grasp_tol`` of it the tcp stops and the gripper is
    commanded closed (+1) until the fingers have closed on the tab; **holding the ring** (+1) it runs the 3.6
    expert's path for the ring (up to ``SIM_SAFE_Z``, over the peg, down the peg with ``align_tol``). The speed
    is slow within ``grasp_slow`` of the grasp point (before it) or ``slow_clearance`` of the peg (holding), fast beyond
    ``grasp_fast`` / ``fast_clearance`` (defaults 0.03 / 0.18 m/s = 0.17). Motor noise ``N(0, (κ‖u‖)² I₃)`` on
    the translation only; the rotation commands are 0 (the ring lies flat with its tab towards +x, no rotation is
    needed) and the gripper command is exact.

    **HG-DAgger oracle** (``would_intervene``; 3.5: its "timing of the intervention is also specified to prevent
    failure during interactions"). Take over, before the grasp, iff the tcp is more than ``max_deviation`` from the
    nominal path ``tcp_0 → P → G`` (``tcp_0`` the tcp at ``reset``, ``P`` the pre-grasp point, ``G`` the grasp
    point of the ring where it lies now), or the fingers are closing (more than 1 mm shut) farther than
    ``closing_tol`` from ``G`` (they would close on nothing), or the tcp is within 2 cm of ``G`` but more than
    ``4·grasp_tol`` off its column (the fingers would hit the tab), or the fingers are open and the tcp has moved
    less than ``stall_distance`` over the last ``stall_steps`` steps (a stall, which the 200-step limit would end);
    holding the ring, iff the 3.6 rule for the peg holds (within ``min_clearance`` of it and more than 1 mm off its
    axis); at any time iff more than 0.4 m from both the ring and the peg. Keep control (hysteresis, as the 3.6
    oracles) until the tcp is back within ``max_deviation / 2`` of the path, the fingers are open again and no other
    rule holds; having taken over within 2 cm of the grasp point, until the ring is held (it completes the grasp).
    ``closing_tol`` (2.5 mm) is above the expert's own farthest closing state (1.95 mm over 30 demonstrations);
    ``stall_distance`` (1 mm over 5 steps) is below the expert's own least 5-step displacement with the fingers
    open before the grasp (2.9 mm over 30 demonstrations). Stateful: query once per step, in order; ``reset``
    clears it. (Before 2026-12-22 the oracle had only the column, peg and 0.4 m rules, without hysteresis; it took
    over on 0.6 % of the steps away from a clearance, and HG-DAgger's on-policy episodes succeeded 7 % of the time.
    Before 2026-12-23 it had no stall rule; with the gripper thresholded (``binary_actions``), HG-DAgger's policy
    then came to rest near the grasp point with the fingers open: README, "Figure 3.7".)
    """

    def __init__(self, env: Any, rng: np.random.Generator, *, config: RingThreadingSimExpertConfig | None = None,
                 **overrides: Any) -> None:
        inner = getattr(env, "unwrapped", env)
        if getattr(inner, "task_name", None) != "ur5e_ring_threading_sim":
            raise TypeError(f"env must be a RingThreadingSimEnv; got {type(inner).__name__}")
        if config is not None and not isinstance(config, RingThreadingSimExpertConfig):
            raise TypeError(f"config must be a RingThreadingSimExpertConfig; got {type(config).__name__}")
        if bad := sorted(set(overrides) - {f.name for f in fields(RingThreadingSimExpertConfig)}):
            raise ValueError(f"unknown expert option(s) {bad}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        cfg = config or RingThreadingSimExpertConfig()
        self.config = replace(cfg, **overrides) if overrides else cfg
        if not (isinstance(self.config.stall_steps, int) and self.config.stall_steps >= 1):
            raise ValueError(f"stall_steps must be a positive int; got {self.config.stall_steps!r}")
        self.max_speed = float(inner.max_speed)
        self.dt = float(inner.controller.config.control_dt)
        self.rng = rng
        self._start = SIM_START_TCP.copy()  # until reset: the nominal start and ring
        self._path = self._grasp_path(SIM_RING_START)
        self._intervening = False
        self._recent: deque[np.ndarray] = deque(maxlen=self.config.stall_steps + 1)  # the oracle's last tcps

    def _decode(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        from bdi_ppl.envs.arm.ring_threading import sim_is_held, sim_ring_from_state

        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1:
            raise ValueError(f"state must be a single state [16]; got shape {s.shape}")
        return s[6:9], sim_ring_from_state(s), bool(sim_is_held(s))

    def ring(self, state: np.ndarray) -> np.ndarray:
        """The ring centre (m) of ``state``."""
        return self._decode(state)[1]

    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state`` (the controller is stateless): the oracle's path starts at its tcp, and its
        memory is cleared."""
        tcp, ring, _ = self._decode(state)
        self._start = tcp.copy()
        self._path = self._grasp_path(ring)
        self._intervening = False
        self._recent.clear()

    def speed(self, state: np.ndarray) -> float:
        """Nominal speed (m/s): slow near the grasp point before the grasp and near the peg while holding."""
        tcp, ring, held = self._decode(state)
        c = self.config
        if held:
            x = (float(ring_clearance(ring, SIM_PEGS)) - c.slow_clearance) / (c.fast_clearance - c.slow_clearance)
        else:
            x = (float(np.linalg.norm(tcp - ring - SIM_GRASP_OFFSET)) - c.grasp_slow) / (c.grasp_fast - c.grasp_slow)
        return c.slow_speed + (c.fast_speed - c.slow_speed) * smoothstep(x)

    def act(self, state: np.ndarray) -> np.ndarray:
        """The demonstrated action ``[v(3), ω_y, ω_z, g]`` with motor noise on ``v``."""
        a = self.nominal_action(state)
        sd = self.config.noise_scale * float(np.linalg.norm(a[:3]))
        if sd > 0:
            a[:3] = np.clip(a[:3] + sd * self.rng.standard_normal(3), -self.max_speed, self.max_speed)
        return a

    def _column(self, x: np.ndarray, goal: np.ndarray, v: float, align_tol: float) -> np.ndarray:
        c = self.config
        e = goal[:2] - x[:2]
        err = float(np.linalg.norm(e))
        u = np.zeros(3)
        u[:2] = np.clip(c.lateral_gain * e, -c.lateral_max, c.lateral_max)
        down = x[2] - goal[2]
        if down > 0:
            u[2] = -min(v * max(0.0, 1.0 - err / align_tol), c.goal_gain * down)
        else:
            u[2] = min(c.goal_gain * -down, v)
        return u

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``[v(3), 0, 0, g]``."""
        tcp, ring, held = self._decode(state)
        c, v = self.config, self.speed(state)
        if held:
            e = SIM_GOAL_RING[:2] - ring[:2]
            if float(np.linalg.norm(e)) < c.capture_radius:
                u = self._column(ring, SIM_GOAL_RING, v, c.align_tol)
            elif ring[2] < SIM_SAFE_Z - 0.005:
                u = np.array([0.0, 0.0, min(v, c.goal_gain * (SIM_SAFE_Z - ring[2]) + 0.01)])
            else:
                u = clip_norm(c.goal_gain * (np.r_[SIM_GOAL_RING[:2], SIM_SAFE_Z] - ring), v)
            return np.r_[u, 0.0, 0.0, 1.0]
        g = ring + SIM_GRASP_OFFSET
        if float(np.linalg.norm(tcp - g)) < c.grasp_tol:
            return np.r_[np.zeros(3), 0.0, 0.0, 1.0]  # close on the tab
        pre_z = g[2] + c.pregrasp_height
        if float(np.linalg.norm(g[:2] - tcp[:2])) < c.capture_radius:
            u = self._column(tcp, g, v, c.grasp_align_tol)
        elif tcp[2] < pre_z - 0.005:
            u = np.array([0.0, 0.0, min(v, c.goal_gain * (pre_z - tcp[2]) + 0.01)])
        else:
            u = clip_norm(c.goal_gain * (np.r_[g[:2], pre_z] - tcp), v)
        return np.r_[u, 0.0, 0.0, -1.0]

    def path_deviation(self, state: np.ndarray) -> float:
        """Distance (m) of the tcp from the nearer of the ring and the peg's top."""
        tcp, ring, _ = self._decode(state)
        peg_top = np.r_[SIM_PEG_XY, SIM_PEG_TOP]
        return float(min(np.linalg.norm(tcp - ring), np.linalg.norm(ring - peg_top)))

    def grasp_path(self, state: np.ndarray) -> np.ndarray:
        """The oracle's nominal path before the grasp ``[3, 3]`` (m): the tcp at ``reset``, the pre-grasp point and
        the grasp point of the ring where ``state`` has it (:attr:`nominal_path`: the one at ``reset``)."""
        return self._grasp_path(self._decode(state)[1])

    def _grasp_path(self, ring: np.ndarray) -> np.ndarray:
        g = ring + SIM_GRASP_OFFSET
        return np.array([self._start, g + np.array([0.0, 0.0, self.config.pregrasp_height]), g])

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's oracle (class docstring)."""
        tcp, ring, held = self._decode(state)
        self._recent.append(tcp.copy())
        self._intervening = self._risky(tcp, ring, held, float(state[9]), self._intervening)
        return self._intervening

    def _risky(self, tcp: np.ndarray, ring: np.ndarray, held: bool, opening: float, in_control: bool) -> bool:
        """The oracle's take-over test (class docstring) at a decoded state (``opening``: the finger opening, m);
        ``in_control``: the expert has control (hysteresis)."""
        c = self.config
        peg_top = np.r_[SIM_PEG_XY, SIM_PEG_TOP]
        if min(np.linalg.norm(tcp - ring), np.linalg.norm(tcp - peg_top)) > 0.4:
            return True
        if held:
            return (float(ring_clearance(ring, SIM_PEGS)) < c.min_clearance
                    and float(np.linalg.norm(ring[:2] - SIM_PEG_XY)) > 0.001)
        path = self._grasp_path(ring)
        g = path[-1]
        to_g = float(np.linalg.norm(tcp - g))
        if in_control and to_g < 0.02:
            return True  # it completes the grasp it stepped in for
        dev = min(segment_distance(tcp, a, b) for a, b in zip(path[:-1], path[1:], strict=True))
        fingers_open = opening >= FINGER_STROKE - 0.001
        closing = not fingers_open and to_g > c.closing_tol
        off_column = to_g < 0.02 and float(np.linalg.norm(tcp[:2] - g[:2])) > 4 * c.grasp_tol
        stalled = (fingers_open and len(self._recent) == self._recent.maxlen
                   and float(np.linalg.norm(self._recent[-1] - self._recent[0])) < c.stall_distance)
        return dev > (0.5 if in_control else 1.0) * c.max_deviation or closing or off_column or stalled


def make_ring_threading_sim_expert(env: Any, rng: np.random.Generator, **kw: Any) -> RingThreadingSimExpert:
    """The registry's expert factory for ``ur5e_ring_threading_sim``."""
    return RingThreadingSimExpert(env, rng, **kw)
