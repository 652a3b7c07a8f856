"""The small protocols the loops talk to (DESIGN.md: data flows env + expert → Demonstrations →
model.fit → policy / risk / disturbance → loop → env). A loop never looks inside a model.

Shapes: a single state is ``[Q]``; a batch of states is ``[N, Q]``; actions are ``[D]`` / ``[N, D]``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from bdi_ppl.data import Demonstrations

__all__ = ["Policy", "Learner", "RiskModel", "DisturbanceModel", "Gate", "Expert"]


@runtime_checkable
class Policy(Protocol):
    """A (possibly stochastic) state → action map."""

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start an episode (a latent-variable policy draws its per-episode latent here, or, as MHGP's
        ``episode_gate``, forgets what it inferred of the last one; others no-op)."""

    def act(self, state: np.ndarray) -> np.ndarray:
        """Action ``[D]`` for one state ``[Q]``."""

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean ``[N, D]`` and variance ``[N, D]`` of the action at ``states [N, Q]``."""


@runtime_checkable
class Learner(Protocol):
    """Something fitted to demonstrations (a policy, a precision estimator, a disturbance model)."""

    def fit(self, demos: Demonstrations) -> Learner: ...


@runtime_checkable
class RiskModel(Protocol):
    """``Risk(s)`` of (3.4); larger means the robot should cede control."""

    def risk(self, states: np.ndarray) -> np.ndarray:
        """``[N]`` risk at ``states [N, Q]``."""


@runtime_checkable
class DisturbanceModel(Protocol):
    """The injected disturbance ``ε ~ N(0, σ²(s))`` of the disturbance-injection loop (section 2.3)."""

    def variance(self, states: np.ndarray) -> np.ndarray:
        """``[N, D]`` disturbance variance at ``states [N, Q]``."""


@runtime_checkable
class Gate(Protocol):
    """The binary decision ``g(s)`` of (2.5): True = expert mode, False = auto mode."""

    def reset(self) -> None: ...

    def __call__(self, state: np.ndarray) -> bool: ...


@runtime_checkable
class Expert(Protocol):
    """An (algorithmic) demonstrator."""

    def reset(self, state: np.ndarray) -> None:
        """Start an episode from ``state`` (chooses a path, resets controller memory)."""

    def act(self, state: np.ndarray) -> np.ndarray:
        """The intended action ``a*`` at ``state``."""

    def would_intervene(self, state: np.ndarray) -> bool:
        """HG-DAgger's oracle: would the expert take over here?"""
