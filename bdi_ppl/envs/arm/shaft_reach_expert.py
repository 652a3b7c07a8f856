"""A risk-sensitive scripted expert for ``ur5e_shaft_reach`` (the thesis's human demonstrator of 3.6 / 4.5.2,
modelled as in 3.4.1 / 4.4.1: fast in open space, slow near obstacles, signal-dependent motor noise).

**Route.** At ``reset`` the expert picks a shaft ``j`` (the chapter-4 demonstrator "reach[es] to each shaft
alternatively": ``route_choice="alternate"`` cycles 0, 1, 0, …; ``"random"`` draws it from the expert's
generator; ``route=j`` fixes it; the chapter-3 variant's default is its ``target`` shaft). Its nominal path
is ``s_0 → A_j → G_j``: to the approach point above the pocket, then straight down onto the grasp point
(:mod:`~bdi_ppl.envs.arm.shaft_scene`).

**Control** (stateless given the route; m, m/s). In the *column* of shaft ``j`` — the tcp's horizontal
distance ``e`` to the shaft axis below ``capture_radius``, or the tcp below ``APPROACH_Z`` (only the pocket
is reachable there) — the expert corrects ``e`` with a capped proportional term and descends as fast as it
is aligned:

.. math::
    u_{xy} = \\mathrm{clip}(k_{lat}\\,(G_{j,xy} − x_{xy}), ±u_{lat}), \\qquad
    u_z = −\\min\\big(v(s)\\,\\max(0, 1 − \\|e\\|/e_{tol}),\\; k_g (x_z − G_{j,z})\\big);

elsewhere it heads for ``A_j``: ``u = clip_norm(k_g (A_j − x), v(s))``. The nominal speed is
``v = v_slow + (v_fast − v_slow)·smoothstep((c − c_slow)/(c_fast − c_slow))`` with ``c`` the gripper's
clearance to the blocks and the table (:func:`~bdi_ppl.envs.arm.shaft_scene.gripper_clearance`): the
speed–accuracy trade-off. With the defaults ``v_slow / v_fast`` = 0.025 / 0.15 = 0.17.

**Motor noise** (signal-dependent, [33]): ``a* = clip(u + ε, ±max_speed)``, ``ε ~ N(0, (κ‖u‖)² I₃)``,
``κ = noise_scale``.

**HG-DAgger oracle** (``would_intervene``): take over iff the tcp is more than ``max_deviation`` from the
nominal path, or the clearance is below ``min_clearance``, or it would be after repeating the last
displacement; keep control (hysteresis) until back within ``max_deviation / 2`` with ``2·min_clearance``
clearance. Stateful like the 2-D expert's: query once per step, in order; ``reset`` clears it.

**Geometry hooks**: the scene enters only through :meth:`~ShaftReachExpert.goal`, :meth:`~ShaftReachExpert.approach`,
:meth:`~ShaftReachExpert.clearance`, :meth:`~ShaftReachExpert.too_close`, :meth:`~ShaftReachExpert.tcp` (the
steered point from a state), ``column_z`` and ``config_class``, so another task with the same reach-then-descend
structure subclasses it (:class:`~bdi_ppl.envs.arm.shaft_insertion_expert.ShaftInsertionExpert`, and the post
scene's :class:`PostShaftReachExpert`, which the registry's factory picks for ``ur5e_shaft_reach_ch3_v1``, and the
gap scene's :class:`GapShaftReachExpert`, for ``ur5e_shaft_reach_ch3_v2``).

>>> import numpy as np
>>> from bdi_ppl.envs.arm.shaft_reach import ShaftReachEnv
>>> env = ShaftReachEnv(); obs, _ = env.reset(seed=0)
>>> ex = ShaftReachExpert(env, np.random.default_rng(0)); ex.reset(obs)
>>> ex.route, ex.act(obs).shape, ex.would_intervene(obs)
(0, (3,), False)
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
from bdi_ppl.envs.arm.shaft_scene import (
    APPROACH_Z,
    GRASP_POINTS,
    GRIPPER_BOXES,
    POST_HALF,
    POST_SETBACK,
    SHAFT_HEIGHT,
    SHAFT_X,
    SHAFT_Y,
    approach_point,
    gripper_clearance,
    scene_clearance,
)

__all__ = ["GapShaftReachExpert", "PostShaftReachExpert", "PostShaftReachExpertConfig", "ShaftReachExpert",
           "ShaftReachExpertConfig", "make_shaft_reach_expert"]

ROUTE_CHOICES = ("alternate", "random")


@dataclass(frozen=True)
class ShaftReachExpertConfig:
    """Gains and speeds of a :class:`ShaftReachExpert` (m, m/s, 1/s)."""

    fast_speed: float = 0.15  # nominal speed in open space (m/s)
    slow_speed: float = 0.025  # nominal speed near obstacles (m/s)
    slow_clearance: float = 0.025  # clearance (m) below which the speed is slow_speed
    fast_clearance: float = 0.08  # clearance (m) above which the speed is fast_speed
    capture_radius: float = 0.012  # horizontal distance (m) to the shaft axis that starts the descent
    lateral_gain: float = 4.0  # k_lat (1/s)
    lateral_max: float = 0.02  # u_lat (m/s)
    align_tol: float = 0.006  # e_tol (m): horizontal error at which the descent stops
    goal_gain: float = 4.0  # k_g (1/s)
    noise_scale: float = 0.1  # κ: motor-noise std per unit commanded speed
    max_deviation: float = 0.03  # would_intervene: distance (m) from the nominal path
    min_clearance: float = 0.006  # would_intervene: gripper clearance (m)

    def __post_init__(self) -> None:
        check_expert_config(self, positive=("align_tol", "capture_radius"))


class ShaftReachExpert:
    """The risk-sensitive shaft-reach expert (module docstring); implements ``Expert``.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.shaft_reach.ShaftReachEnv` (its variant decodes states).
    :param rng: the expert's own generator (motor noise, random route choice).
    :param route_choice: ``"alternate"`` or ``"random"``.
    :param route: a fixed shaft (0 or 1); default: none for ``"ch4"``, the env's ``target`` for ``"ch3"``.
    :param config: a :class:`ShaftReachExpertConfig`; ``overrides`` change its fields (``noise_scale=0.0``).
    """

    def __init__(self, env: Any, rng: np.random.Generator, *, route_choice: str = "alternate",
                 route: int | None = None, config: ShaftReachExpertConfig | None = None, **overrides: Any) -> None:
        inner = getattr(env, "unwrapped", env)
        self._check_env(inner)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        if route_choice not in ROUTE_CHOICES:
            raise ValueError(f"route_choice must be one of {ROUTE_CHOICES}; got {route_choice!r}")
        self.variant = getattr(inner, "variant", None)
        if route is None and self.variant not in (None, "ch4"):  # the chapter-3 variants name their target
            route = inner.target
        if route is not None and route not in (0, 1):
            raise ValueError(f"route must be 0 or 1; got {route!r}")
        cls = self.config_class
        if config is not None and not isinstance(config, cls):
            raise TypeError(f"config must be a {cls.__name__}; got {type(config).__name__}")
        if bad := sorted(set(overrides) - {f.name for f in fields(cls)}):
            raise ValueError(f"unknown expert option(s) {bad}")
        cfg = config or cls()
        self.config = replace(cfg, **overrides) if overrides else cfg
        self.max_speed = float(inner.max_speed)
        self.dt = float(inner.controller.config.control_dt)
        self.rng, self.route_choice, self.fixed_route = rng, route_choice, route
        self._episodes = 0
        self.route = 0 if route is None else int(route)
        self._path = np.array([self.start_point(inner), self.approach(self.route), self.goal(self.route)])
        self._last_query: np.ndarray | None = None
        self._intervening = False

    # ------------------------------------------------------------------ Expert protocol
    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state``: choose the shaft and build the nominal path."""
        tcp = self.tcp(state)
        if self.fixed_route is not None:
            self.route = self.fixed_route
        elif self.route_choice == "random":
            self.route = int(self.rng.integers(2))
        else:
            self.route = self._episodes % 2
        self._episodes += 1
        self._path = np.array([tcp, self.approach(self.route), self.goal(self.route)])
        self._last_query, self._intervening = None, False

    def act(self, state: np.ndarray) -> np.ndarray:
        """The demonstrated action ``a* = clip(u + ε)`` (m/s) with signal-dependent noise."""
        return with_motor_noise(self.nominal_action(state), self.config.noise_scale, self.rng, self.max_speed)

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's oracle (module docstring)."""
        x = self.tcp(state)
        prev, self._last_query = self._last_query, x.copy()
        c = self.config
        dev = self.path_deviation(state)
        if self._intervening:
            self._intervening = dev > 0.5 * c.max_deviation or self.too_close(x, 2.0)
            return self._intervening
        risky = dev > c.max_deviation or self.too_close(x)
        if not risky and prev is not None:
            step = x - prev
            if 0.0 < float(np.linalg.norm(step)) <= np.sqrt(3.0) * self.max_speed * self.dt:
                risky = self.too_close(x + step)
        self._intervening = bool(risky)
        return self._intervening

    # ------------------------------------------------------------------ the task's geometry (subclass hooks)
    config_class: type = ShaftReachExpertConfig
    column_z: float = APPROACH_Z  # below this height the expert is in "column" mode

    def _check_env(self, inner: Any) -> None:
        if not hasattr(inner, "tcp_of") or not hasattr(inner, "variant"):
            raise TypeError(f"env must be a ShaftReachEnv; got {type(inner).__name__}")

    def start_point(self, inner: Any) -> np.ndarray:
        """The nominal start (m) the path begins at before the first :meth:`reset`: the env's ``start_tcp``."""
        return inner.start_tcp

    def goal(self, j: int) -> np.ndarray:
        """The end of route ``j`` (m): the grasp point ``G_j``."""
        return GRASP_POINTS[j]

    def approach(self, j: int) -> np.ndarray:
        """The approach point of route ``j`` (m): ``A_j``."""
        return approach_point(j)

    def clearance(self, x: np.ndarray) -> float:
        """What the speed depends on (m): the gripper's clearance to the blocks and the table."""
        return float(gripper_clearance(x))

    def too_close(self, x: np.ndarray, factor: float = 1.0) -> bool:
        """The oracle's risk test at ``x`` (``factor`` scales its margin for the hysteresis)."""
        return self.clearance(x) < factor * self.config.min_clearance

    # ------------------------------------------------------------------ the controller
    def tcp(self, state: np.ndarray) -> np.ndarray:
        """The tcp position (m) of ``state``."""
        from bdi_ppl.envs.arm.shaft_reach import tcp_from_state

        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1:
            raise ValueError(f"state must be a single state [Q]; got shape {s.shape}")
        return tcp_from_state(self.variant, s)

    def speed(self, state: np.ndarray) -> float:
        """Nominal speed (m/s): slow near obstacles, fast in open space."""
        return self._speed(self.tcp(state))

    def _speed(self, x: np.ndarray) -> float:
        c = self.config
        clear = self.clearance(x)
        return c.slow_speed + (c.fast_speed - c.slow_speed) * smoothstep(
            (clear - c.slow_clearance) / (c.fast_clearance - c.slow_clearance))

    @property
    def nominal_path(self) -> np.ndarray:
        """``[3, 3]`` polyline ``s_0 → A_j → G_j`` (m, tcp positions)."""
        return self._path.copy()

    def path_deviation(self, state: np.ndarray) -> float:
        """Distance (m) from the tcp of ``state`` to the nominal path."""
        x = self.tcp(state)
        return min(segment_distance(x, a, b) for a, b in zip(self._path[:-1], self._path[1:], strict=True))

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``u(s)`` (m/s)."""
        x = self.tcp(state)
        c, v = self.config, self._speed(x)
        G = self.goal(self.route)
        e = G[:2] - x[:2]
        err = float(np.linalg.norm(e))
        if err < c.capture_radius or x[2] < self.column_z:
            u = np.zeros(3)
            u[:2] = np.clip(c.lateral_gain * e, -c.lateral_max, c.lateral_max)
            down = x[2] - G[2]
            if down > 0:
                u[2] = -min(v * max(0.0, 1.0 - err / c.align_tol), c.goal_gain * down)
            else:
                u[2] = min(c.goal_gain * -down, v)
            return u
        return clip_norm(c.goal_gain * (self.approach(self.route) - x), v)


@dataclass(frozen=True)
class PostShaftReachExpertConfig(ShaftReachExpertConfig):
    """Gains and speeds of a :class:`PostShaftReachExpert` (m, m/s, 1/s); the clearances are the gripper's to the
    post and the table (:func:`~bdi_ppl.envs.arm.shaft_scene.scene_clearance`). ``slow_clearance`` /
    ``fast_clearance`` (1.5 / 4 cm) and ``lane_gap`` (2 cm) were chosen on the expert alone, so that the slowest
    subject still ends well inside the 150 steps (docs/tasks/)."""

    slow_clearance: float = 0.015  # clearance (m) below which the speed is slow_speed
    fast_clearance: float = 0.04  # clearance (m) above which the speed is fast_speed
    lane_gap: float = 0.02  # the lane's gap (m) between the fingers' box and the post's side

    def __post_init__(self) -> None:
        check_expert_config(self, positive=("align_tol", "capture_radius", "lane_gap"))


class PostShaftReachExpert(ShaftReachExpert):
    """The risk-sensitive expert of the post scene (``ur5e_shaft_reach_ch3_v1``); implements ``Expert``.

    **Route**: the env's target shaft ``t`` (the only one: the post stands on its row). Until the whole gripper is
    ``lane_gap`` behind the post (the tcp's x above ``lane_exit_x``) the expert follows a *lane* on the side of
    the post the tcp is on now (``σ = sign(x_y − y_t)``, + on the line): the lane's tcp line is
    ``y_L = y_t + σ·lane_offset`` with ``lane_offset`` = the post's half side + the fingers' box's half width
    (5.5 cm) + ``lane_gap``, so the fingers' box passes ``lane_gap`` from the post's side. There

    .. math::
        u = \\mathrm{clip\\_norm}\\big((−v\\,\\max(0, 1 − |y_L − x_y| / \\mathrm{lane\\_gap}),\\;
            k_g (y_L − x_y),\\; k_g (A_{t,z} − x_z)),\\; v(s)\\big):

    sideways first, forward only as fast as it is in its lane, at the approach height. Behind the post it is the
    shaft-reach law (:class:`ShaftReachExpert`: to ``A_t``, then down its column onto ``G_t``), its column
    starting ``column_z`` = 3.5 cm above the shaft's top or within ``capture_radius`` of its axis. The command
    jumps with the state where the two lanes meet (the tcp in line with the post): what a few demonstrations
    cannot teach a smooth policy.

    **Speed**: as :class:`ShaftReachExpert`, with ``c`` the gripper's clearance to the post or the table (slow
    within ``slow_clearance`` = 1.5 cm, fast beyond ``fast_clearance`` = 4 cm). **Nominal path** (the oracle's
    deviation): ``s_0 → (x_0, y_L, A_z) → (lane_exit_x, y_L, A_z) → A_t → G_t`` with the side at ``reset``.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.shaft_reach.ShaftReachEnv` on the ``"post"`` scene.
    :param rng: the expert's own generator (motor noise).
    :param route_choice: accepted for the factory's signature; the route is always the target.
    :param route: None or the env's target.
    :param config: a :class:`PostShaftReachExpertConfig`; ``overrides`` change its fields (``noise_scale=0.0``).
    """

    config_class = PostShaftReachExpertConfig
    column_z = SHAFT_HEIGHT + 0.025 + 0.035  # the tcp here: the finger tips 3.5 cm above the shaft's top (m)
    #: the env's scene this expert is for (:data:`~bdi_ppl.envs.arm.shaft_scene.SCENES`); its clearance is that scene's
    scene = "post"

    def __init__(self, env: Any, rng: np.random.Generator, *, route_choice: str = "alternate",
                 route: int | None = None, config: ShaftReachExpertConfig | None = None, **overrides: Any) -> None:
        inner = getattr(env, "unwrapped", env)
        target = getattr(inner, "target", None)
        if route is not None and route != target:
            raise ValueError(f"route must be None or the env's target ({target}) on the {self.scene} scene; "
                             f"got {route!r}")
        super().__init__(env, rng, route_choice=route_choice, route=route, config=config, **overrides)

    def _check_env(self, inner: Any) -> None:
        super()._check_env(inner)
        if getattr(inner, "scene", None) != self.scene:
            raise TypeError(f"env must be a ShaftReachEnv on the '{self.scene}' scene; got scene "
                            f"{getattr(inner, 'scene', None)!r}")

    @property
    def lane_offset(self) -> float:
        """The lane's tcp distance (m) along y from the post's axis."""
        return POST_HALF + float(GRIPPER_BOXES[0][1][1]) + self.config.lane_gap

    @property
    def lane_exit_x(self) -> float:
        """The tcp's x (m) behind which the whole gripper is ``lane_gap`` behind the post."""
        half_x = max(float(hi[0]) for _, hi in GRIPPER_BOXES)
        return SHAFT_X + POST_SETBACK - POST_HALF - half_x - self.config.lane_gap

    def side(self, x: np.ndarray) -> float:
        """The side of the post (+1 / −1 along y) the tcp ``x`` (m) is on; +1 on the post's line."""
        return 1.0 if x[1] >= SHAFT_Y[self.route] else -1.0

    def clearance(self, x: np.ndarray) -> float:
        """What the speed depends on (m): the gripper's clearance to the scene's post(s) and the table."""
        return float(scene_clearance(self.scene, x, self.route))

    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state``: the nominal path along the lane on the tcp's side."""
        super().reset(state)
        x = self.tcp(state)
        y_lane = SHAFT_Y[self.route] + self.side(x) * self.lane_offset
        z = APPROACH_Z
        self._path = np.array([x, [x[0], y_lane, z], [self.lane_exit_x, y_lane, z], self.approach(self.route),
                               self.goal(self.route)])

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``u(s)`` (m/s): the lane law in front of the post, the shaft-reach law behind it."""
        x = self.tcp(state)
        if x[0] <= self.lane_exit_x:
            return super().nominal_action(state)
        c = self.config
        return lane_command(x, SHAFT_Y[self.route] + self.side(x) * self.lane_offset, APPROACH_Z, self._speed(x),
                            c.lane_gap, c.goal_gain)


class GapShaftReachExpert(PostShaftReachExpert):
    """The risk-sensitive expert of the gap scene (``ur5e_shaft_reach_ch3_v2``): as :class:`PostShaftReachExpert`
    with one lane, the target's row (the gap's centre line, ``lane_offset`` = 0): sideways onto it first, forward
    through the gap only as fast as it is on it (the forward speed falls to 0 at ``lane_gap`` = 2 cm off the row),
    slow where the gripper is near a post (the speed's clearance is to both posts and the table). Its config is the
    post scene's (:class:`PostShaftReachExpertConfig`), unchanged.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.shaft_reach.ShaftReachEnv` on the ``"gap"`` scene.
    """

    scene = "gap"

    @property
    def lane_offset(self) -> float:
        """The lane is the target's row itself."""
        return 0.0


def make_shaft_reach_expert(env: Any, rng: np.random.Generator, **kw: Any) -> ShaftReachExpert:
    """The registry's expert factory for the shaft-reach variants: a :class:`PostShaftReachExpert` on the
    ``"post"`` scene, a :class:`GapShaftReachExpert` on the ``"gap"`` scene, else a :class:`ShaftReachExpert`."""
    inner = getattr(env, "unwrapped", env)
    by_scene = {c.scene: c for c in (PostShaftReachExpert, GapShaftReachExpert)}
    cls = by_scene.get(getattr(inner, "scene", None), ShaftReachExpert)
    return cls(env, rng, **kw)
