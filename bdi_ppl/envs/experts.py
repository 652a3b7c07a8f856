"""Risk-sensitive algorithmic experts for the 2-D tasks (sections 3.4.1, 3.5, 4.4.1).

A :class:`WaypointExpert` is the thesis's simulated demonstrator: a P(ID) waypoint controller that is
fast in open space and slow near apertures (the speed–accuracy trade-off [15]) with signal-dependent
Gaussian motor noise whose standard deviation grows with the commanded speed ([33], section 3.4.1):

.. math::
    a^*_t = u(s_t) + \\epsilon_t, \\qquad \\epsilon_t \\sim \\mathcal N(0, (κ\\,\\|u(s_t)\\|)^2 I),

where ``u(s)`` is the nominal command and ``κ = noise_scale``. Its nominal speed is
``slow_speed`` within ``slow_radius`` cm of an aperture, ``fast_speed`` beyond ``fast_radius``, and
a smoothstep in between.

**Route.** At ``reset`` the expert picks one of ``layout.routes`` (the optimal paths: alternating
through them episode by episode, or at random from its generator — ``route_choice``), so the wall
tasks' demonstrations are multi-modal. Each aperture ``j`` of the route gives an approach point
``A_j`` (``approach_margin`` cm before the wall's near face, on the aperture's centre line) and an
exit point ``B_j`` (``exit_margin`` cm past the far face).

**Recovering control (stateless given the route).** The active aperture is the one after the last
aperture the footprint has fully crossed (checked from the end of the route, so it is robust to
being pushed around). Before ``A_j``'s crossing coordinate the expert heads straight for (just past)
``A_j`` — every room is convex, so this is collision-free from any free state; from there on it
tracks the aperture's centre line with a proportional lateral correction
``u_⊥ = clip(k·e_⊥, ±lateral_max)`` and advances only as fast as it is aligned,
``u_∥ = speed(s)·max(0, 1 − |e_⊥|/align_tol)``. After the last aperture it steers to the goal
(``u = clip_norm(goal_gain·(g − s), speed(s))``). So from a disturbed state it steers back through
the aperture it chose, which is what the disturbance-injection learners need for recovery labels.

**Seeing the motion (``velocity_gain`` g, default 0).** On a task with inertia
(``v ← v + α(u − v)``) a position-only command lags: the agent keeps moving the way it was going. A
human demonstrator sees the motion; with ``g > 0`` the expert takes the velocity from the state when
the task observes it (``observe_velocity``: ``s = (x, y, v_x, v_y)``), or else estimates it from its
last two observations (``v̂ = s_t − s_{t−1}``, exact for these dynamics), and commands
``u = v̂ + (g/α)(u(s) − v̂)`` (:meth:`WaypointExpert.command`), so each step closes a fraction g of
the velocity error: the derivative action of section 4.4.1's PID supervisor. With ``α = 1`` and
``g = 1`` the command is ``u(s)`` as before. The motor noise acts on the command actually sent. Query
``act`` once per step, in order (as the rollouts and wrappers do).

**HG-DAgger oracle** (``would_intervene``, section 3.5): the expert takes over iff (a) the state is
more than ``max_deviation`` cm from its nominal path (the polyline ``s_0 → A_1 → B_1 → … → goal``),
or (b) the footprint is closer than ``min_clearance`` cm to a wall, or (c) *given its heading* it
would be: the displacement ``Δ`` since the previous query is extrapolated by ``Δ/α`` (one step plus
the inertial stopping distance, α = ``layout.inertia_alpha``) and (b) is checked along that swept
move (a displacement longer than one step can be — a jump between unrelated queries — is ignored).
Once it has taken over it keeps control (hysteresis) until the state is back within
``max_deviation / 2`` of the path with at least ``2 · min_clearance`` clearance, so it does not
hand a barely-rescued state straight back. The rule is stateful: a gate should query it
once per step, in order; ``reset`` clears the memory.

>>> import numpy as np
>>> from bdi_ppl.envs import make_task
>>> env = make_task("wall_wide"); obs, _ = env.reset(seed=0)
>>> ex = make_expert(env, np.random.default_rng(0)); ex.reset(obs)
>>> ex.route, ex.act(obs).shape, ex.would_intervene(obs)
((0,), (2,), False)
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from bdi_ppl.envs.layouts import Aperture, Layout, get_layout

__all__ = ["ExpertConfig", "EXPERT_CONFIGS", "WaypointExpert", "make_expert", "near_aperture", "waypoint_expert"]


@dataclass(frozen=True)
class ExpertConfig:
    """Gains and speeds of a :class:`WaypointExpert` (cm, steps)."""

    fast_speed: float  # nominal speed in open space (cm/step)
    slow_speed: float  # nominal speed near apertures (cm/step)
    slow_radius: float  # aperture distance (cm) below which the speed is slow_speed
    fast_radius: float  # aperture distance (cm) above which the speed is fast_speed
    approach_margin: float  # gap (cm) between the footprint at A_j and the wall's near face
    exit_margin: float  # gap (cm) between the footprint at B_j and the wall's far face
    lateral_gain: float  # P gain on the lateral error in an aperture corridor (1/step)
    lateral_max: float  # cap on the lateral correction speed (cm/step)
    align_tol: float  # lateral error (cm) at which forward motion in a corridor stops
    goal_gain: float  # P gain towards the goal (1/step)
    noise_scale: float  # κ: motor-noise std per unit commanded speed (signal-dependent noise)
    max_deviation: float  # would_intervene: distance from the nominal path (cm)
    min_clearance: float  # would_intervene: footprint–wall gap (cm)
    velocity_gain: float = 0.0  # g: fraction of the seen velocity error corrected per step (0: position-only)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0; got {v!r}")
        if self.fast_radius <= self.slow_radius:
            raise ValueError(f"fast_radius ({self.fast_radius}) must exceed slow_radius ({self.slow_radius})")
        if self.align_tol <= 0:
            raise ValueError("align_tol must be > 0")
        if self.velocity_gain > 1:
            raise ValueError(f"velocity_gain must lie in [0, 1]; got {self.velocity_gain}")


EXPERT_CONFIGS: dict[str, ExpertConfig] = {
    "aperture": ExpertConfig(fast_speed=0.7, slow_speed=0.1, slow_radius=1.0, fast_radius=2.5,
                             approach_margin=1.0, exit_margin=0.5, lateral_gain=0.5, lateral_max=0.2,
                             align_tol=0.3, goal_gain=0.5, noise_scale=0.1, max_deviation=1.0,
                             min_clearance=0.3),
    "wall_wide": ExpertConfig(fast_speed=0.3, slow_speed=0.05, slow_radius=1.0, fast_radius=2.5,
                              approach_margin=1.0, exit_margin=0.5, lateral_gain=0.3, lateral_max=0.1,
                              align_tol=0.3, goal_gain=0.3, noise_scale=0.1, max_deviation=1.0,
                              min_clearance=0.3),
    "wall_complex": ExpertConfig(fast_speed=0.3, slow_speed=0.05, slow_radius=1.0, fast_radius=2.5,
                                 approach_margin=1.0, exit_margin=0.5, lateral_gain=0.3, lateral_max=0.1,
                                 align_tol=0.2, goal_gain=0.3, noise_scale=0.1, max_deviation=0.5,
                                 min_clearance=0.1),
}
# the aperture task with inertia and an observed velocity: the same demonstrator with its motor noise κ
# chosen by BC's success alone (issue 12; docs/tasks/): less noise, more copycat failure of BC
EXPERT_CONFIGS["aperture_v1"] = replace(EXPERT_CONFIGS["aperture"], noise_scale=0.07)

ROUTE_CHOICES = ("alternate", "random")


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den == 0.0 else min(max(float((p - a) @ ab) / den, 0.0), 1.0)
    return float(np.hypot(*(p - a - t * ab)))


class WaypointExpert:
    """The risk-sensitive waypoint expert (see the module docstring); implements ``Expert``.

    :param layout: the task geometry (name or :class:`Layout`).
    :param rng: the expert's own generator (motor noise, random route choice).
    :param route_choice: ``"alternate"`` (cycle through ``layout.routes``) or ``"random"``.
    :param route: a fixed route index (overrides ``route_choice``).
    :param config: an :class:`ExpertConfig`; defaults to ``EXPERT_CONFIGS[layout.name]``.
    :param overrides: :class:`ExpertConfig` fields to change, e.g. ``noise_scale=0.0``.
    """

    def __init__(self, layout: str | Layout, rng: np.random.Generator, *, route_choice: str = "alternate",
                 route: int | None = None, config: ExpertConfig | None = None, **overrides: Any) -> None:
        self.layout = get_layout(layout)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        if route_choice not in ROUTE_CHOICES:
            raise ValueError(f"route_choice must be one of {ROUTE_CHOICES}; got {route_choice!r}")
        if route is not None and (isinstance(route, bool) or not isinstance(route, (int, np.integer))
                                  or not 0 <= route < len(self.layout.routes)):
            raise ValueError(f"route must be in [0, {len(self.layout.routes)}); got {route}")
        if config is None:
            if self.layout.name not in EXPERT_CONFIGS:
                raise ValueError(f"no default ExpertConfig for layout {self.layout.name!r}; pass config=")
            config = EXPERT_CONFIGS[self.layout.name]
        bad = sorted(set(overrides) - {f.name for f in fields(ExpertConfig)})
        if bad:
            raise ValueError(f"unknown expert option(s) {bad}")
        self.config = replace(config, **overrides) if overrides else config
        self.rng, self.route_choice, self.fixed_route = rng, route_choice, route
        self._episodes = 0
        self._last_query: np.ndarray | None = None
        self._intervening = False
        self._last_act: np.ndarray | None = None
        self._velocity = np.zeros(2)
        self.route_index = 0 if route is None else route
        self._build(np.array(self.layout.start, dtype=np.float64))

    # ------------------------------------------------------------------ Expert protocol
    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ``state`` [2]: choose the route and build the nominal path."""
        s = self._check(state)
        n = len(self.layout.routes)
        if self.fixed_route is not None:
            self.route_index = self.fixed_route
        elif self.route_choice == "random":
            self.route_index = int(self.rng.integers(n))
        else:
            self.route_index = self._episodes % n
        self._episodes += 1
        self._last_query, self._intervening = None, False
        self._last_act, self._velocity = s.copy(), np.zeros(2)  # every episode starts at rest
        self._build(s)

    def act(self, state: np.ndarray) -> np.ndarray:
        """The demonstrated action ``a* = u + ε`` (cm/step) with signal-dependent noise, where ``u`` is
        the nominal command ``u(s)`` or, with ``velocity_gain > 0``, :meth:`command` of it given the
        velocity seen since the previous call (query once per step, in order)."""
        s = self._check(state)
        if np.shape(state) == (4,):  # the velocity is observed
            self._velocity = np.asarray(state, dtype=np.float64)[2:]
        elif self._last_act is not None:
            step = s - self._last_act
            # a displacement longer than one step can be is a jump between unrelated queries
            plausible = float(np.hypot(*step)) <= np.sqrt(2.0) * self.layout.max_action
            self._velocity = step if plausible else np.zeros(2)
        self._last_act = s.copy()
        u = self.command(self.nominal_action(s), self._velocity)
        sd = self.config.noise_scale * float(np.hypot(*u))
        a = u + sd * self.rng.standard_normal(2) if sd > 0 else u
        m = self.layout.max_action
        return np.clip(a, -m, m)

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's oracle: True iff ``state`` is > ``max_deviation`` cm off the nominal path,
        or the footprint is (or, moving on by the last displacement over ``α``, would be) within
        ``min_clearance`` cm of a wall; with hysteresis. See the module docstring."""
        s = self._check(state)
        prev, self._last_query = self._last_query, s.copy()
        c, lay = self.config, self.layout
        dev, clear = self.path_deviation(s), float(lay.clearance(s)[0])
        if self._intervening:  # keep control until comfortably safe again
            self._intervening = dev > 0.5 * c.max_deviation or clear < 2.0 * c.min_clearance
            return self._intervening
        risky = dev > c.max_deviation or clear < c.min_clearance
        if not risky and prev is not None:
            v = s - prev
            if 0.0 < float(np.hypot(*v)) <= np.sqrt(2.0) * lay.max_action:
                w = v / lay.inertia_alpha  # the step plus the inertial stopping distance
                risky = float(lay.clearance(s + w)[0]) < c.min_clearance or lay.sweep(s, w) is not None
        self._intervening = bool(risky)
        return self._intervening

    # ------------------------------------------------------------------ the controller
    @property
    def route(self) -> tuple[int, ...]:
        """The chosen route: indices into ``layout.apertures``."""
        return self.layout.routes[self.route_index]

    @property
    def nominal_path(self) -> np.ndarray:
        """``[K, 2]`` polyline ``s_0 → A_1 → B_1 → … → goal`` (cm)."""
        return self._path.copy()

    def speed(self, state: np.ndarray) -> float:
        """Nominal speed (cm/step) at ``state``: slow near apertures, fast in open space."""
        return self._speed(self._check(state))

    def _speed(self, s: np.ndarray) -> float:
        c = self.config
        d = float(self.layout.aperture_distance(s)[0])
        return c.slow_speed + (c.fast_speed - c.slow_speed) * _smoothstep(
            (d - c.slow_radius) / (c.fast_radius - c.slow_radius))

    def path_deviation(self, state: np.ndarray) -> float:
        """Distance (cm) from ``state`` to the nominal path."""
        s = self._check(state)
        return min(_segment_distance(s, a, b) for a, b in zip(self._path[:-1], self._path[1:], strict=True))

    def active_gate(self, state: np.ndarray) -> int:
        """Position in the route of the aperture being negotiated (``len(route)`` = heading to goal)."""
        return self._active_gate(self._check(state))

    def _active_gate(self, s: np.ndarray) -> int:
        for k in range(len(self.route) - 1, -1, -1):
            ap, far = self._aps[k], self._far[k]
            if ap.direction * (s[ap.axis] - far) >= 0.0:
                return k + 1
        return 0

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noiseless command ``u(s)`` (cm/step)."""
        s = self._check(state)
        c, speed = self.config, self._speed(s)
        k = self._active_gate(s)
        if k == len(self.route):
            return _clip_norm(c.goal_gain * (np.asarray(self.layout.goal) - s), speed)
        ap, A = self._aps[k], self._A[k]
        a_ax, l_ax = ap.axis, ap.lateral_axis
        if ap.direction * (A[a_ax] - s[a_ax]) > 0.0:  # still in the room before the approach point
            target = A.copy()
            target[a_ax] += ap.direction * min(0.5, c.approach_margin)
            return _clip_norm(target - s, speed) if speed > 0 else np.zeros(2)
        err = A[l_ax] - s[l_ax]
        u = np.zeros(2)
        u[l_ax] = np.clip(c.lateral_gain * err, -c.lateral_max, c.lateral_max)
        u[a_ax] = ap.direction * speed * max(0.0, 1.0 - abs(err) / c.align_tol)
        return u

    def command(self, desired: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """The command that moves the agent's velocity a fraction ``g = velocity_gain`` of the way
        from ``velocity`` to ``desired`` in one step, given the inertia ``v ← v + α(u − v)``:

        .. math::  u = v + \\frac{g}{α}\\,(u^{des} − v) \\quad\\Rightarrow\\quad v' = v + g\\,(u^{des} − v),

        clipped to the action bound. ``g = 0`` returns ``desired`` unchanged (a position-only
        controller); ``g = 1`` is dead-beat velocity tracking, which with ``α = 1`` is again ``desired``."""
        g = self.config.velocity_gain
        if g == 0.0:
            return np.asarray(desired, dtype=np.float64)
        v = np.asarray(velocity, dtype=np.float64)
        u = v + (g / self.layout.inertia_alpha) * (np.asarray(desired, dtype=np.float64) - v)
        m = self.layout.max_action
        return np.clip(u, -m, m)

    # ------------------------------------------------------------------ helpers
    def _build(self, s0: np.ndarray) -> None:
        h = self.layout.half_extents
        c = self.config
        self._aps: list[Aperture] = [self.layout.apertures[i] for i in self.route]
        self._A, self._B, self._far = [], [], []
        for ap in self._aps:
            lo, hi = (ap.box.xmin, ap.box.xmax) if ap.axis == 0 else (ap.box.ymin, ap.box.ymax)
            near, far = (lo, hi) if ap.direction > 0 else (hi, lo)
            ha = h[ap.axis]
            A, B = np.array(ap.center, dtype=np.float64), np.array(ap.center, dtype=np.float64)
            A[ap.axis] = near - ap.direction * (ha + c.approach_margin)
            B[ap.axis] = far + ap.direction * (ha + c.exit_margin)
            self._A.append(A)
            self._B.append(B)
            self._far.append(far + ap.direction * ha)  # footprint fully past the wall
        pts = [s0]
        for A, B in zip(self._A, self._B, strict=True):
            pts += [A, B]
        pts.append(np.asarray(self.layout.goal, dtype=np.float64))
        self._path = np.array(pts)

    @staticmethod
    def _check(state: np.ndarray) -> np.ndarray:
        """The position ``(x, y)`` of a state ``(x, y)`` or ``(x, y, v_x, v_y)`` (``observe_velocity``)."""
        s = np.asarray(state, dtype=np.float64)
        if s.shape not in ((2,), (4,)) or not np.all(np.isfinite(s)):
            raise ValueError(f"state must be a finite (x, y) or (x, y, v_x, v_y) of shape (2,) or (4,); got {s.shape}")
        return s[:2]


def _clip_norm(v: np.ndarray, max_norm: float) -> np.ndarray:
    n = float(np.hypot(*v))
    return v * (max_norm / n) if n > max_norm and n > 0 else v


def make_expert(task: Any, rng: np.random.Generator, **kw: Any) -> Any:
    """The expert of a task: a :class:`WaypointExpert` for a 2-D task name or :class:`Layout`, or, for a
    (wrapped) task env, the expert its registry row names (:mod:`bdi_ppl.envs.registry`: the waypoint
    expert for the 2-D tasks, the scripted insertion expert for metaworld, the UR5e tasks' experts).

    ``kw`` goes to that expert (for the 2-D tasks: :class:`WaypointExpert`'s ``route_choice``, ``route``,
    ``config`` or any :class:`ExpertConfig` field).
    """
    from bdi_ppl.envs.registry import make_expert as registry_make_expert
    from bdi_ppl.envs.registry import task_spec_of

    if isinstance(task, (str, Layout)):
        return WaypointExpert(get_layout(task), rng, **kw)
    if task_spec_of(task) is not None:
        return registry_make_expert(task, rng, **kw)
    if hasattr(task, "unwrapped") and hasattr(task.unwrapped, "layout"):
        return WaypointExpert(task.unwrapped.layout, rng, **kw)
    raise TypeError(f"task must be a task name, a Layout or a task env; got {type(task).__name__}")


def waypoint_expert(env: Any, rng: np.random.Generator, **kw: Any) -> WaypointExpert:
    """The 2-D tasks' registry expert factory: a :class:`WaypointExpert` on ``env``'s layout (which carries
    the env's ``task_options`` overrides)."""
    return WaypointExpert(env.unwrapped.layout, rng, **kw)


def near_aperture(name: str, states: np.ndarray) -> np.ndarray:
    """The 2-D tasks' registry ``near`` hook: the agent centre within 1 cm of an aperture (the speed-ratio
    margin of :func:`~bdi_ppl.envs.metrics.speed_ratio`)."""
    return get_layout(name).near_aperture(np.asarray(states, dtype=np.float64)[:, :2], margin=1.0)
