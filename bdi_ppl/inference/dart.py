"""DART's disturbance update (thesis eq. 2.8; Laskey et al. 2017).

With a deterministic learned policy ``π_k`` and the expert's labels ``a*_n`` at the states
``s_n`` collected under the disturbed expert, the maximiser of (2.8)

.. math::  \\Sigma_{k+1} = \\arg\\max_\\Sigma \\sum_n \\log \\mathcal N(\\pi_k(s_n) \\mid a^*_n, \\Sigma)
           = \\frac1N \\sum_{n=1}^N (\\pi_k(s_n) - a^*_n)(\\pi_k(s_n) - a^*_n)^\\top

is the (biased, ``1/N``) sample covariance of the policy's errors. The original DART paper optionally
rescales it to a prior total error ``α`` over a horizon ``T``:
``Σ ← α / (T · tr Σ) · Σ`` (so ``tr Σ = α / T``); pass ``alpha`` and ``horizon`` for that.

>>> import numpy as np
>>> dart_covariance(np.array([[1.0], [3.0]]), np.zeros((2, 1)), np.zeros((2, 1)))
array([[5.]])
"""

from __future__ import annotations

import numpy as np

__all__ = ["dart_covariance"]


def dart_covariance(
    policy_or_predictions: object,
    states: np.ndarray,
    labels: np.ndarray,
    *,
    alpha: float | None = None,
    horizon: int | None = None,
) -> np.ndarray:
    """The DART disturbance covariance ``Σ [D, D]`` (2.8).

    :param policy_or_predictions: a policy (``predict(states) -> (mean, var)``; its mean is used) or
        the predicted actions ``π(s_n)`` themselves as an ``[N, D]`` array.
    :param states: ``[N, Q]`` collected states ``s_n``.
    :param labels: ``[N, D]`` expert labels ``a*_n``.
    :param alpha: optional target total error of the DART paper; requires ``horizon``.
    :param horizon: episode length ``T`` for the ``alpha`` scaling.
    :returns: ``Σ`` ``[D, D]`` (symmetric, positive semi-definite).
    """
    states = np.asarray(states, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.float64)
    if states.ndim != 2 or states.shape[0] == 0:
        raise ValueError(f"states must be a non-empty [N, Q] array; got shape {states.shape}")
    if labels.ndim != 2 or labels.shape[0] != states.shape[0]:
        raise ValueError(f"labels must be [N, D] with N = {states.shape[0]}; got shape {labels.shape}")
    if hasattr(policy_or_predictions, "predict"):
        pred = np.asarray(policy_or_predictions.predict(states)[0], dtype=np.float64)
    else:
        pred = np.asarray(policy_or_predictions, dtype=np.float64)
    if pred.shape != labels.shape:
        raise ValueError(f"policy_or_predictions gives shape {pred.shape}; expected {labels.shape}")
    if not (np.all(np.isfinite(pred)) and np.all(np.isfinite(labels))):
        raise ValueError("policy_or_predictions / labels contain NaN or inf")
    err = pred - labels
    sigma = err.T @ err / err.shape[0]
    if alpha is not None or horizon is not None:
        if alpha is None or horizon is None:
            raise ValueError("alpha and horizon must be given together")
        if alpha <= 0 or horizon < 1:
            raise ValueError(f"alpha must be > 0 and horizon >= 1; got {alpha}, {horizon}")
        tr = float(np.trace(sigma))
        if tr <= 0:
            raise ValueError("cannot scale a zero covariance to a target total error (trace is 0)")
        sigma = sigma * (alpha / (horizon * tr))
    return sigma
