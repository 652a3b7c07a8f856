"""Metaworld side peg insertion as a package task, with a risk-sensitive scripted expert.

A stand-in for the thesis's shaft-insertion task (section 4.5.3; a shaft into a hole with little
clearance) built on metaworld 3.1.1's ``peg-insert-side-v3``. Units are **metres** and
**environment steps** (metaworld's own; one step = 5 MuJoCo substeps of 2.5 ms).

**State** (observation, float64 ``[10]``; positions first so that the thesis's speed
``f_v = ||s^pos_{t+1} − s^pos_t||²`` of section 3.5 is ``position_speed(..., pos_dims=POS_DIMS)``):

* ``0:3`` hand (end-effector) xyz, m;
* ``3`` gripper opening, 0 (closed) … 1 (open), metaworld's normalised finger distance;
* ``4:7`` peg xyz, m (metaworld's ``pegGrasp`` site; the peg tip is ``PEG_HEAD_OFFSET`` from it);
* ``7:10`` hole / goal xyz, m (metaworld's target, 6.6 cm inside the hole's mouth, ``HOLE_MOUTH_OFFSET``).

**Action** ``[4]``: metaworld's action in its Box ``[−1, 1]⁴`` — xyz hand displacement in units of
``action_scale`` = 1 cm per step, and gripper effort (−1 open, +1 close). Float64 here (the package's
dtype); it is clipped to the Box and cast to float32 for metaworld.

**Tasks.** Metaworld randomises the peg start and the box (hole) position per *task* (its
``rand_vec``: peg xyz, box xyz). ``reset(options={"noise": ...})``: ``"none"`` uses the fixed
``NOMINAL_TASK``; ``"train"`` (default) / ``"test"`` draw a task uniformly from metaworld's reset
range, from two disjoint child streams ``SeedSequence(seed).spawn(2)`` (train = child 0, test =
child 1) that are re-created whenever ``reset`` gets a ``seed``, so train and test tasks never share
draws and the same seed gives the same task sequence. Metaworld's global-``np.random`` task sampling
(``MT1``) is not used; tasks are installed with ``env.set_task`` exactly as ``MT1`` encodes them.

**Ends.** ``"success"`` — metaworld's ``info["success"]`` (the peg tip within 7 cm of the target
in the scaled norm of ``compute_reward``, i.e. the tip at the hole's mouth); ``"out_of_bounds"`` —
the peg leaves ``PEG_WORKSPACE`` (falls off the table) or the physics becomes non-finite; both set
``terminated``. ``"timeout"`` — ``max_steps`` steps (``truncated``). ``info["termination"]`` is one
of these or None, ``info["is_success"]`` a bool; the reward is metaworld's (v2, 0…10).

**Replay** (DESIGN.md §8): ``get_state()`` returns the task, MuJoCo's full integration state
(``mj_getState(..., mjSTATE_INTEGRATION)``: qpos, qvel, warm-start, controls, mocap pose, …), the
frame-stacking buffer and the step count; ``reset_to(state)`` reinstalls the task, resets, and
restores them. Replays from one saved state are bit-identical (any env instance, any number of times)
and match the *original* continuation to ~1e-14 m, not bit-for-bit (solver internals not in the state).

>>> env = MetaworldInsertionEnv()
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.shape, info["termination"]
((10,), None)
>>> expert = InsertionExpert(np.random.default_rng(0)); expert.reset(obs)
>>> expert.act(obs).shape, expert.would_intervene(obs)
((4,), False)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from metaworld.envs import SawyerPegInsertionSideEnvV3
from metaworld.policies import SawyerPegInsertionSideV3Policy

from bdi_ppl.envs.metaworld_base import NOISE_MODES, TERMINATIONS, MetaworldTaskEnv

__all__ = ["ENV_ID", "InsertionExpert", "InsertionExpertConfig", "MetaworldInsertionEnv", "NOISE_MODES",
           "NOMINAL_TASK", "PEG_HEAD_OFFSET", "POS_DIMS", "STATE_DIM", "STATE_LAYOUT", "TASK_NAME", "TERMINATIONS",
           "build_scripted_expert", "full_observation_from_state", "hole_mouth", "make_insertion_expert", "near_mouth",
           "peg_head"]

ENV_ID = "bdi_ppl/peg_insert_side-v0"
TASK_NAME = "peg_insert_side"  # the task registry's name (bdi_ppl.envs.registry)
METAWORLD_ENV_NAME = "peg-insert-side-v3"
STATE_DIM = 10
STATE_LAYOUT: dict[str, tuple[int, ...]] = {"hand": (0, 1, 2), "gripper": (3,), "peg": (4, 5, 6), "hole": (7, 8, 9)}
POS_DIMS = STATE_LAYOUT["hand"]
#: metaworld's default task: peg at its XML start, box at (-0.3, 0.6, 0) (m).
NOMINAL_TASK = np.array([0.0, 0.6, 0.02, -0.3, 0.6, 0.0])
#: peg tip (``pegHead`` site) minus the ``pegGrasp`` site in the peg's frame (m); exact while the peg is level.
PEG_HEAD_OFFSET = np.array([-0.13, 0.0, -0.01])
#: hole mouth (the box's ``hole`` site) minus metaworld's target (m): the box is rotated 90° about z.
HOLE_MOUTH_OFFSET = np.array([0.066, 0.0, 0.0])
#: the peg must stay in this box (m), else ``"out_of_bounds"``.
PEG_WORKSPACE = (np.array([-0.6, 0.3, -0.05]), np.array([0.6, 1.1, 0.6]))


def _check_state(state: Any, name: str = "state") -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    if s.shape[-1:] != (STATE_DIM,) or not np.all(np.isfinite(s)):
        raise ValueError(f"{name} must be a finite [..., {STATE_DIM}] array; got shape {s.shape}")
    return s


def peg_head(state: np.ndarray) -> np.ndarray:
    """The peg tip's xyz (m) from a state ``[..., 10]`` (peg + ``PEG_HEAD_OFFSET``)."""
    return _check_state(state)[..., 4:7] + PEG_HEAD_OFFSET


def hole_mouth(state: np.ndarray) -> np.ndarray:
    """The hole mouth's xyz (m) from a state ``[..., 10]``; the peg enters along −x."""
    return _check_state(state)[..., 7:10] + HOLE_MOUTH_OFFSET


def full_observation_from_state(state: np.ndarray) -> np.ndarray:
    """A 39-D metaworld observation carrying the state's hand, gripper, peg and goal (the only fields
    ``SawyerPegInsertionSideV3Policy`` reads; peg quaternion and previous frame are zero)."""
    s = _check_state(state)
    if s.ndim != 1:
        raise ValueError(f"state must be a single state [{STATE_DIM}]; got shape {s.shape}")
    full = np.zeros(39)
    full[0:7], full[36:39] = s[0:7], s[7:10]
    return full


class MetaworldInsertionEnv(MetaworldTaskEnv):
    """Metaworld's ``peg-insert-side-v3`` behind the package's contract (see the module docstring and
    :class:`~bdi_ppl.envs.metaworld_base.MetaworldTaskEnv`): compact 10-D state, float64 4-D action, the
    package's noise modes, terminations and replay.

    :param max_steps: episode length limit (steps); the default expert needs ≤ 196 (median ≈ 90) on
        200 seeded tasks.
    :param render_mode: ``None`` or ``"rgb_array"`` (MuJoCo offscreen; set ``MUJOCO_GL=egl``).
    :param camera_name: metaworld camera for rendering; None: ``render_camera`` (``"corner4"``).
    :param render_width: image width (pixels).
    :param render_height: image height (pixels).
    """

    task_name = TASK_NAME
    metaworld_cls = SawyerPegInsertionSideEnvV3
    metaworld_name = METAWORLD_ENV_NAME
    nominal_task = NOMINAL_TASK
    object_workspace = PEG_WORKSPACE


@dataclass(frozen=True)
class InsertionExpertConfig:
    """Parameters of an :class:`InsertionExpert` (m, steps)."""

    slow_factor: float = 0.2  # speed factor at the hole mouth (fraction of the scripted speed)
    slow_radius: float = 0.03  # tip–mouth distance (m) below which the factor is slow_factor
    fast_radius: float = 0.10  # tip–mouth distance (m) above which the factor is 1
    noise_scale: float = 0.1  # κ: motor-noise std per unit commanded xyz speed (signal-dependent noise)
    intervene_radius: float = 0.05  # would_intervene: tip–mouth distance (m) counted as "near the hole"
    align_tol: float = 0.015  # would_intervene: tolerated yz offset (m) of the tip from the hole axis

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{f.name} must be a finite number >= 0; got {v!r}")
        if not 0 < self.slow_factor <= 1:
            raise ValueError(f"slow_factor must be in (0, 1]; got {self.slow_factor}")
        if self.fast_radius <= self.slow_radius:
            raise ValueError(f"fast_radius ({self.fast_radius}) must exceed slow_radius ({self.slow_radius})")


class _RobustPegPolicy(SawyerPegInsertionSideV3Policy):
    """Metaworld 3.1.1's scripted peg policy (hover over the peg, descend, lift to 40 cm in front of
    the hole, insert) with two knife-edge thresholds fixed: (1) "peg in hand" is ``|hand_z − peg_z|
    ≤ 3 cm``, not 2.5 cm (the hand stops at z = 5 cm and a lying peg sits at ≈ 2.5 cm, so the original
    can press down forever on a peg it holds); (2) the pre-insertion alignment check uses the *hand*
    height, not the peg's, against the 16 cm target (the held peg hangs ≈ 3 cm lower, so the original
    dithers between retreat and insert). With the default config: 100/100 seeded train and 100/100
    test tasks succeed, against 86/100 and 91/100 with metaworld's thresholds."""

    @staticmethod
    def _desired_pos(o_d: dict[str, np.ndarray]) -> np.ndarray:
        hand, peg = o_d["hand_pos"], o_d["peg_pos"]
        pre_hole = np.array([-0.35, o_d["goal_pos"][1], 0.16])  # as metaworld: x overshoots on purpose
        if np.linalg.norm(hand[:2] - peg[:2]) > 0.04:
            return peg + np.array([0.0, 0.0, 0.3])
        if abs(hand[2] - peg[2]) > 0.03:
            return peg
        if np.hypot(peg[1] - pre_hole[1], hand[2] - pre_hole[2]) > 0.03:
            return pre_hole + np.array([0.4, 0.0, 0.0])
        return pre_hole


class InsertionExpert:
    """Metaworld's scripted ``SawyerPegInsertionSideV3Policy`` (two thresholds fixed, see
    ``_RobustPegPolicy``) made risk-sensitive; implements ``Expert``.

    Speed–accuracy trade-off (section 3.3) and signal-dependent motor noise (section 3.4.1, [33]):

    .. math::
        u = f(d)\\,\\mathrm{clip}(π_{mw}(s)_{xyz}, ±1), \\qquad
        a_{xyz} = \\mathrm{clip}(u + ε, ±1), \\quad ε \\sim \\mathcal N(0, (κ\\|u\\|)^2 I_3),

    where ``d`` is the distance (m) from the peg tip (``peg_head``) to the hole mouth (``hole_mouth``),
    ``f(d) = slow_factor + (1 − slow_factor)·smoothstep((d − slow_radius)/(fast_radius − slow_radius))``
    and ``κ = noise_scale``; the gripper effort is the scripted one, noise-free. The scripted policy
    reads only hand, gripper, peg and goal, so the expert rebuilds its 39-D input from the 10-D state
    (``full_observation_from_state``): it needs no env and can label any state (DAgger relabelling).

    **HG-DAgger oracle** (``would_intervene``): take over iff the tip is within ``intervene_radius``
    of the mouth *and* its yz offset from the hole axis exceeds ``align_tol`` (the 3 cm peg has 1.5 cm
    clearance in the 6 cm hole).

    :param rng: the expert's own generator (motor noise only).
    :param config: an :class:`InsertionExpertConfig` (defaults if None).
    """

    config_class: type = InsertionExpertConfig
    #: the coordinates of :meth:`target_offset` across the insertion axis (the side hole's axis is x)
    lateral_dims: tuple[int, ...] = (1, 2)

    def __init__(self, rng: np.random.Generator, config: InsertionExpertConfig | None = None) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        if config is not None and not isinstance(config, self.config_class):
            raise TypeError(f"config must be an {self.config_class.__name__}; got {type(config).__name__}")
        self.rng = rng
        self.config = config or self.config_class()
        self._policy = self._make_policy()

    # ------------------------------------------------------------------ the task's hooks
    def _make_policy(self) -> Any:
        return _RobustPegPolicy()

    def full_observation(self, state: np.ndarray) -> np.ndarray:
        """The scripted policy's 39-D input rebuilt from ``state``."""
        return full_observation_from_state(state)

    def target_offset(self, state: np.ndarray) -> np.ndarray:
        """The part to insert minus its target (m): the peg tip minus the hole mouth."""
        return peg_head(state) - hole_mouth(state)

    # ------------------------------------------------------------------ Expert protocol
    def reset(self, state: np.ndarray) -> None:
        """Start an episode (the scripted policy is stateless; only validates ``state``)."""
        self.target_offset(state)

    def mouth_distance(self, state: np.ndarray) -> float:
        """Distance (m) from the part to insert to its target (here: the peg tip to the hole mouth)."""
        return float(np.linalg.norm(self.target_offset(state)))

    def speed_factor(self, state: np.ndarray) -> float:
        """``f(d)`` in ``[slow_factor, 1]`` (see the class docstring)."""
        c = self.config
        x = min(max((self.mouth_distance(state) - c.slow_radius) / (c.fast_radius - c.slow_radius), 0.0), 1.0)
        return c.slow_factor + (1.0 - c.slow_factor) * x * x * (3.0 - 2.0 * x)

    def nominal_action(self, state: np.ndarray) -> np.ndarray:
        """The noise-free risk-sensitive action ``(u, gripper)`` [4]."""
        full = self.full_observation(state)
        with warnings.catch_warnings():  # metaworld warns when its P gain saturates; it is clipped here
            warnings.simplefilter("ignore", UserWarning)
            raw = np.asarray(self._policy.get_action(full), dtype=np.float64)
        u = self.speed_factor(state) * np.clip(raw[:3], -1.0, 1.0)
        return np.r_[u, np.clip(raw[3], -1.0, 1.0)]

    def act(self, state: np.ndarray) -> np.ndarray:
        """The intended action ``a*`` [4] (float64, inside the env's action Box)."""
        a = self.nominal_action(state)
        std = self.config.noise_scale * float(np.linalg.norm(a[:3]))
        if std > 0:
            a[:3] = np.clip(a[:3] + self.rng.normal(0.0, std, size=3), -1.0, 1.0)
        return a

    def misalignment(self, state: np.ndarray) -> float:
        """Offset (m) across the insertion axis (here: the peg tip's yz offset from the hole axis)."""
        return float(np.linalg.norm(self.target_offset(state)[list(self.lateral_dims)]))

    def would_intervene(self, state: np.ndarray) -> bool:
        """True iff the tip is near the mouth and misaligned (class docstring)."""
        c = self.config
        return self.mouth_distance(state) < c.intervene_radius and self.misalignment(state) > c.align_tol


def make_insertion_expert(env: Any, rng: np.random.Generator, config: InsertionExpertConfig | None = None,
                          **overrides: Any) -> InsertionExpert:
    """The registry's expert factory: an :class:`InsertionExpert` (the env is not needed: the expert
    reads the state alone); ``overrides`` are :class:`InsertionExpertConfig` fields."""
    return build_scripted_expert(InsertionExpert, rng, config, overrides)


def build_scripted_expert(cls: type, rng: np.random.Generator, config: Any, overrides: dict[str, Any]) -> Any:
    """``cls(rng, config with overrides)`` for an :class:`InsertionExpert` (sub)class; an unknown override raises
    a ``ValueError`` naming it and the known fields of ``cls.config_class``."""
    from dataclasses import replace

    known = [f.name for f in fields(cls.config_class)]
    if bad := sorted(set(overrides) - set(known)):
        raise ValueError(f"unknown expert option(s) {bad}; known: {known}")
    if config is not None and not isinstance(config, cls.config_class):
        raise TypeError(f"config must be an {cls.config_class.__name__}; got {type(config).__name__}")
    cfg = config or cls.config_class()
    return cls(rng, replace(cfg, **overrides) if overrides else cfg)


def near_mouth(name: str, states: np.ndarray) -> np.ndarray:
    """The registry's ``near`` hook: the peg tip within the default expert's ``slow_radius`` (3 cm) of the
    hole mouth, where it moves at its slowest."""
    s = _check_state(states)
    return np.linalg.norm(peg_head(s) - hole_mouth(s), axis=-1) < InsertionExpertConfig().slow_radius
