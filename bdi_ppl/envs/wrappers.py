"""Wrappers for data collection: disturbance injection (section 2.3) and the intervention
meta-policy of (2.5).

Both record in ``info`` the intended expert action ``info["label"]`` (what the learner imitates)
and ``info["executed_action"]`` (what was sent to the task), which
:func:`bdi_ppl.envs.rollout.run_episode` turns into a :class:`~bdi_ppl.data.Demonstrations`.

>>> import numpy as np
>>> from bdi_ppl.envs import make_task
>>> env = DisturbanceInjection(make_task("aperture"), 0.0, np.random.default_rng(0))
>>> _ = env.reset(seed=0)
>>> _, _, _, _, info = env.step(np.array([0.5, 0.0]))
>>> info["label"].tolist(), info["executed_action"].tolist(), info["disturbance"].tolist()
([0.5, 0.0], [0.5, 0.0], [0.0, 0.0])
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from bdi_ppl.protocols import Expert, Gate, Policy

__all__ = ["DisturbanceInjection", "Intervention", "VarianceLike"]

VarianceLike = Callable[[np.ndarray], Any] | float | np.ndarray | Any


class DisturbanceInjection(gym.Wrapper):
    """Execute ``a* + ε`` with ``ε ~ N(0, diag σ²(s))`` (section 2.3; the disturbance of (4.1)–(4.2)).

    :param env: the task env.
    :param variance_fn: the per-dimension variance ``σ²(s)`` (cm²/step²): a callable
        ``state [Q] -> [D]`` (or scalar), an object with ``variance(states [N, Q]) -> [N, D]`` (a
        :class:`~bdi_ppl.protocols.DisturbanceModel`), or a constant float / ``[D]`` array.
    :param rng: the generator the disturbance is drawn from.

    ``step(a_star)`` records ``info["label"] = a*``, ``info["executed_action"] = a* + ε``,
    ``info["disturbance"] = ε`` (computed as executed − label, so that identity is exact in
    floating point; zero variance gives ε = 0 exactly) and ``info["disturbance_variance"] = σ²(s)``, where ``s`` is the
    state the action was taken in. The task env clips what it applies to its action bounds
    (``info["applied_action"]``); ``executed_action`` is recorded before that clip.
    """

    def __init__(self, env: gym.Env, variance_fn: VarianceLike, rng: np.random.Generator) -> None:
        super().__init__(env)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        self._dim = int(np.prod(env.action_space.shape))
        if not callable(variance_fn) and not callable(getattr(variance_fn, "variance", None)):
            self._check_variance(variance_fn)  # constants are validated up front
        self.variance_fn, self.rng = variance_fn, rng
        self._state: np.ndarray | None = None

    def variance(self, state: np.ndarray) -> np.ndarray:
        """``σ²(state)`` as a validated ``[D]`` array."""
        vf = self.variance_fn
        if callable(getattr(vf, "variance", None)):
            raw = np.asarray(vf.variance(np.asarray(state, dtype=np.float64)[None]))[0]
        elif callable(vf):
            raw = vf(np.asarray(state, dtype=np.float64))
        else:
            raw = vf
        return self._check_variance(raw)

    def _check_variance(self, raw: Any) -> np.ndarray:
        try:
            var = np.broadcast_to(np.asarray(raw, dtype=np.float64), (self._dim,)).copy()
        except ValueError as e:
            raise ValueError(f"variance_fn must give a scalar or a [{self._dim}] variance; got "
                             f"shape {np.shape(raw)}") from e
        if not np.all(np.isfinite(var)) or np.any(var < 0):
            raise ValueError(f"variance_fn must give finite variances >= 0; got {var.tolist()}")
        return var

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a_star = np.asarray(action, dtype=np.float64).reshape(self._dim)
        var = self.variance(self._state)
        z = self.rng.standard_normal(self._dim)
        executed = a_star + np.where(var > 0, np.sqrt(var) * z, 0.0)
        eps = executed - a_star  # the disturbance actually applied (exact in floating point)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        info = dict(info)
        info.update(label=a_star.copy(), executed_action=executed, disturbance=eps, disturbance_variance=var)
        return obs, reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        return self.env.unwrapped.get_state()

    def reset_to(self, state: dict[str, Any]) -> np.ndarray:
        obs = self.env.unwrapped.reset_to(state)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        return obs


class Intervention(gym.Wrapper):
    """The meta-policy of (2.5): at each state the gate picks expert mode (True) or auto mode.

    .. math::
        π^M(s) = g(s)\\, π^*(s) + (1 − g(s))\\, π^L(s)

    :param env: the task env.
    :param robot_policy: the learner's :class:`~bdi_ppl.protocols.Policy` (auto mode).
    :param expert: the :class:`~bdi_ppl.protocols.Expert` (expert mode, and the labels).
    :param gate: a :class:`~bdi_ppl.protocols.Gate`, ``gate(state) -> bool`` (True = expert).
    :param rng: passed to ``robot_policy.reset(rng)`` at each episode start.

    ``step(action=None)`` ignores ``action``. ``info["label"]`` is the expert's action at the state
    (always computed), ``info["expert_mode"]`` the gate's decision, ``info["executed_action"]`` the
    action applied, ``info["interventions"]`` the cumulative number of auto → expert switches this
    episode (the episode starts in auto mode, so an expert-mode first step counts as one).
    """

    def __init__(self, env: gym.Env, robot_policy: Policy, expert: Expert, gate: Gate | Callable[[np.ndarray], bool],
                 rng: np.random.Generator) -> None:
        super().__init__(env)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator; got {type(rng).__name__}")
        for name, obj, meth in (("robot_policy", robot_policy, "act"), ("expert", expert, "act"),
                                ("expert", expert, "reset")):
            if not callable(getattr(obj, meth, None)):
                raise TypeError(f"{name} must have a {meth}() method; got {type(obj).__name__}")
        if not callable(gate):
            raise TypeError(f"gate must be callable (state -> bool); got {type(gate).__name__}")
        self.robot_policy, self.expert, self.gate, self.rng = robot_policy, expert, gate, rng
        self._state: np.ndarray | None = None
        self._mode = False
        self.interventions = 0

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        if callable(getattr(self.gate, "reset", None)):
            self.gate.reset()
        self.expert.reset(self._state.copy())
        if callable(getattr(self.robot_policy, "reset", None)):
            self.robot_policy.reset(self.rng)
        self._mode, self.interventions = False, 0
        return obs, info

    def step(self, action: Any = None) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        s = self._state.copy()
        label = np.asarray(self.expert.act(s), dtype=np.float64).copy()
        mode = bool(self.gate(s))
        if mode and not self._mode:
            self.interventions += 1
        self._mode = mode
        executed = label.copy() if mode else np.asarray(self.robot_policy.act(s), dtype=np.float64).copy()
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._state = np.asarray(obs, dtype=np.float64).copy()
        info = dict(info)
        info.setdefault("executed_action", executed)  # keep an inner DisturbanceInjection's a + ε
        info.update(label=label, expert_mode=mode, interventions=self.interventions)
        return obs, reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        return self.env.unwrapped.get_state()
