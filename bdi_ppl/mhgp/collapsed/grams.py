"""The Gram matrices and :math:`q(\\mathbf g)` the collapsed bound uses, at the current hyperparameters: dense, or
the Nyström split of :mod:`~bdi_ppl.mhgp.collapsed.lowrank` on pivots (inducing inputs) chosen per E-step and
kept in the fitted state (``state_.piv_f``, ``state_.piv_g``).

Functions of a model with data (:meth:`~bdi_ppl.mhgp.MHGP.setup`); call them inside
:func:`~bdi_ppl.mhgp.hyper.hyper_values` so that hyperparameters with priors take their MAP values.
"""

from __future__ import annotations

import functools
from contextlib import contextmanager

import torch

from bdi_ppl.mhgp.collapsed.lowrank import DENSE_PIVOT_MAX_N, lowrank_qg, nystrom, select_pivots
from bdi_ppl.mhgp.collapsed.terms import JITTER, QG, qg_homoscedastic, qg_moments
from bdi_ppl.mhgp.hyper import DT, hyper_values

__all__ = ["refresh_pivots", "exact", "ranks", "grams_f", "gram_f", "gram_g", "qg", "jitter_eye"]


def refresh_pivots(model) -> None:
    """Choose the Nyström pivots (inducing inputs) of every kernel at the current hyperparameters and
    factors (``collapsed.lowrank.select_pivots``, weighted by each factor's precisions: ``Σ_d λ_nd`` for
    ``q(g)``, then ``Σ_d r_nm E[e^{-g_nd}]`` for component ``m``, each until its Titsias trace term is
    at most ``rank_tol`` nats); ``None`` entries use the exact dense path. Called by ``setup`` and
    at the start of every E-step; the M-step keeps them fixed."""
    model._check_fitted()
    st = model.state_
    N, M = st.S.shape[0], model.num_components
    st.piv_f, st.piv_g = [None] * M, None
    if model.rank_tol <= 0 or N < model.lowrank_min_points:
        return
    budget = model.max_rank is not None
    cap = max(1, min(N // 3, model.max_rank) if budget else N // 3)
    pivots = functools.partial(select_pivots, S=st.S, tol=model.rank_tol, max_rank=cap,
                               dense_fallback=not budget)
    with torch.no_grad(), hyper_values(model):
        if model.heteroscedastic:
            st.piv_g = pivots(model.kernel_g, weights=model.Lambda.sum(1))
        b = st.r[:, :, None] * qg(model).e_inv[:, None, :]  # [N, M, D] precisions b_nmd
        st.piv_f = [pivots(k, weights=b[:, m].sum(-1)) for m, k in enumerate(model.kernel_f)]


@contextmanager
def exact(model):
    """Inside this block the bound, the posterior and predictions use the exact dense algebra at the
    current factors and hyperparameters (no Nyström split); the pivots are restored afterwards (``MHGP.exact()``).

    >>> import numpy as np
    >>> from bdi_ppl.mhgp import MHGP
    >>> S = np.linspace(0, 6, 300)[:, None]
    >>> m = MHGP(num_components=1, max_iter=2).fit(S, np.sin(S))
    >>> with m.exact():
    ...     exact = m.elbo()
    >>> 0.0 <= exact - m.elbo() < 1e-3
    True
    """
    st = model.state_
    saved = st.piv_f, st.piv_g, model._predictor
    st.piv_f, st.piv_g, model._predictor = None, None, None
    try:
        yield model
    finally:
        st.piv_f, st.piv_g, model._predictor = saved


def ranks(model) -> dict:
    """Nyström ranks in use: ``{"f": [r_m or None (dense)], "g": r or None}``."""
    st = model.state_
    piv_f = None if st is None else st.piv_f
    piv_g = None if st is None else st.piv_g
    f = [None if p is None else int(p.numel()) for p in (piv_f or [None] * model.num_components)]
    return {"f": f, "g": None if piv_g is None else int(piv_g.numel())}


def jitter_eye(n: int) -> torch.Tensor:
    """``JITTER · I_n``."""
    return JITTER * torch.eye(n, dtype=DT)


def _nystrom(model, kernel, piv: torch.Tensor, rows: torch.Tensor | None = None):
    """The Nyström split on ``piv``, or ``None`` (use the dense path) if ``K_PP`` is not positive
    definite at the current hyperparameters; above ``DENSE_PIVOT_MAX_N`` points a dense Gram would
    not fit, so that raises ``LinAlgError`` instead (an M-step trial point is then undone)."""
    S = model.state_.S
    ny = nystrom(kernel, S, piv, JITTER, rows)
    if ny is None and S.shape[0] > DENSE_PIVOT_MAX_N:
        raise torch.linalg.LinAlgError("Nyström pivot block not positive definite (and N too large to go dense)")
    return ny


def grams_f(model, support_only: bool = False) -> list:
    """Per-component Grams as the bound uses them: a low-rank :class:`Nystrom` split where pivots
    exist, else the dense ``[N, N]`` Gram (jitter included). ``support_only``: each split on its
    component's support (``r_nm > 0``) only; the bound term is the same, but the factors then
    have no marginals at the other points (the M-step's bound needs none)."""
    st = model.state_
    piv = st.piv_f or [None] * model.num_components
    out = []
    for m, (k, p) in enumerate(zip(model.kernel_f, piv, strict=True)):
        rows = None
        if p is not None and support_only:
            support = torch.nonzero(st.r[:, m] > 0).squeeze(-1)
            rows = support if support.numel() < st.S.shape[0] else None
        ny = None if p is None else _nystrom(model, k, p, rows)
        out.append(ny if ny is not None else k(st.S).to_dense() + jitter_eye(st.S.shape[0]))
    return out


def gram_f(model, S: torch.Tensor | None = None) -> torch.Tensor:
    """``[M, N, N]`` dense Grams of every component at ``S`` (default: the training inputs), jitter included."""
    S = model.state_.S if S is None else S
    eye = jitter_eye(S.shape[0])
    return torch.stack([k(S).to_dense() + eye for k in model.kernel_f])


def gram_g(model) -> torch.Tensor:
    """``[N, N]`` dense Gram of the noise GP at the training inputs, jitter included."""
    S = model.state_.S
    return model.kernel_g(S).to_dense() + jitter_eye(S.shape[0])


def qg(model, fast: bool = True, Lambda: torch.Tensor | None = None) -> QG:
    """:math:`q(\\mathbf g)` (4.23)–(4.25) at ``Lambda`` (default the model's): low-rank where ``piv_g`` is set,
    else dense; the homoscedastic constant when ``heteroscedastic=False``."""
    lam = model.Lambda if Lambda is None else Lambda
    st = model.state_
    if model.heteroscedastic:
        ny = None if st.piv_g is None else _nystrom(model, model.kernel_g, st.piv_g)
        if ny is not None:
            return lowrank_qg(ny, lam, model.mu0)
        return qg_moments(gram_g(model), lam, model.mu0, fast=fast)
    return qg_homoscedastic(model.noise, st.S.shape[0])
