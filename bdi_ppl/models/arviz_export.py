r"""ArviZ export of the chapter-3 neural models: :class:`~bdi_ppl.models.PrecisionEstimator`
(:func:`precision_inference_data`) and :class:`~bdi_ppl.models.EnsemblePolicy` (:func:`ensemble_inference_data`).

Both models are fitted to **point estimates** (SVI with an empty guide: maximum likelihood; with
``PyroSample`` priors on weights an ``AutoDelta`` guide: MAP). Their posterior is a point mass, so the
``posterior`` variables are functions of those weights at the given states, the same value in every draw
(``attrs["point_valued"]``); the draws' only randomness is the observation model, in
``posterior_predictive``. So ``az.loo`` / ``az.waic`` here return the in-sample log predictive density
(``p_loo = p_waic = 0``), not a leave-one-out estimate. Neither model stores its training data: pass the
states and targets the likelihood is to be evaluated on. Chains are seeded as in
:mod:`~bdi_ppl.inference.arviz_common` (``SeedSequence(seed).spawn(chains)``, no global RNG).

**PrecisionEstimator** (3.1)–(3.3), in original speed units:

* ``posterior``: ``mu [obs]``, ``sigma [obs]`` (:math:`\mu_\lambda(s_n)`, :math:`\sigma_\lambda(s_n)`),
  ``precision [obs]`` (:math:`\mathrm{Pre}^{UCB} = (\mu+\sigma)^{-1}`); with ``weights=True`` also every
  layer's ``weight_<l> [head, weight_<l>_in, weight_<l>_out]`` and ``bias_<l> [head, weight_<l>_out]``
  (``head`` = ``["mean", "log_var"]``, the two heads of the batched network, in standardised units);
* ``log_likelihood``: ``v [obs]`` = :math:`\log\mathcal N(v_n\mid\mu_\lambda(s_n), \sigma^2_\lambda(s_n))`
  (3.1) in original units (the Pyro model's scaled density minus :math:`\log v_{max}`);
* ``posterior_predictive``: ``v [obs]`` from that Normal; ``observed_data``: ``v [obs]``;
  ``constant_data``: ``states [obs, state_dim]``.

**EnsemblePolicy** (section 3.4.2): the heads are *not* chains (they are not draws from one posterior
chain's stationary distribution, and ``r_hat`` across them would measure their disagreement as
non-convergence); they are a ``head`` dim of the prediction, and the ensemble's predictive is their equal
mixture:

* ``posterior``: ``f [head, obs, action_dim]`` every head's action, ``action [obs, action_dim]`` their
  mean (the policy's action), ``uncertainty [obs]`` :math:`\sigma^2_\theta(s_n)` (3.4);
* ``log_likelihood``: ``a [obs]`` = :math:`\log\frac1H\sum_h\prod_d\mathcal N(a_{nd}\mid f_{hd}(s_n),
  \tfrac12\,\mathrm{sd}_d^2)`: the module's generative program :math:`a\mid s, h\sim\mathcal N(f_h(s),
  \tfrac12 I)` in standardised units (``sd`` = the action scaler's), mixed over heads;
* ``posterior_predictive``: ``a [obs, action_dim]`` (a uniformly drawn head, then that Normal);
  ``observed_data``: ``a``; ``constant_data``: ``states``.

>>> import numpy as np
>>> from bdi_ppl.models.precision import PrecisionEstimator
>>> s = np.linspace(-1, 1, 40)[:, None]; v = 0.2 + np.abs(s[:, 0])
>>> pe = PrecisionEstimator(max_epochs=5, seed=0).fit(s, v)
>>> idata = precision_inference_data(pe, s, v, num_samples=20, chains=2)
>>> idata.posterior["mu"].dims, idata.log_likelihood["v"].shape
(('chain', 'draw', 'obs'), (2, 20, 40))
"""

from __future__ import annotations

import math

import arviz as az
import numpy as np

import bdi_ppl
from bdi_ppl.inference.arviz_common import chain_rngs, check_draws, dataset
from bdi_ppl.models.nets import as_float_array, empty_guide

__all__ = ["precision_inference_data", "ensemble_inference_data"]

INFERENCE_LIBRARY = "bdi_ppl SVI (point estimate)"
_POINT_NOTE = ("posterior variables are functions of the point-estimate weights (ML with the empty guide, MAP "
               "with an AutoDelta guide), repeated in every draw; az.loo/az.waic give in-sample values (p = 0)")


def _repeat(value: np.ndarray, C: int, K: int) -> np.ndarray:
    return np.broadcast_to(value, (C, K) + np.shape(value))


def _weight_vars(weights, head_names: list[str]) -> tuple[dict, dict, dict]:
    values, dims, coords = {}, {}, {"head": head_names}
    for l, (w, b) in enumerate(weights):
        wi, wo = f"weight_{l}_in", f"weight_{l}_out"
        values[f"weight_{l}"], dims[f"weight_{l}"] = w, ["head", wi, wo]
        values[f"bias_{l}"], dims[f"bias_{l}"] = np.asarray(b).reshape(w.shape[0], w.shape[2]), ["head", wo]
        coords[wi], coords[wo] = np.arange(w.shape[1]), np.arange(w.shape[2])
    return values, dims, coords


def _guide_name(model) -> str:
    return "empty (maximum likelihood)" if model._guide is empty_guide else f"{type(model._guide).__name__} (MAP)"


def precision_inference_data(model, states: np.ndarray, speeds: np.ndarray, num_samples: int = 100,
                             chains: int = 4, seed: int | None = 0, weights: bool = False) -> az.InferenceData:
    """InferenceData of a fitted :class:`~bdi_ppl.models.PrecisionEstimator` at ``states [N, Q]`` with
    observed ``speeds [N]`` (groups: the module docstring).

    :param num_samples: draws per chain (``≥ 1``); :param chains: chains (``≥ 1``).
    :param seed: seed of ``SeedSequence(seed).spawn(chains)``.
    :param weights: also put the network's (point-estimate) weights in ``posterior``.
    """
    K, C = check_draws(num_samples, chains)
    model._check_fitted()
    s = as_float_array("states", states, 2, model._full_dim)
    v = as_float_array("speeds", speeds, 1)
    if v.shape[0] != s.shape[0]:
        raise ValueError(f"speeds has {v.shape[0]} entries but states has {s.shape[0]} rows")
    mu, sigma = model.speed(s)  # [N] original units
    loglik = -np.log(sigma) - 0.5 * ((v - mu) / sigma) ** 2 - 0.5 * math.log(2 * math.pi)
    v_rep = np.stack([mu + sigma * rng.standard_normal((K, s.shape[0])) for rng in chain_rngs(seed, C)])
    post = {"mu": mu, "sigma": sigma, "precision": 1.0 / (mu + sigma)}
    dims = {"mu": ["obs"], "sigma": ["obs"], "precision": ["obs"], "v": ["obs"], "states": ["obs", "state_dim"]}
    coords = {"obs": np.arange(s.shape[0]), "state_dim": np.arange(s.shape[1])}
    if weights:
        wv, wd, wc = _weight_vars(model._weights, ["mean", "log_var"])
        post.update(wv)
        dims.update(wd)
        coords.update(wc)
    attrs = {
        "inference_library": INFERENCE_LIBRARY, "inference_library_version": bdi_ppl.__version__,
        "model": "PrecisionEstimator", "guide": _guide_name(model), "note": _POINT_NOTE,
        "point_valued": list(post), "units": f"original speed units (v_scale = {model.v_scale:g})",
        "seed": seed, "chains": C, "draws_per_chain": K,
        "log_likelihood": "log N(v_n | mu(s_n), sigma(s_n)^2) (3.1)",
    }
    return az.InferenceData(
        posterior=dataset({k: _repeat(x, C, K) for k, x in post.items()}, dims, coords, attrs),
        log_likelihood=dataset({"v": _repeat(loglik, C, K)}, dims, coords, attrs),
        posterior_predictive=dataset({"v": v_rep}, dims, coords, attrs),
        observed_data=dataset({"v": v}, dims, coords, attrs, chained=False),
        constant_data=dataset({"states": s}, dims, coords, attrs, chained=False),
    )


def ensemble_inference_data(model, states: np.ndarray, actions: np.ndarray, num_samples: int = 100,
                            chains: int = 4, seed: int | None = 0) -> az.InferenceData:
    """InferenceData of a fitted :class:`~bdi_ppl.models.EnsemblePolicy` (any
    :class:`~bdi_ppl.models.ensemble.BatchedPolicy`) at ``states [N, Q]`` with observed ``actions [N, D]``
    (groups: the module docstring; the heads are a ``head`` dim, not chains)."""
    K, C = check_draws(num_samples, chains)
    model._check_fitted()
    s = as_float_array("states", states, 2, model.state_dim)
    a = as_float_array("actions", actions, 2, model.action_dim)
    if a.shape[0] != s.shape[0]:
        raise ValueError(f"actions has {a.shape[0]} rows but states has {s.shape[0]}")
    f = model.heads_predict(s)  # [H, N, D] original units
    H, N, D = f.shape
    sd = np.sqrt(0.5) * model.y_scaler.std  # N(f_h, ½ I) in standardised units
    comp = (-np.log(sd) - 0.5 * ((a[None] - f) / sd) ** 2 - 0.5 * math.log(2 * math.pi)).sum(-1)  # [H, N]
    mx = comp.max(0)
    loglik = mx + np.log(np.exp(comp - mx).mean(0))
    reps = []
    for rng in chain_rngs(seed, C):
        h = rng.integers(0, H, size=(K, N))
        reps.append(f[h, np.arange(N)[None, :]] + sd * rng.standard_normal((K, N, D)))
    post = {"f": f, "action": f.mean(0), "uncertainty": f.var(0).mean(-1)}
    dims = {"f": ["head", "obs", "action_dim"], "action": ["obs", "action_dim"], "uncertainty": ["obs"],
            "a": ["obs", "action_dim"], "states": ["obs", "state_dim"]}
    coords = {"head": np.arange(H), "obs": np.arange(N), "action_dim": np.arange(D), "state_dim": np.arange(s.shape[1])}
    attrs = {
        "inference_library": INFERENCE_LIBRARY, "inference_library_version": bdi_ppl.__version__,
        "model": type(model).__name__, "heads": H, "guide": _guide_name(model), "note": _POINT_NOTE,
        "point_valued": list(post), "seed": seed, "chains": C, "draws_per_chain": K,
        "heads_dim": "heads are a 'head' dim of the prediction, not chains; the predictive mixes them equally",
        "log_likelihood": "log (1/H) sum_h prod_d N(a_nd | f_hd(s_n), 0.5 sd_d^2)",
    }
    return az.InferenceData(
        posterior=dataset({k: _repeat(x, C, K) for k, x in post.items()}, dims, coords, attrs),
        log_likelihood=dataset({"a": _repeat(loglik, C, K)}, {"a": ["obs"]}, coords, attrs),
        posterior_predictive=dataset({"a": np.stack(reps)}, dims, coords, attrs),
        observed_data=dataset({"a": a}, dims, coords, attrs, chained=False),
        constant_data=dataset({"states": s}, dims, coords, attrs, chained=False),
    )
