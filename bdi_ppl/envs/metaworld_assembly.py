"""Metaworld assembly (a ring onto a peg) as a package task, with a risk-sensitive scripted expert.

Metaworld 3.1.1's ``assembly-v3`` (``SawyerNutAssemblyEnvV3``): grasp a ring (a "round nut" with a handle) lying on
the table and put it over a peg — the same skill as the thesis's ring threading (section 3.6) — behind the same
contract as the side peg insertion (:mod:`~bdi_ppl.envs.metaworld_insertion`;
:class:`~bdi_ppl.envs.metaworld_base.MetaworldTaskEnv`: noise modes, task streams, ends, replay, float64 4-D
action). Units are **metres** and **environment steps**.

**State** (float64 ``[13]``; positions first):

* ``0:3`` hand xyz; ``3`` gripper opening 0 (closed) … 1 (open), metaworld's normalised finger distance;
* ``4:7`` the ring's handle xyz (metaworld's ``RoundNut-8`` site, its observation's object position);
* ``7:10`` the ring's centre xyz (the ``RoundNut`` site; the handle is 13 cm from it);
* ``10:13`` the peg's top centre xyz (metaworld's target; its ``pegTop`` *site* is drawn 5 cm too high, since
  metaworld sets the site's position relative to the peg body to the target's world position, but the target
  is the peg body's top).

**Geometry** (metaworld's XML): the peg is a cylinder of radius 2 cm, 10 cm tall (top at z = 0.1); the ring's
collision shape is 8 tangential capsules of radius 1.9 cm, 4.8 cm (on its axes) and 5.1 cm (diagonal) from its
centre, so its hole's smallest radius is 2.9 cm: **9 mm** radial clearance to the peg (about 1.2 cm diagonally).

**Tasks**: metaworld's reset range — the ring's start fixed at (0, 0.6, 0.02), the peg top at x ∈ [−0.1, 0.1],
y ∈ [0.75, 0.85], z = 0.1; ``"none"`` is metaworld's default (peg top at (0.1, 0.8, 0.1)). The ``assembly_v1``
task (``ring_range="random"``, :data:`RANDOM_RING_RANGE`) also draws the ring's start, x ∈ [−0.05, 0.05],
y ∈ [0.55, 0.65]: 3.5.2's ring "with the random initial positions" (the thesis's simulation randomises the ring and
the robot; metaworld's hand start stays fixed). Metaworld's scripted path rises while it moves over to the peg, so
a wider range (±10 cm in x) lets the ring sweep into the peg's side on long moves (2 of 30 expert episodes
collided; ±5 cm: 0 of 30).

**Ends**: ``"success"`` — metaworld's ``info["success"]`` (the ring's centre within 2 cm of the peg's axis and below
its top: the ring is around the peg); ``"collision"`` — a contact of the peg with anything (the ring's rim
landing on its top or bumping its side, the gripper hitting it; the peg is fixed to the world, so only moving
parts can touch it), checked after every environment step (terminated, reward −1): the contact-based failure the
ring-threading task counts; ``"out_of_bounds"`` — the ring's handle leaves the workspace box or the physics
becomes non-finite; ``"timeout"`` — ``max_steps`` (truncated).

>>> env = MetaworldAssemblyEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, info["termination"]
((13,), None)
>>> expert = AssemblyExpert(np.random.default_rng(0)); expert.reset(obs)
>>> expert.act(obs).shape, expert.would_intervene(obs)
((4,), False)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from metaworld.envs import SawyerNutAssemblyEnvV3
from metaworld.policies import SawyerAssemblyV3Policy

from bdi_ppl.envs.metaworld_base import TERMINATIONS as _BASE_TERMINATIONS
from bdi_ppl.envs.metaworld_base import MetaworldTaskEnv
from bdi_ppl.envs.metaworld_insertion import (
    PEG_WORKSPACE,
    InsertionExpert,
    InsertionExpertConfig,
    build_scripted_expert,
)

__all__ = ["AssemblyExpert", "AssemblyExpertConfig", "DEFAULT_CLEARANCE", "MetaworldAssemblyEnv",
           "NARROW_PEG_RADIUS", "NOMINAL_TASK", "PEG_RADIUS",
           "POS_DIMS", "RANDOM_RING_RANGE", "RING_INNER_RADIUS", "STATE_DIM", "STATE_LAYOUT", "TASK_NAME",
           "TERMINATIONS",
           "full_observation_from_state", "make_assembly_expert", "near_peg", "ring_offset"]

TASK_NAME = "assembly"  # the registry's name: bdi_ppl/assembly-v0
METAWORLD_ENV_NAME = "assembly-v3"
TERMINATIONS = _BASE_TERMINATIONS + ("collision",)
STATE_DIM = 13
STATE_LAYOUT: dict[str, tuple[int, ...]] = {"hand": (0, 1, 2), "gripper": (3,), "handle": (4, 5, 6),
                                            "ring": (7, 8, 9), "peg_top": (10, 11, 12)}
POS_DIMS = STATE_LAYOUT["hand"]
#: metaworld's default task: the ring at its start, the peg top at (0.1, 0.8, 0.1) (m)
NOMINAL_TASK = np.array([0.0, 0.6, 0.02, 0.1, 0.8, 0.1])
PEG_RADIUS = 0.02
RING_INNER_RADIUS = 0.048 - 0.019  # the on-axis capsules' distance minus their radius: 9 mm clearance to the peg
#: metaworld's radial clearance between the ring's hole and its peg (m): 9 mm
DEFAULT_CLEARANCE = RING_INNER_RADIUS - PEG_RADIUS
#: ``assembly_v2``'s peg radius (m): 4 mm radial clearance, the narrowest at which the expert keeps a margin to the
#: 300-step limit (docs/tasks/, "assembly_v2"; the thesis's ring threading has 2 mm, 3.6)
NARROW_PEG_RADIUS = 0.025
#: ``assembly_v1``'s ring start (m): metaworld's (0, 0.6, 0.02) ± 5 cm in x and y (module docstring)
RANDOM_RING_RANGE = (np.array([-0.05, 0.55, 0.02]), np.array([0.05, 0.65, 0.02]))


def _check_state(state: Any, name: str = "state") -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    if s.shape[-1:] != (STATE_DIM,) or not np.all(np.isfinite(s)):
        raise ValueError(f"{name} must be a finite [..., {STATE_DIM}] array; got shape {s.shape}")
    return s


def ring_offset(state: np.ndarray) -> np.ndarray:
    """The ring's centre minus the peg's top centre (m), from states ``[..., 13]``."""
    s = _check_state(state)
    return s[..., 7:10] - s[..., 10:13]


def full_observation_from_state(state: np.ndarray) -> np.ndarray:
    """A 39-D metaworld observation carrying the state's hand, gripper, handle and peg top (the only fields
    ``SawyerAssemblyV3Policy`` reads; quaternion and previous frame are zero)."""
    s = _check_state(state)
    if s.ndim != 1:
        raise ValueError(f"state must be a single state [{STATE_DIM}]; got shape {s.shape}")
    full = np.zeros(39)
    full[0:7], full[36:39] = s[0:7], s[10:13]
    return full


class MetaworldAssemblyEnv(MetaworldTaskEnv):
    """Metaworld's ``assembly-v3`` behind the package's contract (module docstring).

    :param max_steps: episode length limit (steps).
    :param render_mode: ``None`` or ``"rgb_array"`` (MuJoCo offscreen; set ``MUJOCO_GL=egl``).
    :param camera_name: metaworld camera for rendering; None: ``render_camera`` (``"corner4"``).
    :param render_width: image width (pixels).
    :param render_height: image height (pixels).
    :param ring_range: ``(low xyz, high xyz)`` (m) of the ring's start for the train and test tasks, or
        ``"random"`` for :data:`RANDOM_RING_RANGE` (the ``assembly_v1`` task's; module docstring); None:
        metaworld's fixed (0, 0.6, 0.02).
    :param peg_radius: the peg's radius (m), ``0.01 ≤ r < RING_INNER_RADIUS`` (2.9 cm); None: metaworld's 2 cm (9 mm
        radial clearance). The compiled model's cylinder is resized (its collision size and bounds, and so its
        contacts and rendering); :attr:`clearance` is the radial clearance left. ``assembly_v2`` uses
        :data:`NARROW_PEG_RADIUS` (4 mm).
    """

    task_name = TASK_NAME
    metaworld_cls = SawyerNutAssemblyEnvV3
    metaworld_name = METAWORLD_ENV_NAME
    nominal_task = NOMINAL_TASK
    object_workspace = PEG_WORKSPACE
    terminations = TERMINATIONS

    def __init__(self, max_steps: int = 300, render_mode: str | None = None,
                 camera_name: str | None = None, render_width: int = 480, render_height: int = 480,
                 ring_range: tuple[Any, Any] | str | None = None, peg_radius: float | None = None) -> None:
        if peg_radius is not None and (isinstance(peg_radius, bool) or not isinstance(peg_radius, (int, float))
                                       or not 0.01 <= peg_radius < RING_INNER_RADIUS):
            raise ValueError(f"peg_radius must be a number in [0.01, {RING_INNER_RADIUS:.3f}) m (the ring's hole); "
                             f"got {peg_radius!r}")
        if isinstance(ring_range, str):
            if ring_range != "random":
                raise ValueError(f"ring_range must be None, 'random' or (low xyz, high xyz); got {ring_range!r}")
            ring_range = RANDOM_RING_RANGE
        super().__init__(max_steps=max_steps, render_mode=render_mode, camera_name=camera_name,
                         render_width=render_width, render_height=render_height, object_range=ring_range)
        m = self._mw.model
        self._peg_geoms = np.flatnonzero(m.geom_bodyid == m.body("peg").id)
        self.peg_radius = PEG_RADIUS if peg_radius is None else float(peg_radius)
        if peg_radius is not None:
            for g in self._peg_geoms:  # metaworld's peg: one cylinder (radius, half-height)
                if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_CYLINDER:
                    raise RuntimeError(f"metaworld's peg geom {g} is not a cylinder; cannot resize it")
                m.geom_size[g, 0] = self.peg_radius
                m.geom_rbound[g] = float(np.hypot(self.peg_radius, m.geom_size[g, 1]))
                m.geom_aabb[g, 3:5] = self.peg_radius
            mujoco.mj_forward(m, self._mw.data)

    @property
    def clearance(self) -> float:
        """The radial clearance (m) between the ring's hole (:data:`RING_INNER_RADIUS`) and the peg."""
        return RING_INNER_RADIUS - self.peg_radius

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Hand box, opening 0…1, the handle and the ring in the object box, the peg's top in metaworld's goal box;
        the goal box has one height (the peg top's z, 0.1 m: ``low == high``, a degenerate bound gymnasium warns
        of), so that coordinate gets the object box's range, as the handle's and the ring's."""
        hand, goal = self._mw._HAND_SPACE, self._mw.goal_space
        lo, hi = self._object_box()
        g_lo, g_hi = np.array(goal.low, dtype=np.float64), np.array(goal.high, dtype=np.float64)
        flat = g_lo == g_hi
        g_lo[flat], g_hi[flat] = lo[flat], hi[flat]
        return np.r_[hand.low, 0.0, lo, lo, g_lo], np.r_[hand.high, 1.0, hi, hi, g_hi]

    def _compact(self) -> np.ndarray:
        f, box = self._full, self._object_box()
        ring = self._mw.data.site("RoundNut").xpos
        return np.r_[f[0:3], np.clip(f[3], 0.0, 1.0), np.clip(f[4:7], *box), np.clip(ring, *box),
                     f[36:39]].astype(np.float64)

    def _task_termination(self) -> str | None:
        return "collision" if self.peg_contact() is not None else None

    def peg_contact(self) -> str | None:
        """The name (or ``"geom <id>"``) of the first geom touching the peg now, or None."""
        d, m = self._mw.data, self._mw.model
        if d.ncon == 0:
            return None
        geom = d.contact.geom[:d.ncon]
        hit = np.isin(geom, self._peg_geoms)
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size == 0:
            return None
        g1, g2 = geom[rows[0]]
        other = int(g2 if g1 in self._peg_geoms else g1)
        return m.geom(other).name or f"geom {other} (body {m.body(m.geom_bodyid[other]).name})"

    def _info(self) -> dict[str, Any]:
        info = super()._info()
        info["contact"] = self.peg_contact() if self._termination == "collision" else None
        return info


@dataclass(frozen=True)
class AssemblyExpertConfig(InsertionExpertConfig):
    """Parameters of an :class:`AssemblyExpert` (m): the distances are the ring centre's to the peg's top centre."""

    slow_radius: float = 0.03
    fast_radius: float = 0.10
    intervene_radius: float = 0.05  # would_intervene: ring–peg-top distance (m) counted as "near the peg"
    align_tol: float = 0.006  # would_intervene: tolerated xy offset (m) of the ring from the peg axis (of 9 mm)
    capture_radius: float = 0.02  # ring–peg-axis distance (m) below which the expert aligns the ring itself
    capture_depth: float = 0.02  # … while the ring's centre is above (peg top − this), m
    lifted_z: float = 0.04  # … and the ring is lifted off the table (its centre above this height, m)
    lateral_gain: float = 10.0  # action units per m of the ring's lateral offset (1 unit = 1 cm per step)
    lateral_max: float = 0.3  # cap of the lateral correction (action units)
    descent_tol: float = 0.004  # lateral offset (m) at which the descent stops (of the 9 mm clearance)


class AssemblyExpert(InsertionExpert):
    """Metaworld's scripted ``SawyerAssemblyV3Policy`` made risk-sensitive, as :class:`InsertionExpert` does with
    the side peg policy; implements ``Expert``.

    .. math::
        u = f(d)\\,\\mathrm{clip}(π_{mw}(s)_{xyz}, ±1), \\qquad
        a_{xyz} = \\mathrm{clip}(u + ε, ±1), \\quad ε \\sim \\mathcal N(0, (κ\\|u\\|)^2 I_3),

    ``d`` the distance (m) from the ring's centre to the peg's top centre,
    ``f(d) = slow_factor + (1 − slow_factor)·smoothstep((d − slow_radius)/(fast_radius − slow_radius))`` (0.2 …
    1 between 3 and 10 cm), κ = ``noise_scale``; the gripper effort is the scripted one, noise-free. The scripted
    policy reads hand, gripper, handle and peg top, so the expert rebuilds its input from the state.

    **Over the peg** (the ring lifted, its centre within ``capture_radius`` = 2 cm of the peg's axis and above
    ``capture_depth`` below its top) the expert aligns the ring by the ring's own position instead of metaworld's
    fixed hand offset (which leaves the ring ≈ 1 cm off the axis, more than the 9 mm clearance, and a noisy
    demonstrator then lands it on the peg's rim), and lowers it only while aligned, like the UR5e experts:

    .. math::
        u_{xy} = \\mathrm{clip}(−k_{lat}\\, o_{xy}, ±u_{lat}), \\qquad
        u_z = −f(d)\\,\\max(0, 1 − \\|o_{xy}\\|/e_{tol}),

    ``o`` the ring's centre minus the peg's top centre, ``k_lat`` = 10 action units per m (1 unit = 1 cm per step),
    ``u_lat`` = 0.3, ``e_tol`` = 4 mm.

    **HG-DAgger oracle**: take over iff the ring is within ``intervene_radius`` (5 cm) of the peg's top and more
    than ``align_tol`` (6 mm, of the 9 mm clearance) off its axis.

    :param rng: the expert's own generator (motor noise only).
    :param config: an :class:`AssemblyExpertConfig` (defaults if None).
    """

    config_class = AssemblyExpertConfig
    lateral_dims = (0, 1)

    def _make_policy(self) -> Any:
        return SawyerAssemblyV3Policy()

    def full_observation(self, state: np.ndarray) -> np.ndarray:
        return full_observation_from_state(state)

    def target_offset(self, state: np.ndarray) -> np.ndarray:
        """The ring's centre minus the peg's top centre (m)."""
        return ring_offset(state)

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noise-free risk-sensitive action ``(u, gripper)`` [4]: the scaled scripted action, except over the
        peg (class docstring), where the ring is aligned by its own position and lowered only while aligned."""
        a = super().nominal_action(state)
        off, c = ring_offset(state), self.config
        e = float(np.linalg.norm(off[:2]))
        if e < c.capture_radius and off[2] > -c.capture_depth and state[9] > c.lifted_z:
            a[:2] = np.clip(-c.lateral_gain * off[:2], -c.lateral_max, c.lateral_max)
            a[2] = -self.speed_factor(state) * max(0.0, 1.0 - e / c.descent_tol)
        return a


def make_assembly_expert(env: Any, rng: np.random.Generator, config: AssemblyExpertConfig | None = None,
                         **overrides: Any) -> AssemblyExpert:
    """The registry's expert factory: an :class:`AssemblyExpert` (reads the state alone); ``overrides`` are
    :class:`AssemblyExpertConfig` fields.

    The two tolerances that are fractions of the clearance — ``descent_tol`` (4 of metaworld's 9 mm) and
    ``align_tol`` (6 of 9) — scale with the env's :attr:`~MetaworldAssemblyEnv.clearance` (on a narrower peg the
    expert lowers the ring only when it is closer to the axis), unless ``config`` or an override gives them; at
    metaworld's peg they are the defaults exactly."""
    scale = float(getattr(getattr(env, "unwrapped", env), "clearance", DEFAULT_CLEARANCE)) / DEFAULT_CLEARANCE
    if config is None and scale != 1.0:
        base = AssemblyExpertConfig()
        overrides = {"descent_tol": base.descent_tol * scale, "align_tol": base.align_tol * scale, **overrides}
    return build_scripted_expert(AssemblyExpert, rng, config, overrides)


def near_peg(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the ring's centre within the default expert's ``slow_radius`` (3 cm) of the
    peg's top centre, where it moves at its slowest."""
    return np.linalg.norm(ring_offset(states), axis=-1) < AssemblyExpertConfig().slow_radius
