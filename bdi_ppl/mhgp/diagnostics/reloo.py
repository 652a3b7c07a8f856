r"""Exact leave-one-out where PSIS fails: an ArviZ ``SamplingWrapper`` for :class:`~bdi_ppl.mhgp.MHGP`, so that
``az.reloo`` refits the model without each observation whose Pareto :math:`\hat k` is above the threshold
(issue 15; the README's "One assignment per demonstration, against NUTS" found PSIS unreliable for half the
groups of a grouped fit).

An *observation* is what the record's ``log_likelihood`` is indexed by: a training point (``obs``), or, for a
fit with one assignment per group (``fit(..., groups=)``), a whole group (``group``: e.g. a demonstration). For
each one left out, :meth:`MHGPSamplingWrapper.sample` refits a copy of the model (same settings, seed and
priors; EM from its usual start) on the rest, and :meth:`~MHGPSamplingWrapper.log_likelihood__i` returns, per
posterior draw :math:`\boldsymbol\pi^{(k)}\sim q(\mathbf v)` of the refit,

.. math::

    \log p(\mathbf a_e\mid\boldsymbol\pi^{(k)}) = \log\sum_m \pi^{(k)}_m \prod_{n\in e}\prod_d
    \mathcal N\big(a_{nd}\mid\mu^{(m)}_{*nd}, \sigma^{2(m)}_{*nd}\big)                       \quad (4.31, 4.32)

with :math:`f` and :math:`g` integrated out through the refit's predictive marginals (4.31)–(4.33) (so the
Monte-Carlo error is that of :math:`\boldsymbol\pi` alone); within a left-out group the product over its points
ignores the predictive correlation between them (the same per-point factorisation as the record's own
``log_likelihood``). ``az.reloo`` then takes :math:`\log\frac1K\sum_k p(\mathbf a_e\mid\boldsymbol\pi^{(k)})`
as that observation's exact ``loo_i`` and sets its :math:`\hat k` to 0.

>>> import numpy as np, arviz as az, warnings
>>> from bdi_ppl.models import MHGP
>>> from bdi_ppl.mhgp.diagnostics.compare import two_branch_data, two_branch_groups
>>> S, A = two_branch_data(16, seed=0)
>>> m = MHGP(num_components=2, seed=0, max_iter=5).fit(S, A, groups=two_branch_groups(16, 4))
>>> wrapper = MHGPSamplingWrapper(m, num_samples=50, chains=2)
>>> with warnings.catch_warnings():
...     warnings.simplefilter("ignore")
...     loo = az.reloo(wrapper, k_thresh=-np.inf, verbose=False)  # every group refitted: exact LOO-CV
>>> int(loo.n_data_points), bool((loo.pareto_k == 0).all())
(4, True)
"""

from __future__ import annotations

import copy

import arviz as az
import numpy as np
import xarray as xr
from scipy.special import logsumexp

from bdi_ppl.mhgp.diagnostics.arviz import model_groups

__all__ = ["MHGPSamplingWrapper", "heldout_loglik"]


def heldout_loglik(model, S: np.ndarray, A: np.ndarray, pi: np.ndarray, grouped: bool) -> np.ndarray:
    r"""``[K]`` (``grouped``: the rows of ``S``, ``A`` are one group) or ``[K, P]`` (one point each) log predictive
    densities of held-out actions ``A [P, D]`` at ``S [P, Q]`` under ``model`` for stick-weight draws
    ``pi [K, M]`` (module docstring)."""
    pred = model.predict(S)
    comp = -0.5 * (np.log(2 * np.pi * pred.var) + (A[None] - pred.mean) ** 2 / pred.var).sum(-1)  # [M, P]
    if grouped:
        comp = comp.sum(-1, keepdims=True)  # [M, 1]
    with np.errstate(divide="ignore"):
        out = logsumexp(np.log(pi)[:, :, None] + comp[None], axis=1)  # over m of [K, M, P or 1]
    return out[:, 0] if grouped else out


class MHGPSamplingWrapper(az.SamplingWrapper):
    """``az.reloo(MHGPSamplingWrapper(model))``: exact LOO-CV for the observations PSIS cannot handle (module
    docstring).

    :param model: a fitted :class:`~bdi_ppl.mhgp.MHGP` (refits are copies of it, fitted afresh).
    :param idata_orig: its record (default: ``model.to_inference_data(num_samples, chains, seed)``).
    :param num_samples: draws per chain of ``π`` in each refit's record.
    :param chains: chains of each refit's record.
    :param seed: seed of the records (the refits use the model's own seed).
    """

    def __init__(self, model, idata_orig: az.InferenceData | None = None, *, num_samples: int = 250,
                 chains: int = 4, seed: int = 0):
        model._check_fitted()
        if idata_orig is None:
            idata_orig = model.to_inference_data(num_samples=num_samples, chains=chains, seed=seed, store_f=False)
        super().__init__(model, idata_orig=idata_orig)
        self.num_samples, self.chains, self.seed = num_samples, chains, seed
        self._S, self._A = model.state_.S.numpy().copy(), model.state_.A.numpy().copy()
        self._groups = model_groups(model)
        self._refits: dict[int, object] = {}  # id of a refit's record -> the refit (for its held-out predictive)

    def sel_observations(self, idx):
        """``((S, A, groups) without observation idx, (S, A) of it)``; ``idx``: a point, or a group."""
        i = int(np.asarray(idx).ravel()[0])
        labels = np.arange(self._S.shape[0]) if self._groups is None else self._groups
        out = labels == i
        if not out.any():
            raise ValueError(f"idx must be one of the record's observations (0 … {labels.max()}); got {i}")
        keep = ~out
        groups = None if self._groups is None else self._groups[keep]
        return (self._S[keep], self._A[keep], groups), (self._S[out], self._A[out])

    def sample(self, modified_observed_data):
        """A copy of the model, refitted (same settings, seed and priors) on the kept observations."""
        S, A, groups = modified_observed_data
        return copy.deepcopy(self.model).fit(S, A, groups=groups)

    def get_inference_data(self, fitted_model):
        """The refit's record (``store_f=False``), remembered with the refit itself for its held-out predictive
        (:meth:`log_likelihood__i` takes it back by the record it is given)."""
        idata = fitted_model.to_inference_data(num_samples=self.num_samples, chains=self.chains, seed=self.seed,
                                               store_f=False)
        self._refits[id(idata)] = fitted_model
        return idata

    def log_likelihood__i(self, excluded_obs, idata__i):
        """Per draw of the refit's ``π``: the left-out observation's log predictive density (module docstring)."""
        refit = self._refits.pop(id(idata__i), None)
        if refit is None:
            raise ValueError("idata__i must be a record made by this wrapper's get_inference_data (each is used once)")
        S, A = excluded_obs
        pi = idata__i.posterior["pi"].values  # [C, K, M]
        C, K, M = pi.shape
        ll = heldout_loglik(refit, S, A, pi.reshape(C * K, M), grouped=self._groups is not None)
        ll = ll if ll.ndim == 1 else ll[:, 0]
        return xr.DataArray(ll.reshape(C, K), dims=("chain", "draw"))
