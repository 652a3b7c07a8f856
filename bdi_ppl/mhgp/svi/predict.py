"""Prediction and the posterior record of an MHGP fitted by the SVI engine: the predictor's basis form from each GP's
inducing inputs and q(u) (:func:`~bdi_ppl.mhgp.svi.family.predictive_parts`; (4.31)–(4.33) and (4.28), (4.29) in the
sparse family), and the marginals of q(f), q(g) at the training inputs for ``MHGP.posterior()`` and the ArviZ export.
"""

from __future__ import annotations

import numpy as np
import torch

from bdi_ppl.mhgp.hyper import hyper_values
from bdi_ppl.mhgp.posterior import kernel_hypers
from bdi_ppl.mhgp.predict import MHGPPredictor
from bdi_ppl.mhgp.svi.bound import batch_terms
from bdi_ppl.mhgp.svi.family import SparseGP, inducing_chol, predictive_parts

__all__ = ["sparse_predictor", "sparse_posterior_tensors"]


def _part(kernel, q: SparseGP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    coef, Q = predictive_parts(q, inducing_chol(kernel, q.Z))
    return q.Z.numpy().copy(), coef.numpy(), Q.numpy()


def sparse_predictor(model) -> MHGPPredictor:
    """The cached predictor of an SVI fit (call inside ``torch.no_grad()``)."""
    q = model.state_.sparse
    with torch.no_grad(), hyper_values(model):
        parts_f = [_part(k, qf) for k, qf in zip(model.kernel_f, q.f, strict=True)]
        part_g = None if q.g is None else _part(model.kernel_g, q.g)
    return MHGPPredictor.from_parts(model, parts_f, part_g)


def sparse_posterior_tensors(model, full_cov: bool = False, chunk: int = 8192) -> dict:
    """The posterior record's tensors of an SVI fit (marginals at the training inputs; the same keys as
    :func:`~bdi_ppl.mhgp.posterior.posterior_tensors`). ``full_cov`` is refused: the sparse family is stored as
    marginals and inducing variables, and an ``N × N`` covariance is what it exists to avoid."""
    from bdi_ppl.mhgp.svi.engine import full_bound

    if full_cov:
        raise NotImplementedError("full_cov: an MHGP fitted by the SVI engine has per-point marginals only "
                                  "(fit with the collapsed engine for full covariances, e.g. for NUTS or SBC)")
    st, q = model.state_, model.state_.sparse
    means, vars_, gm, gv = [], [], [], []
    with torch.no_grad(), hyper_values(model):
        for i in range(0, st.num_points, chunk):
            t = batch_terms(model, q, st.S[i:i + chunk], st.A[i:i + chunk])
            means.append(t.mean_f)
            vars_.append(t.var_f)
            gm.append(t.mean_g)
            gv.append(t.var_g)
        one = torch.ones(1, dtype=st.A.dtype)
        hyper: dict[str, np.ndarray] = {}
        for m in range(model.num_components):
            hyper.update(kernel_hypers(model.kernel_f[m], f"kernel_f.{m}"))
        if model.heteroscedastic:
            hyper.update(kernel_hypers(model.kernel_g, "kernel_g"))
            hyper["mu0"] = model.mu0.detach().numpy().copy()
        else:
            hyper["noise"] = model.noise.detach().numpy().copy()
        hyper["beta"] = model.beta.detach().numpy().copy()
    return {"resp": st.r, "beta_a": torch.cat([st.beta_a, one]), "beta_b": torch.cat([st.beta_b, 0 * one]),
            "f_mean": torch.cat(means, 1), "f_var": torch.cat(vars_, 1), "g_mean": torch.cat(gm),
            "g_var": torch.cat(gv), "elbo": torch.tensor(full_bound(model)), "hyper": hyper}
