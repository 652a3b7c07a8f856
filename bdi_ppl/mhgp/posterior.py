"""The variational posterior of a fitted :class:`~bdi_ppl.mhgp.MHGP` as tensors (:func:`posterior_tensors`, what the
guide and the ArviZ export read) and as a record of numpy arrays (:class:`MHGPPosterior`, ``MHGP.posterior()``):
q(Z), q(v), the optimal q(f) (B.2)–(B.4), q(g) (4.23)–(4.25) and the hyperparameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bdi_ppl.mhgp.collapsed.bound import collapsed_bound
from bdi_ppl.mhgp.collapsed.grams import gram_f, gram_g, grams_f, qg

__all__ = ["MHGPPosterior", "posterior_tensors", "kernel_hypers"]


def kernel_hypers(kernel: torch.nn.Module, prefix: str) -> dict[str, np.ndarray]:
    """Constrained hyperparameter values of a GPyTorch kernel (``lengthscale``, ``outputscale``, ...)."""
    out: dict[str, np.ndarray] = {}
    for mod_name, mod in kernel.named_modules():
        names = [n for n, _ in mod.named_parameters(recurse=False)] + list(getattr(mod, "_pyro_samples", {}))
        for raw in names:
            name = raw[4:] if raw.startswith("raw_") else raw
            try:
                val = getattr(mod, name)
            except AttributeError:
                val = getattr(mod, raw)
            key = ".".join(p for p in (prefix, mod_name, name) if p)
            out[key] = val.detach().cpu().numpy().copy()
    return out


def posterior_tensors(model, full_cov: bool = False) -> dict:
    """The variational posterior at the current factors (call inside :func:`~bdi_ppl.mhgp.hyper.hyper_values`)."""
    st = model.state_
    A, r = st.A, st.r
    grams = grams_f(model)
    q_g = qg(model, fast=False)  # plain autograd: the guide's q(f), q(g) may be differentiated
    bv = collapsed_bound(grams, A, r, st.beta_a, st.beta_b, q_g, model.beta, fast=False, z_weights=st.z_weights)
    Kf = gram_f(model) if full_cov else None
    means, vars_, covs = [], [], []
    for m, fac in enumerate(bv.factors):
        mean, var = fac.marginals()
        means.append(mean)
        vars_.append(var)
        if full_cov:
            covs.append(fac.dense_cov(Kf[m]))
    M = model.num_components
    one = torch.ones(1, dtype=A.dtype)
    out = {
        "resp": r,
        "beta_a": torch.cat([st.beta_a, one]),
        "beta_b": torch.cat([st.beta_b, 0 * one]),
        "f_mean": torch.stack(means),
        "f_var": torch.stack(vars_),
        "g_mean": q_g.mean,
        "g_var": q_g.var,
        "elbo": bv.total,
    }
    hyper: dict[str, np.ndarray] = {}
    for m in range(M):
        hyper.update(kernel_hypers(model.kernel_f[m], f"kernel_f.{m}"))
    if model.heteroscedastic:
        hyper.update(kernel_hypers(model.kernel_g, "kernel_g"))
        hyper["mu0"] = model.mu0.detach().numpy().copy()
        hyper["Lambda"] = model.Lambda.detach().numpy().copy()
    else:
        hyper["noise"] = model.noise.detach().numpy().copy()
    hyper["beta"] = model.beta.detach().numpy().copy()
    out["hyper"] = hyper
    if full_cov:
        out["f_cov"] = torch.stack(covs)
        out["Kf"] = Kf
        if model.heteroscedastic:
            Kg = gram_g(model)
            out["g_cov"] = q_g.dense_cov(Kg)
            out["Kg"] = Kg
        else:
            out["g_cov"] = torch.zeros(A.shape[1], A.shape[0], A.shape[0], dtype=A.dtype)
    return out


def _np(x):
    return x.detach().cpu().numpy().copy() if isinstance(x, torch.Tensor) else x


@dataclass(frozen=True)
class MHGPPosterior:
    """Variational posterior record (numpy). ``resp [N,M]`` r_nm; ``beta_a, beta_b [M]`` of q(v_m)
    (the last, fixed stick ``v_M = 1`` is reported as ``(1, 0)``); ``f_mean, f_var [M,N,D]`` of the
    optimal q(f); ``g_mean, g_var [N,D]`` of q(g); ``hyper`` (kernel hyperparameters, ``mu0``,
    ``beta``, ``Lambda`` / ``noise``); with ``full_cov``: ``f_cov [M,D,N,N]``, ``g_cov [D,N,N]``,
    ``Kf [M,N,N]``, ``Kg [N,N]`` (jitter included); ``elbo`` the bound."""

    resp: np.ndarray
    beta_a: np.ndarray
    beta_b: np.ndarray
    f_mean: np.ndarray
    f_var: np.ndarray
    g_mean: np.ndarray
    g_var: np.ndarray
    hyper: dict
    elbo: float
    f_cov: np.ndarray | None = None
    g_cov: np.ndarray | None = None
    Kf: np.ndarray | None = None
    Kg: np.ndarray | None = None

    @classmethod
    def from_tensors(cls, t: dict) -> MHGPPosterior:
        kw = {k: _np(v) for k, v in t.items() if k not in ("hyper", "elbo")}
        return cls(hyper=t["hyper"], elbo=float(t["elbo"]), **kw)
