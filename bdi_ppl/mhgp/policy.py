"""The policy view of a fitted :class:`~bdi_ppl.mhgp.MHGP` (``MHGP.as_policy()``): a
:class:`~bdi_ppl.protocols.Policy` and :class:`~bdi_ppl.protocols.DisturbanceModel` in numpy on cached factors."""

from __future__ import annotations

import numpy as np

from bdi_ppl.mhgp.predict import MHGPPrediction, MHGPPredictor, blas1

__all__ = ["MHGPPolicy"]


class MHGPPolicy:
    """``Policy`` + ``DisturbanceModel`` over a fitted :class:`MHGP` (see ``bdi_ppl.protocols``)."""

    def __init__(self, predictor: MHGPPredictor) -> None:
        self._p = predictor
        self._loglik = np.zeros(predictor.M)  # the episode's log-likelihood per component (``episode_gate``)

    @property
    def model(self):
        """The fitted :class:`~bdi_ppl.mhgp.MHGP` this policy reads (e.g. to keep it: ``policy.model.save(path)``)."""
        return self._p.model

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """A new episode: under ``episode_gate`` its components' log-likelihoods start at zero; otherwise a
        no-op."""
        self._loglik = np.zeros(self._p.M)

    def act(self, state: np.ndarray) -> np.ndarray:
        """Action ``[D]``: the selected component's predictive mean (4.31, 4.34); under ``episode_gate``
        selected among the components the episode so far supports (:meth:`MHGPPredictor.episode_act`)."""
        if self._p.episode_gate:
            return self._p.episode_act(state, self._loglik)
        return self._p.act(state)

    def mixture(self, states: np.ndarray) -> MHGPPrediction:
        """The full prediction record (every component's mean and variance, weights, disturbance)."""
        return self._p.predict(states)

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance ``[N, D]`` of the selected component (4.31, 4.32)."""
        pr = self._p.predict(states)
        n = np.arange(pr.selected.shape[0])
        return pr.action, pr.var[pr.selected, n]

    def variance(self, states: np.ndarray) -> np.ndarray:
        """Next iteration's disturbance variance ``[N, D]``: ``exp(μ_g*)`` (learned noise if homoscedastic)."""
        X = self._p._check(states)
        with blas1():
            return np.exp(self._p.disturbance(X)[0])
