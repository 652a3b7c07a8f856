"""Collision risk ``Risk(s) = Pre(s) · σ²_θ(s)`` (thesis eq. 3.4) and EnsembleDAgger's uncertainty risk.

Both implement :class:`bdi_ppl.protocols.RiskModel` (``.risk(states [N, Q]) -> [N]``).

>>> import numpy as np
>>> class Pre:
...     def precision(self, s, kind="ucb"): return np.full(len(s), 2.0)
>>> class Pol:
...     def uncertainty(self, s): return np.full(len(s), 0.5)
>>> CollisionRisk(Pre(), Pol()).risk(np.zeros((3, 2)))
array([1., 1., 1.])
"""

from __future__ import annotations

import numpy as np

__all__ = ["CollisionRisk", "UncertaintyRisk"]


def _uncertainty(policy: object, states: np.ndarray) -> np.ndarray:
    """``σ²_θ(s)`` ``[N]``: ``policy.uncertainty`` if it has one, else the mean over action dims of
    ``policy.predict(states)[1]``."""
    if hasattr(policy, "uncertainty"):
        u = policy.uncertainty(states)
    else:
        u = np.asarray(policy.predict(states)[1]).mean(axis=1)
    return np.asarray(u, dtype=np.float64)


def _states(states: np.ndarray) -> np.ndarray:
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"states must be [N, Q]; got shape {s.shape}")
    return s


class CollisionRisk:
    """DP-OnIL's collision risk (3.4)

    .. math::  \\mathrm{Risk}(s) = \\mathrm{Pre}_{\\lambda'}(s) \\cdot \\sigma^2_{\\theta^L}(s)

    :param precision: a fitted :class:`~bdi_ppl.models.precision.PrecisionEstimator` (anything with
        ``precision(states, kind) -> [N]``).
    :param policy: an ensemble policy (anything with ``uncertainty(states) -> [N]`` or ``predict``).
    :param kind: ``"ucb"`` (DP-OnIL_UCB, ``Pre = 1/(μ+σ)``) or ``"mu"`` (DP-OnIL_μ, ``Pre = 1/μ``).
    """

    def __init__(self, precision: object, policy: object, kind: str = "ucb"):
        if kind not in ("mu", "ucb"):
            raise ValueError(f"kind must be 'mu' or 'ucb'; got {kind!r}")
        if not hasattr(precision, "precision"):
            raise TypeError(f"precision must have a .precision(states, kind) method; got "
                            f"{type(precision).__name__}")
        if not (hasattr(policy, "uncertainty") or hasattr(policy, "predict")):
            raise TypeError(f"policy must have .uncertainty or .predict; got {type(policy).__name__}")
        self.precision, self.policy, self.kind = precision, policy, kind

    def risk(self, states: np.ndarray) -> np.ndarray:
        """``[N]`` risk at ``states [N, Q]``."""
        s = _states(states)
        pre = np.asarray(self.precision.precision(s, kind=self.kind), dtype=np.float64)
        return pre * _uncertainty(self.policy, s)

    def risk_one(self, state: np.ndarray) -> float:
        """Risk at one state ``[Q]`` (uses the models' single-state paths when they have them)."""
        if hasattr(self.precision, "precision_one") and hasattr(self.policy, "uncertainty_one"):
            return self.precision.precision_one(state, kind=self.kind) * self.policy.uncertainty_one(state)
        return float(self.risk(np.asarray(state, dtype=np.float64)[None, :])[0])


class UncertaintyRisk:
    """EnsembleDAgger's risk: the policy uncertainty alone, ``Risk(s) = σ²_θ(s)``.

    :param policy: an ensemble policy (``uncertainty(states)`` or ``predict``).
    """

    def __init__(self, policy: object):
        if not (hasattr(policy, "uncertainty") or hasattr(policy, "predict")):
            raise TypeError(f"policy must have .uncertainty or .predict; got {type(policy).__name__}")
        self.policy = policy

    def risk(self, states: np.ndarray) -> np.ndarray:
        """``[N]`` risk at ``states [N, Q]``."""
        return _uncertainty(self.policy, _states(states))

    def risk_one(self, state: np.ndarray) -> float:
        """Risk at one state ``[Q]`` (the policy's single-state path when it has one)."""
        if hasattr(self.policy, "uncertainty_one"):
            return self.policy.uncertainty_one(state)
        return float(self.risk(np.asarray(state, dtype=np.float64)[None, :])[0])
