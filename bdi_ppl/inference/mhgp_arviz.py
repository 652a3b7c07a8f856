r"""ArviZ export of a fitted :class:`~bdi_ppl.models.MHGP`.

Groups (one chain of ``num_samples`` draws from the variational posterior):

* ``posterior``: ``pi [component]`` (from :math:`q(\mathbf v)`, with :math:`v_M = 1`), ``v``
  ``[stick]`` (``M > 1``), and every latent (``PyroSample``) hyperparameter, drawn from the
  hyper-guide (a point mass for the default MAP guide);
* ``log_likelihood``: ``a [point]``, the pointwise mixture log-likelihood
  :math:`\log\sum_m\pi_m\prod_d\mathcal N(a_{nd}\mid f^{(m,d)}_n, e^{g_{nd}})` with
  :math:`f, g` drawn from the marginals of :math:`q(\mathbf f)`, :math:`q(\mathbf g)` (for ``az.loo``);
* ``posterior_predictive``: ``a [point, action_dim]`` replicated actions (new ``z_n ~ Cat(π)``);
* ``observed_data``: ``a [point, action_dim]``.

>>> import numpy as np, arviz as az
>>> from bdi_ppl.models.mixture_gp import MHGP
>>> S = np.linspace(0, 3, 20)[:, None]
>>> idata = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S)).to_inference_data(num_samples=50)
>>> sorted(idata.groups())
['log_likelihood', 'observed_data', 'posterior', 'posterior_predictive']
>>> "pi" in az.summary(idata, var_names=["pi"]).index[0]
True
"""

from __future__ import annotations

import arviz as az
import numpy as np
import pyro
import pyro.poutine as poutine
import torch

__all__ = ["to_inference_data"]


def to_inference_data(model, num_samples: int = 200, seed: int | None = 0) -> az.InferenceData:
    """Draw from the fitted variational posterior and package the draws for ArviZ.

    :param model: a fitted :class:`~bdi_ppl.models.MHGP`.
    :param num_samples: number of draws (one chain).
    :param seed: seed of the draws (a private ``numpy`` Generator; no global RNG).
    """
    if num_samples < 1:
        raise ValueError(f"num_samples must be >= 1; got {num_samples}")
    model._check_fitted()
    rng = np.random.default_rng(seed)
    post = model.posterior()
    A = model._A.numpy()
    N, D = A.shape
    M = model.num_components
    K = int(num_samples)
    if M > 1:
        v = rng.beta(post.beta_a[:-1], post.beta_b[:-1], size=(K, M - 1))
        pi = np.concatenate([v, np.ones((K, 1))], 1) * np.concatenate([np.ones((K, 1)), np.cumprod(1 - v, 1)], 1)
    else:
        v, pi = None, np.ones((K, 1))
    f = post.f_mean[None] + np.sqrt(post.f_var)[None] * rng.standard_normal((K, M, N, D))
    g = post.g_mean[None] + np.sqrt(post.g_var)[None] * rng.standard_normal((K, N, D))
    var = np.exp(g)  # [K, N, D] (homoscedastic: g_mean = log noise, g_var = 0)
    comp = -0.5 * (np.log(2 * np.pi * var)[:, None] + (A[None, None] - f) ** 2 / var[:, None]).sum(-1)
    with np.errstate(divide="ignore"):
        logits = np.log(pi)[:, :, None] + comp  # [K, M, N]
    mx = logits.max(1, keepdims=True)
    loglik = (mx + np.log(np.exp(logits - mx).sum(1, keepdims=True)))[:, 0]  # [K, N]
    cum = np.cumsum(pi, 1)
    z = np.minimum((rng.uniform(size=(K, N, 1)) > cum[:, None, :]).sum(-1), M - 1)  # z_n ~ Cat(π)
    f_z = np.take_along_axis(f, z[:, None, :, None].repeat(D, -1), 1)[:, 0]
    a_rep = f_z + np.sqrt(var) * rng.standard_normal((K, N, D))

    posterior = {"pi": pi[None]}
    if v is not None:
        posterior["v"] = v[None]
    guide = model.hyper_guide()
    if guide is not None:
        draws: dict[str, list[np.ndarray]] = {}
        with torch.no_grad(), pyro.settings.context(module_local_params=True):  # no global param store
            for _ in range(K):
                tr = poutine.trace(guide).get_trace()
                for name, site in tr.nodes.items():
                    if site["type"] == "sample" and not site["infer"].get("is_auxiliary", False):
                        draws.setdefault(name, []).append(site["value"].detach().numpy().reshape(-1))
        posterior.update({name: np.stack(vals)[None] for name, vals in draws.items()})
    return az.from_dict(
        posterior=posterior,
        log_likelihood={"a": loglik[None]},
        posterior_predictive={"a": a_rep[None]},
        observed_data={"a": A},
        dims={"a": ["point", "action_dim"], "pi": ["component"], "v": ["stick"]},
        attrs={"model": f"MHGP(M={M}, heteroscedastic={model.heteroscedastic})", "elbo": post.elbo},
    )
