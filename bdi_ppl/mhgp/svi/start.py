"""Where the SVI engine's fit starts (:class:`~bdi_ppl.mhgp.svi.engine.SVIEngine`, its ``start`` and
``start_points``): the starting hyperparameters, q(Z), inducing inputs and q(g) from a collapsed fit on a subsample
of whole demonstrations (the warm start's uni-modal model, or the whole mixture), from C.2.1, or from an earlier
SVI fit (``init_from``)."""

from __future__ import annotations

import copy

import numpy as np
import torch

from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.collapsed.terms import expected_log_pi
from bdi_ppl.mhgp.hyper import hyper_guide, hyper_values
from bdi_ppl.mhgp.predict import predictive_loglik
from bdi_ppl.mhgp.settings import evenly_spaced
from bdi_ppl.mhgp.starts import prefix_mismatch
from bdi_ppl.mhgp.svi.bound import SparseState, unit_loglik
from bdi_ppl.mhgp.svi.family import SparseGP, inducing_chol

__all__ = ["start_factors", "subsample", "subsample_start", "continue_factors"]


def _evenly(rows: torch.Tensor, k: int) -> torch.Tensor:
    """``k`` evenly spaced entries of ``rows`` (all of them when there are fewer; :func:`evenly_spaced`)."""
    return rows[torch.as_tensor(evenly_spaced(rows.numel(), k))]


def _every_component(values: dict, M: int) -> dict:
    """A uni-modal model's state ``values`` with its one component's entries (``kernel_f.0.…``) given to each of
    ``M`` components."""
    out = {}
    for k, v in values.items():
        if "kernel_f.0." in k:
            out.update({k.replace("kernel_f.0.", f"kernel_f.{m}."): v.clone() for m in range(M)})
        else:
            out[k] = v
    return out


def _copy_hyperparameters(model, other) -> None:
    """Every parameter of ``other`` but Λ (whose rows are ``other``'s data), bit for bit (kernels, μ0, the noise,
    β), and its hyper-guide's MAP values; a uni-modal ``other``'s kernel goes to every component."""
    values = {k: v.detach().clone() for k, v in other.state_dict().items() if not k.startswith("Lambda")}
    unimodal = other.num_components == 1 < model.num_components
    if unimodal:
        values = _every_component(values, model.num_components)
    missing = [k for k in model.state_dict() if k not in values and not k.startswith("Lambda")]
    if missing:
        raise ValueError(f"the model to start from has other parameters than this one: {missing}")
    model.load_state_dict(values, strict=False)
    guide, other_guide = hyper_guide(model), hyper_guide(other)
    if guide is not None and other_guide is not None:
        state = copy.deepcopy(other_guide.state_dict())
        guide.load_state_dict(_every_component(state, model.num_components) if unimodal else state, strict=False)


def start_factors(engine, model, init_from) -> tuple[SparseState, torch.Tensor | None]:
    """The starting factors and the starting q(Z) ``[N, M]`` (``None`` for a continued fit: its q(Z) follows
    from the previous fit's factors, :meth:`SVIEngine._memo`)."""
    st = model.state_
    if init_from is not None:
        return continue_factors(model, init_from), None
    r, mean_g = st.r, None
    if engine.start_points is not None:
        r, mean_g = subsample_start(engine, model)
    D, M, P = st.A.shape[1], model.num_components, engine.num_inducing
    label = r.argmax(1)
    everyone = torch.arange(st.num_points)
    f = []
    for m in range(M):
        rows = torch.nonzero(label == m).squeeze(-1)
        rows = rows if rows.numel() >= min(P, 8) else everyone
        f.append(SparseGP.prior(st.S[_evenly(rows, P)], D))
    g = None
    if model.heteroscedastic:
        g = SparseGP.prior(st.S[_evenly(everyone, P)], D)
        g.prec_tril = g.prec_tril * 10.0  # q(g) near its mean at the start, not the prior's spread
        if mean_g is not None:
            with torch.no_grad(), hyper_values(model):
                L = inducing_chol(model.kernel_g, g.Z)
                target = (mean_g[_evenly(everyone, P)] - model.mu0).T  # [D, P]
                g.mean = torch.linalg.solve_triangular(L, target[..., None], upper=False)[..., 0]
    beta_a, beta_b = st.beta_a.clone(), st.beta_b.clone()
    if mean_g is not None and M > 1:
        with torch.no_grad(), hyper_values(model):
            beta_a, beta_b = update_sticks(r, model.beta.detach(), st.z_weights)
    return SparseState(f=f, g=g, beta_a=beta_a, beta_b=beta_b), r


def subsample(engine, model) -> torch.Tensor:
    """The start's rows: whole groups, as many evenly spaced ones as hold ``start_points`` rows (or all), or
    ``start_points`` evenly spaced rows without groups (:func:`evenly_spaced`)."""
    st = model.state_
    if st.groups is None:
        return torch.as_tensor(evenly_spaced(st.num_points, engine.start_points))
    G = st.num_groups
    sizes = torch.bincount(st.groups, minlength=G)
    k = 1
    while k < G and int(sizes[torch.as_tensor(evenly_spaced(G, k))].sum()) < engine.start_points:
        k += 1
    return torch.nonzero(torch.isin(st.groups, torch.as_tensor(evenly_spaced(G, k)))).squeeze(-1)


def subsample_start(engine, model) -> tuple[torch.Tensor, torch.Tensor]:
    """Fit on the subsample (see ``start``), take its hyperparameters, and return the starting q(Z) ``[N, M]``
    and the subsample fit's predicted log-noise ``μ_g*`` at every row ``[N, D]`` (4.28)."""
    st = model.state_
    keep = subsample(engine, model)
    sub = copy.deepcopy(model)
    sub.engine, sub.state_, sub.max_points = None, None, None
    if engine.start == "warm":  # the warm start's uni-modal model (the best of its warm_lengthscales)
        sub.num_components, sub.warm_start = 1, True
        sub.kernel_f = torch.nn.ModuleList([copy.deepcopy(model.kernel_f[0])])
    sub.fit(st.S[keep].numpy(), st.A[keep].numpy(),
            groups=None if st.groups is None else st.groups[keep].numpy())
    _copy_hyperparameters(model, sub)
    pred = sub.predictor()
    X, Y = st.S.numpy(), st.A.numpy()
    ll, gm = [], []
    for i in range(0, X.shape[0], 4096):
        g_mean, g_var = pred.disturbance(X[i:i + 4096])
        gm.append(g_mean)
        if engine.start == "mixture":
            mean, c2 = pred.components(X[i:i + 4096])
            ll.append(predictive_loglik(mean, c2 + np.exp(g_mean + 0.5 * g_var)[None], Y[i:i + 4096]).T)
    mean_g = torch.as_tensor(np.concatenate(gm))
    if engine.start == "warm":  # q(Z) from the model's init rule, as setup left it
        return st.r.clone(), mean_g
    ll = torch.as_tensor(np.concatenate(ll))
    if st.groups is not None:
        ll = unit_loglik(ll, st.groups, st.num_groups)
    r = torch.softmax(expected_log_pi(sub.state_.beta_a, sub.state_.beta_b) + ll, dim=1)
    return (r if st.groups is None else r[st.groups]), mean_g


def continue_factors(model, prev) -> SparseState:
    """Start from a fitted MHGP (``init_from``): its hyperparameters and its q(u), q(v)."""
    if not isinstance(prev, type(model)) or prev.state_ is None or prev.state_.sparse is None:
        raise ValueError("init_from must be an MHGP fitted by the SVI engine")
    if (prev.num_components, prev.heteroscedastic) != (model.num_components, model.heteroscedastic):
        raise ValueError("init_from must have the same num_components and heteroscedastic as this model")
    st = model.state_
    reason = prefix_mismatch(prev, st.S.numpy(), st.A.numpy(), None if st.groups is None else st.groups.numpy())
    if reason is not None:
        raise ValueError(reason)
    _copy_hyperparameters(model, prev)
    old = prev.state_.sparse
    return SparseState(f=[copy.deepcopy(qf.detach()) for qf in old.f],
                       g=None if old.g is None else copy.deepcopy(old.g.detach()),
                       beta_a=old.beta_a.clone(), beta_b=old.beta_b.clone())
