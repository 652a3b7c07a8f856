"""The task registry: one row per task, so that a study config can name any task (DESIGN.md "Tasks are
registry rows too") and ``study.py``, the loops and the methods never branch on it.

A row (:class:`TaskSpec`) holds

* ``name`` — the config's ``task`` value (``"wall_wide"``, ``"peg_insert_side"``, ``"ur5e_shaft_reach"``);
  its Gymnasium id is ``bdi_ppl/<name>-v0`` (a versioned name ``x_v1`` is ``bdi_ppl/x-v1``);
* ``env`` — the env factory as a ``"module:attr"`` entry point plus fixed ``env_kwargs``:
  :func:`make_task` calls it with ``env_kwargs`` updated by the caller's ``overrides`` (a study's
  ``task_options``); entry points are imported on first use, so ``import bdi_ppl.envs`` imports neither
  metaworld nor the UR5e model;
* ``expert`` — the expert factory ``"module:attr"``, called as ``factory(env, rng, **kw)`` (a study's
  ``[expert]`` table is ``kw``) by :func:`make_expert`; ``kw["subject"]`` names a simulated demonstrator
  (:mod:`~bdi_ppl.envs.subjects`) for any task's expert;
* ``pos_dims`` — the indices of the position coordinates within the state, for the thesis's speed
  ``f_v = ||s^pos_{t+1} − s^pos_t||²`` (section 3.5) that :func:`~bdi_ppl.envs.rollout.run_episode`
  records (:func:`position_dims`);
* ``layout`` — whether the task has a 2-D :class:`~bdi_ppl.envs.layouts.Layout` (``get_layout(name)``):
  figures and artifacts that draw or grid the 2-D task space apply only then;
* ``near`` — an optional metric hook ``"module:attr"``, ``near(name, states [N, Q]) -> bool [N]``: the states
  "near a clearance" (within the task's own margin) where a risk-sensitive demonstrator slows down, for
  the speed ratio (:func:`near_clearance`) and Figure 4.6's injected level near the narrow places;
* ``units`` — the length unit of states and actions (``"cm"`` for the 2-D tasks, ``"m"`` otherwise);
* ``route`` — an optional metric hook ``"module:attr"``, ``route(name, states [T, Q]) -> str``: which of the
  task's ways (e.g. which of two targets) one episode's states took, for ``paper_figures.routes`` on a task
  without a 2-D layout.

An env says which row it belongs to through ``env.unwrapped.task_name`` (the 2-D tasks: their
``layout.name``), so :func:`make_expert` and :func:`position_dims` work on any (wrapped) task env.

>>> spec = get_task("peg_insert_side")
>>> spec.env_id, spec.pos_dims, spec.layout
('bdi_ppl/peg_insert_side-v0', (0, 1, 2), False)
>>> get_task("wall_wide").pos_dims
(0, 1)
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["TaskSpec", "TASKS", "register_task", "get_task", "task_name_of", "task_spec_of", "make_task",
           "make_expert", "position_dims", "near_clearance", "gym_id"]


def gym_id(name: str) -> str:
    """``"aperture"`` → ``"bdi_ppl/aperture-v0"``; a versioned variant ``"aperture_v1"`` → ``"bdi_ppl/aperture-v1"``."""
    m = re.fullmatch(r"(.+)_v(\d+)", name)
    return f"bdi_ppl/{m.group(1)}-v{m.group(2)}" if m else f"bdi_ppl/{name}-v0"


def _resolve(entry_point: str) -> Callable[..., Any]:
    module, _, attr = entry_point.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class TaskSpec:
    """One task (see the module docstring)."""

    name: str
    env: str  # "module:attr" of the env factory (a class or a function)
    expert: str  # "module:attr" of factory(env, rng, **kw) -> Expert
    pos_dims: tuple[int, ...]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    layout: bool = False
    near: str | None = None  # "module:attr" of near(name, states [N, Q]) -> bool [N]
    units: str = "m"
    description: str = ""
    route: str | None = None  # "module:attr" of route(name, states [T, Q]) -> str

    def __post_init__(self) -> None:
        if not self.name or not re.fullmatch(r"[a-z0-9_]+", self.name):
            raise ValueError(f"name must be lower-case letters, digits and '_'; got {self.name!r}")
        for attr in ("env", "expert") + tuple(a for a in ("near", "route") if getattr(self, a) is not None):
            v = getattr(self, attr)
            if not isinstance(v, str) or ":" not in v:
                raise ValueError(f"{attr} must be a 'module:attr' entry point; got {v!r}")
        if not self.pos_dims or any(not isinstance(i, int) or i < 0 for i in self.pos_dims):
            raise ValueError(f"pos_dims must be a non-empty tuple of state indices >= 0; got {self.pos_dims!r}")

    @property
    def env_id(self) -> str:
        """The registered Gymnasium id."""
        return gym_id(self.name)

    def make_env(self, **overrides: Any) -> Any:
        """A fresh, unwrapped env: the factory with ``env_kwargs`` updated by ``overrides``."""
        return _resolve(self.env)(**{**self.env_kwargs, **overrides})

    def make_expert(self, env: Any, rng: np.random.Generator, **kw: Any) -> Any:
        """The task's expert for ``env`` (its own generator ``rng``; ``kw`` as the factory takes them).

        ``subject="subject_a"`` (:mod:`~bdi_ppl.envs.subjects`) makes it that simulated demonstrator: the expert
        is built with the other ``kw``, and its config's slow speed and κ are then scaled by the subject's
        multipliers (a throw-away build reads that config; ``rng`` is used only by the expert returned)."""
        subject = kw.pop("subject", None)
        factory = _resolve(self.expert)
        if subject is not None:
            from bdi_ppl.envs.subjects import subject_overrides

            base = factory(env, np.random.default_rng(0), **kw).config
            kw = {**kw, **subject_overrides(subject, base)}
        return factory(env, rng, **kw)

    def near_fn(self) -> Callable[[str, np.ndarray], np.ndarray] | None:
        """The ``near`` hook, or None."""
        return None if self.near is None else _resolve(self.near)

    def route_fn(self) -> Callable[[str, np.ndarray], str] | None:
        """The ``route`` hook, or None."""
        return None if self.route is None else _resolve(self.route)


#: every task, by name (insertion order: the 2-D tasks, metaworld, the UR5e tasks).
TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec, *, gym_register: bool = True) -> TaskSpec:
    """Add ``spec`` to :data:`TASKS` (a name may be registered once) and, unless told otherwise, register
    its Gymnasium id with the row's entry point and ``env_kwargs``."""
    if not isinstance(spec, TaskSpec):
        raise TypeError(f"spec must be a TaskSpec; got {type(spec).__name__}")
    if spec.name in TASKS and TASKS[spec.name] != spec:
        raise ValueError(f"task {spec.name!r} is already registered with another spec")
    TASKS[spec.name] = spec
    if gym_register:
        import gymnasium as gym

        if spec.env_id not in gym.registry:
            gym.register(id=spec.env_id, entry_point=spec.env, kwargs=dict(spec.env_kwargs))
    return spec


def get_task(name: str) -> TaskSpec:
    """The row of task ``name``; an unknown name raises a ``ValueError`` listing the known ones."""
    if name not in TASKS:
        raise ValueError(f"name must be a registered task, one of {list(TASKS)}; got {name!r}")
    return TASKS[name]


def task_name_of(env: Any) -> str | None:
    """The registry name of a (wrapped) task env: ``env.unwrapped.task_name``, else its 2-D
    ``layout.name``; None for an env of no registered task."""
    inner = getattr(env, "unwrapped", env)
    name = getattr(inner, "task_name", None)
    if name is None:
        name = getattr(getattr(inner, "layout", None), "name", None)
    return name if name in TASKS else None


def task_spec_of(env: Any) -> TaskSpec | None:
    """The row of a (wrapped) task env, or None (:func:`task_name_of`)."""
    name = task_name_of(env)
    return None if name is None else TASKS[name]


def make_task(name: str, **overrides: Any) -> Any:
    """A fresh task env (unwrapped: no Gymnasium checker/order wrappers; the env enforces its own time
    limit). ``overrides`` go to the env factory (the 2-D tasks: :class:`~bdi_ppl.envs.layouts.Layout`
    fields such as ``max_steps``; the UR5e tasks: their constructor's options); ``render_mode`` too.
    ``gym.make(get_task(name).env_id, **overrides)`` builds the same env wrapped."""
    return get_task(name).make_env(**overrides)


def make_expert(env: Any, rng: np.random.Generator, **kw: Any) -> Any:
    """The registered expert of a (wrapped) task env; ``kw`` go to the task's expert factory."""
    spec = task_spec_of(env)
    if spec is None:
        raise TypeError(f"env must be an env of a registered task ({list(TASKS)}); got {type(env).__name__}")
    return spec.make_expert(env, rng, **kw)


def position_dims(env: Any, default: tuple[int, ...] = (0, 1)) -> tuple[int, ...]:
    """The position coordinates of a (wrapped) task env's state (the row's ``pos_dims``); ``default`` for
    an env of no registered task."""
    spec = task_spec_of(env)
    return default if spec is None else spec.pos_dims


def near_clearance(name: str, states: np.ndarray) -> np.ndarray | None:
    """``near(states)`` of task ``name`` (bool ``[N]``), or None if the task has no ``near`` hook."""
    fn = get_task(name).near_fn()
    return None if fn is None else np.asarray(fn(name, np.asarray(states, dtype=np.float64)), dtype=bool)
