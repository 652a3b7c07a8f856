"""A risk-sensitive scripted expert for ``ur5e_ring_threading`` (the thesis's human demonstrator of 3.6, modelled
as in 3.4.1: fast in open space, slow near the pegs, signal-dependent motor noise).

**Path** (ring centres ``c``, m; :mod:`~bdi_ppl.envs.arm.ring_scene`). One route: up to the safe height
``SAFE_Z`` (over the neighbouring peg), across to the approach point ``A`` above the target peg, straight
down onto it to the goal ``GOAL_RING``. The nominal path is ``c_0 → U → A → G`` with ``U`` above the start.

**Control** (stateless; the ring centre ``c`` from the state's tcp). In the target's *column* — the ring's
horizontal distance ``e`` to the peg axis below ``capture_radius`` — the expert corrects ``e`` with a capped
proportional term and descends as fast as it is aligned:

.. math::
    u_{xy} = \\mathrm{clip}(k_{lat}\\,(T_{xy} − c_{xy}), ±u_{lat}), \\qquad
    u_z = −\\min\\big(v(s)\\,\\max(0, 1 − \\|e\\|/e_{tol}),\\; k_g (c_z − G_z)\\big);

below ``SAFE_Z`` outside the column it rises straight up at ``v(s)`` (nothing is above the ring); elsewhere
it heads for ``A``: ``u = clip_norm(k_g (A − c), v(s))``. The nominal speed is
``v = v_slow + (v_fast − v_slow)·smoothstep((d − d_slow)/(d_fast − d_slow))`` with ``d`` the ring's
clearance to the pegs (:func:`~bdi_ppl.envs.arm.ring_scene.ring_clearance`). With the defaults
``v_slow / v_fast`` = 0.015 / 0.12.

**Motor noise** (signal-dependent, [33]): ``a* = clip(u + ε, ±max_speed)``, ``ε ~ N(0, (κ‖u‖)² I₃)``,
``κ = noise_scale``.

**HG-DAgger oracle** (``would_intervene``): take over iff the ring is more than ``max_deviation`` from the
nominal path, or its clearance is below ``min_clearance`` while it is not aligned with the target (``e`` >
1 mm: about to bump the peg's top or the neighbour), or it would be after repeating the last displacement;
keep control (hysteresis) until back within ``max_deviation / 2``. Query once per step, in order; ``reset``
clears it.

>>> import numpy as np
>>> from bdi_ppl.envs.arm.ring_threading import RingThreadingEnv
>>> env = RingThreadingEnv(); obs, _ = env.reset(seed=0)
>>> ex = RingThreadingExpert(env, np.random.default_rng(0)); ex.reset(obs)
>>> ex.act(obs).shape, ex.would_intervene(obs)
((3,), False)
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from bdi_ppl.envs.arm.expert_common import (
    check_expert_config,
    clip_norm,
    lane_command,
    segment_distance,
    smoothstep,
    with_motor_noise,
)
from bdi_ppl.envs.arm.ring_scene import (
    GOAL_RING,
    PEG_RADIUS,
    RING_INNER,
    RING_OFFSET,
    RING_OUTER,
    ROUND_APPROACH_Z,
    ROUND_GOAL_RING,
    ROUND_NEIGHBOUR_XY,
    ROUND_TARGET_XY,
    SAFE_Z,
    TARGET_XY,
    ring_clearance,
    scene_clearance,
)
from bdi_ppl.envs.arm.shaft_scene import GRIPPER_BOXES

__all__ = ["RingThreadingExpert", "RingThreadingExpertConfig", "RoundRingThreadingExpert",
           "RoundRingThreadingExpertConfig", "make_ring_threading_expert"]

APPROACH = np.array([TARGET_XY[0], TARGET_XY[1], SAFE_Z])
#: the default ``align_tol`` per metre of radial clearance (1.5 mm at the default 2 mm)
ALIGN_TOL_RATIO = 0.75


@dataclass(frozen=True)
class RingThreadingExpertConfig:
    """Gains and speeds of a :class:`RingThreadingExpert` (m, m/s, 1/s)."""

    fast_speed: float = 0.12  # nominal speed in open space (m/s)
    slow_speed: float = 0.015  # nominal speed near the pegs (m/s)
    slow_clearance: float = 0.005  # clearance (m) below which the speed is slow_speed
    fast_clearance: float = 0.04  # clearance (m) above which the speed is fast_speed
    capture_radius: float = 0.01  # horizontal distance (m) to the peg axis that starts the descent
    lateral_gain: float = 4.0  # k_lat (1/s)
    lateral_max: float = 0.02  # u_lat (m/s)
    align_tol: float = 0.0015  # e_tol (m): horizontal error at which the descent stops
    goal_gain: float = 4.0  # k_g (1/s)
    noise_scale: float = 0.1  # κ: motor-noise std per unit commanded speed
    max_deviation: float = 0.03  # would_intervene: distance (m) from the nominal path
    min_clearance: float = 0.004  # would_intervene: ring clearance (m)

    def __post_init__(self) -> None:
        check_expert_config(self, positive=("align_tol", "capture_radius"))


class RingThreadingExpert:
    """The risk-sensitive ring-threading expert (module docstring) of the ``"over"`` scene; implements ``Expert``.

    **Geometry hooks** (the scene enters only through them): ``target_xy``, ``goal``, ``approach_point``,
    ``safe_z`` (attributes), :meth:`clearance` and :meth:`_make_path`; :class:`RoundRingThreadingExpert` overrides
    them for the ``"round"`` scene.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.ring_threading.RingThreadingEnv`.
    :param rng: the expert's own generator (motor noise).
    :param config: a :class:`RingThreadingExpertConfig`; ``overrides`` change its fields (``noise_scale=0.0``).
        Without ``config`` and an ``align_tol`` override, ``align_tol`` is ``ALIGN_TOL_RATIO`` (0.75) × the env's
        radial ``clearance`` (the default 1.5 mm at 2 mm), so a narrower ring is threaded as carefully.
    """

    config_class: type = RingThreadingExpertConfig
    scene = "over"
    target_xy = TARGET_XY
    goal = GOAL_RING
    approach_point = APPROACH
    safe_z = SAFE_Z

    def __init__(self, env: Any, rng: np.random.Generator, *, config: RingThreadingExpertConfig | None = None,
                 **overrides: Any) -> None:
        inner = getattr(env, "unwrapped", env)
        if not hasattr(inner, "ring_position"):
            raise TypeError(f"env must be a RingThreadingEnv; got {type(inner).__name__}")
        if getattr(inner, "scene", "over") != self.scene:
            raise TypeError(f"env must be a RingThreadingEnv on the {self.scene!r} scene; got scene "
                            f"{getattr(inner, 'scene', None)!r}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        cls = self.config_class
        if config is not None and not isinstance(config, cls):
            raise TypeError(f"config must be a {cls.__name__}; got {type(config).__name__}")
        if bad := sorted(set(overrides) - {f.name for f in fields(cls)}):
            raise ValueError(f"unknown expert option(s) {bad}")
        self.ring_inner = float(getattr(inner, "ring_inner", RING_INNER))
        if config is None and "align_tol" not in overrides:  # the default's ratio to the clearance: 1.5 mm at 2 mm
            overrides["align_tol"] = ALIGN_TOL_RATIO * (self.ring_inner - PEG_RADIUS)
        cfg = config or cls()
        self.config = replace(cfg, **overrides) if overrides else cfg
        self.max_speed = float(inner.max_speed)
        self.dt = float(inner.controller.config.control_dt)
        self.rng = rng
        self._path = self._make_path(inner.start_tcp + RING_OFFSET)
        self._last_query: np.ndarray | None = None
        self._intervening = False

    def _make_path(self, c0: np.ndarray) -> np.ndarray:
        return np.array([c0, [c0[0], c0[1], self.safe_z], self.approach_point, self.goal])

    def clearance(self, c: np.ndarray) -> float:
        """What the speed and the oracle depend on (m): the ring's clearance to the pegs at ring centre ``c``."""
        return float(ring_clearance(c, inner=self.ring_inner))

    # ------------------------------------------------------------------ Expert protocol
    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state``: build the nominal path from its ring position."""
        self._path = self._make_path(self.ring(state))
        self._last_query, self._intervening = None, False

    def act(self, state: np.ndarray) -> np.ndarray:
        """The demonstrated action ``a* = clip(u + ε)`` (m/s) with signal-dependent noise."""
        return with_motor_noise(self.nominal_action(state), self.config.noise_scale, self.rng, self.max_speed)

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's oracle (module docstring)."""
        c = self.ring(state)
        prev, self._last_query = self._last_query, c.copy()
        cfg = self.config
        dev = self.path_deviation(state)
        if self._intervening:
            self._intervening = dev > 0.5 * cfg.max_deviation
            return self._intervening

        def bumping(x: np.ndarray) -> bool:
            return self.clearance(x) < cfg.min_clearance and float(np.linalg.norm(x[:2] - self.target_xy)) > 0.001

        risky = dev > cfg.max_deviation or bumping(c)
        if not risky and prev is not None:
            step = c - prev
            if 0.0 < float(np.linalg.norm(step)) <= np.sqrt(3.0) * self.max_speed * self.dt:
                risky = bumping(c + step)
        self._intervening = bool(risky)
        return self._intervening

    # ------------------------------------------------------------------ the controller
    def ring(self, state: np.ndarray) -> np.ndarray:
        """The ring centre (m) of ``state``."""
        from bdi_ppl.envs.arm.ring_threading import ring_from_state

        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1:
            raise ValueError(f"state must be a single state [12]; got shape {s.shape}")
        return ring_from_state(s)

    def speed(self, state: np.ndarray) -> float:
        """Nominal speed (m/s): slow near the pegs, fast in open space."""
        return self._speed(self.ring(state))

    def _speed(self, c: np.ndarray) -> float:
        cfg = self.config
        return cfg.slow_speed + (cfg.fast_speed - cfg.slow_speed) * smoothstep(
            (self.clearance(c) - cfg.slow_clearance) / (cfg.fast_clearance - cfg.slow_clearance))

    @property
    def nominal_path(self) -> np.ndarray:
        """``[4, 3]`` polyline ``c_0 → U → A → G`` (m, ring centres)."""
        return self._path.copy()

    def path_deviation(self, state: np.ndarray) -> float:
        """Distance (m) from the ring of ``state`` to the nominal path."""
        c = self.ring(state)
        return min(segment_distance(c, a, b) for a, b in zip(self._path[:-1], self._path[1:], strict=True))

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``u(s)`` (m/s)."""
        c = self.ring(state)
        cfg, v = self.config, self._speed(c)
        e = self.target_xy - c[:2]
        err = float(np.linalg.norm(e))
        if err < cfg.capture_radius:
            u = np.zeros(3)
            u[:2] = np.clip(cfg.lateral_gain * e, -cfg.lateral_max, cfg.lateral_max)
            down = c[2] - self.goal[2]
            if down > 0:
                u[2] = -min(v * max(0.0, 1.0 - err / cfg.align_tol), cfg.goal_gain * down)
            else:
                u[2] = min(cfg.goal_gain * -down, v)
            return u
        if c[2] < self.safe_z - 0.005:
            return np.array([0.0, 0.0, min(v, cfg.goal_gain * (self.safe_z - c[2]) + 0.01)])
        return clip_norm(cfg.goal_gain * (self.approach_point - c), v)


# ------------------------------------------------------------------------------------------------ the round scene
@dataclass(frozen=True)
class RoundRingThreadingExpertConfig(RingThreadingExpertConfig):
    """Gains and speeds of a :class:`RoundRingThreadingExpert` (m, m/s, 1/s); the clearances are the round scene's
    (:func:`~bdi_ppl.envs.arm.ring_scene.scene_clearance`: the nearer of the ring's and the gripper's to a peg).
    ``slow_clearance`` / ``fast_clearance`` and ``lane_gap`` were chosen on the expert alone, so that every
    subject succeeds within the 200 steps (docs/tasks/)."""

    fast_speed: float = 0.18  # nominal speed in open space (m/s): the 3.6 expert's 0.12 left ≈ 5 steps spare
    slow_clearance: float = 0.005  # clearance (m) below which the speed is slow_speed
    fast_clearance: float = 0.04  # clearance (m) above which the speed is fast_speed
    lane_gap: float = 0.02  # the lane's gap (m) between the gripper's boxes and the neighbour's side

    def __post_init__(self) -> None:
        check_expert_config(self, positive=("align_tol", "capture_radius", "lane_gap"))


class RoundRingThreadingExpert(RingThreadingExpert):
    """The risk-sensitive expert of the round scene (``ur5e_ring_threading_v1``); implements ``Expert``.

    **Route**. Until the whole gripper is ``lane_gap`` behind the neighbouring peg (the tcp's x below
    ``lane_exit_x``) the expert follows a *lane* on the side of the neighbour the ring is on now
    (``σ = sign(c_y − y_n)``, + on the line): the lane's line is ``y_L = y_n + σ·lane_offset`` with
    ``lane_offset`` = the peg's radius + the gripper boxes' half width along y (the palm's 5.5 cm, wider than the
    ring's 2 cm) + ``lane_gap``, so the palm passes ``lane_gap`` from the peg's side. There

    .. math::
        u = \\mathrm{clip\\_norm}\\big((−v\\,\\max(0, 1 − |y_L − c_y| / \\mathrm{lane\\_gap}),\\;
            k_g (y_L − c_y),\\; k_g (z_A − c_z)),\\; v(s)\\big):

    sideways first, forward (−x) only as fast as it is in its lane, at the approach height ``z_A``
    (``ROUND_APPROACH_Z``). Behind the neighbour it is the 3.6 expert's law (:class:`RingThreadingExpert`) with
    the safe height ``z_A``: to the approach point above the target, then down its column onto the goal. The
    command jumps with the state where the two lanes meet (the ring in line with the neighbour): what a few
    demonstrations cannot teach a smooth policy.

    **Speed**: as :class:`RingThreadingExpert`, with the round scene's clearance. **Nominal path** (the
    oracle's deviation): ``c_0 → (c_0x, y_L, z_A) → (lane exit, y_L, z_A) → A → G`` with the side at ``reset``.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.ring_threading.RingThreadingEnv` on the ``"round"`` scene.
    :param rng: the expert's own generator (motor noise).
    :param config: a :class:`RoundRingThreadingExpertConfig`; ``overrides`` change its fields.
    """

    config_class = RoundRingThreadingExpertConfig
    scene = "round"
    target_xy = ROUND_TARGET_XY
    goal = ROUND_GOAL_RING
    approach_point = np.r_[ROUND_TARGET_XY, ROUND_APPROACH_Z]
    safe_z = ROUND_APPROACH_Z

    @property
    def lane_offset(self) -> float:
        """The lane's distance (m) along y from the neighbour's axis (the ring's and the tcp's)."""
        half_y = max(max(float(hi[1]) for _, hi in GRIPPER_BOXES), RING_OUTER)
        return PEG_RADIUS + half_y + self.config.lane_gap

    @property
    def lane_exit_x(self) -> float:
        """The tcp's x (m) below which the whole gripper is ``lane_gap`` behind (−x) the neighbour."""
        half_x = max(float(hi[0]) for _, hi in GRIPPER_BOXES)
        return float(ROUND_NEIGHBOUR_XY[0]) - PEG_RADIUS - half_x - self.config.lane_gap

    def side(self, c: np.ndarray) -> float:
        """The side of the neighbour (+1 / −1 along y) the ring centre ``c`` (m) is on; +1 on its line."""
        return 1.0 if c[1] >= ROUND_NEIGHBOUR_XY[1] else -1.0

    def clearance(self, c: np.ndarray) -> float:
        """The round scene's clearance (m) at ring centre ``c``: the ring's or the gripper's to the nearest peg."""
        return float(scene_clearance("round", c, inner=self.ring_inner))

    def _make_path(self, c0: np.ndarray) -> np.ndarray:
        y_lane = float(ROUND_NEIGHBOUR_XY[1]) + self.side(c0) * self.lane_offset
        z, x_exit = self.safe_z, self.lane_exit_x + RING_OFFSET[0]
        return np.array([c0, [c0[0], y_lane, z], [x_exit, y_lane, z], self.approach_point, self.goal])

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``u(s)`` (m/s): the lane law in front of the neighbour, the 3.6 law behind it."""
        c = self.ring(state)
        if c[0] - RING_OFFSET[0] <= self.lane_exit_x:
            return super().nominal_action(state)
        cfg = self.config
        return lane_command(c, float(ROUND_NEIGHBOUR_XY[1]) + self.side(c) * self.lane_offset, self.safe_z,
                            self._speed(c), cfg.lane_gap, cfg.goal_gain)


def make_ring_threading_expert(env: Any, rng: np.random.Generator, **kw: Any) -> RingThreadingExpert:
    """The registry's expert factory for the held-ring variants: a :class:`RoundRingThreadingExpert` on the
    ``"round"`` scene (``ur5e_ring_threading_v1``), else a :class:`RingThreadingExpert`."""
    inner = getattr(env, "unwrapped", env)
    cls = RoundRingThreadingExpert if getattr(inner, "scene", None) == "round" else RingThreadingExpert
    return cls(env, rng, **kw)
