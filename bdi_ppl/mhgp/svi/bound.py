r"""The SVI engine's objective: a lower bound of the thesis's marginal likelihood (4.20) in the sparse family of
:mod:`~bdi_ppl.mhgp.svi.family`, and its unbiased minibatch estimate.

With q(Z) at its optimum for the other factors (the update (B.8)–(B.10)), its terms collapse by a log-sum-exp: for
one assignment per point

.. math::

    \mathcal L = \sum_n \log\sum_m \exp\big(\mathbb E\log\pi_m + \ell_{nm}\big)
      - \sum_{m,d}\mathrm{KL}(q(\mathbf u^{(m,d)})\|p) - \sum_d\mathrm{KL}(q(\mathbf u^{g}_d)\|p)
      - \sum_{m<M}\mathrm{KL}(q(v_m)\|\mathrm{Beta}(1,\beta)),

.. math::

    \ell_{nm} = \sum_d \mathbb E_q\log\mathcal N(a_{nd}\mid f^{(m,d)}_n, e^{g_{nd}})
      = \sum_d\Big[-\tfrac12\log 2\pi - \tfrac12\mu_{g,nd}
        - \tfrac12\big((a_{nd}-\mu^{(m,d)}_{f,n})^2 + \sigma^{2(m,d)}_{f,n}\big)e^{-\mu_{g,nd}+\sigma^2_{g,nd}/2}\Big],

the expected log-likelihood of :math:`\mathcal N(a\mid f, e^g)` under Gaussian q(f) and q(g), in closed form. With one
assignment per demonstration (``groups``) the outer sum runs over demonstrations and :math:`\ell` sums over each
demonstration's points, as (B.8)–(B.10) do. A minibatch of ``B`` of the ``U`` units (points, or whole demonstrations)
drawn uniformly without replacement estimates the first sum without bias by ``U/B`` times its batch sum; the KL terms
are exact. :func:`r_bound` is the same bound at given responsibilities (the form of the collapsed bound (B.15), for
checking the two engines against each other).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bdi_ppl.mhgp.collapsed.terms import LOG_2PI, expected_log_pi, kl_beta
from bdi_ppl.mhgp.svi.family import KernelParts, SparseGP, kernel_parts, kl_whitened, marginals

__all__ = ["SparseState", "BatchTerms", "batch_terms", "minibatch_bound", "r_bound", "kl_terms", "unit_rows"]


@dataclass
class SparseState:
    """The SVI engine's variational factors: ``f [M]`` (one :class:`SparseGP` per component, ``D`` outputs each),
    ``g`` (the noise GP's, or ``None`` when homoscedastic), and q(v) ``Beta(beta_a, beta_b)`` of the first ``M − 1``
    sticks."""

    f: list[SparseGP]
    g: SparseGP | None
    beta_a: torch.Tensor
    beta_b: torch.Tensor


@dataclass
class BatchTerms:
    """Per-point terms of a batch: ``ell [B, M]`` (:math:`\\ell_{nm}`; ``-inf`` where a component is pruned),
    ``mean_f, var_f [M, B, D]`` (zero where pruned), ``mean_g, var_g, e_inv [B, D]``, and per component the kernel
    parts at its rows of the batch and those rows (``None``: all; for the conjugate step)."""

    ell: torch.Tensor
    mean_f: torch.Tensor
    var_f: torch.Tensor
    mean_g: torch.Tensor
    var_g: torch.Tensor
    e_inv: torch.Tensor
    parts_f: list
    rows_f: list
    parts_g: KernelParts | None = None


def batch_terms(model, q: SparseState, X: torch.Tensor, Y: torch.Tensor,
                active: torch.Tensor | None = None) -> BatchTerms:
    """Marginals of q(f), q(g) at the batch states ``X [B, Q]`` and the expected log-likelihoods of ``Y [B, D]``;
    with ``active [B, M]`` (bool) component ``m`` is evaluated only at its active rows: elsewhere q(Z) is held at
    zero, which keeps the bound a lower bound (q(Z) restricted to the active pairs)."""
    parts_g = None
    if q.g is not None:
        parts_g = kernel_parts(model.kernel_g, q.g.Z, X)
        mean_g, var_g = marginals(q.g, parts_g)
        mean_g = mean_g + model.mu0
    else:
        mean_g = torch.log(model.noise).expand_as(Y)
        var_g = torch.zeros_like(Y)
    e_inv = torch.exp(-mean_g + 0.5 * var_g)
    B, D = X.shape[0], Y.shape[1]
    parts_f, rows_f, mf, vf, ell = [], [], [], [], []
    for m, (k, qf) in enumerate(zip(model.kernel_f, q.f, strict=True)):
        rows = None if active is None or bool(active[:, m].all()) else torch.nonzero(active[:, m]).squeeze(-1)
        Xm, Ym, gm, em = (X, Y, mean_g, e_inv) if rows is None else (X[rows], Y[rows], mean_g[rows], e_inv[rows])
        parts = kernel_parts(k, qf.Z, Xm)
        cov = torch.cholesky_inverse(qf.prec_tril.detach())  # the components' q(u) are constants here
        mean, var = marginals(qf, parts, cov)  # [B_m, D]
        esr = (Ym - mean) ** 2 + var
        e = (-0.5 * LOG_2PI - 0.5 * gm - 0.5 * esr * em).sum(-1)  # [B_m]
        if rows is not None:
            e = X.new_full((B,), -torch.inf).index_put((rows,), e)
            mean = X.new_zeros(B, D).index_put((rows,), mean)
            var = X.new_zeros(B, D).index_put((rows,), var)
        parts_f.append(parts)
        rows_f.append(rows)
        mf.append(mean)
        vf.append(var)
        ell.append(e)
    return BatchTerms(ell=torch.stack(ell, 1), mean_f=torch.stack(mf), var_f=torch.stack(vf), mean_g=mean_g,
                      var_g=var_g, e_inv=e_inv, parts_f=parts_f, rows_f=rows_f, parts_g=parts_g)


def kl_terms(model, q: SparseState) -> torch.Tensor:
    """The exact (data-free) part: the inducing KLs and the sticks' KL (scalar)."""
    kl = sum(kl_whitened(qf) for qf in q.f)
    if q.g is not None:
        kl = kl + kl_whitened(q.g)
    if model.num_components > 1:
        kl = kl + kl_beta(q.beta_a, q.beta_b, 1.0, model.beta).sum()
    return kl


def unit_rows(groups: torch.Tensor | None, units: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The rows of the chosen ``units`` (points, or groups) and, with groups, each row's position among the chosen
    groups (for summing per group)."""
    if groups is None:
        return units, None
    member = torch.zeros(int(groups.max()) + 1, dtype=torch.long).fill_(-1)
    member[units] = torch.arange(units.numel())
    pos = member[groups]
    rows = torch.nonzero(pos >= 0).squeeze(-1)
    return rows, pos[rows]


def unit_loglik(ell: torch.Tensor, pos: torch.Tensor | None, num_units: int) -> torch.Tensor:
    """``[U_batch, M]``: ``ell`` summed over each unit's rows (itself for points)."""
    if pos is None:
        return ell
    return ell.new_zeros(num_units, ell.shape[1]).index_add_(0, pos, ell)


def minibatch_bound(model, q: SparseState, S: torch.Tensor, A: torch.Tensor, groups: torch.Tensor | None,
                    units: torch.Tensor, total_units: int,
                    scale: float | None = None,
                    active: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, BatchTerms]:
    """The unbiased estimate of :math:`\\mathcal L` from the batch ``units`` (of ``total_units``), the batch's
    optimal responsibilities per unit ``[U_batch, M]`` and its terms. The batch's data term is weighted by
    ``scale``: ``total_units / |units|`` by default (a batch drawn uniformly without replacement), or the number of
    batches ``K`` for a batch drawn uniformly from a fixed partition of the units into ``K`` batches.
    ``active [U_batch, M]`` (bool): each unit is evaluated only under its active components (:func:`batch_terms`)."""
    rows, pos = unit_rows(groups, units)
    if active is not None and pos is not None:
        active = active[pos]
    t = batch_terms(model, q, S[rows], A[rows], active)
    logits = expected_log_pi(q.beta_a, q.beta_b) + unit_loglik(t.ell, pos, units.numel())
    scale = total_units / units.numel() if scale is None else scale
    data = torch.logsumexp(logits, dim=1).sum() * scale
    resp = torch.softmax(logits, dim=1)
    return data - kl_terms(model, q), resp, t


def r_bound(model, q: SparseState, S: torch.Tensor, A: torch.Tensor, r: torch.Tensor,
            z_weights: torch.Tensor | None = None) -> torch.Tensor:
    """:math:`\\mathcal L` at given responsibilities ``r [N, M]`` (rows of a group equal, ``z_weights`` ``1/|group|``):
    ``Σ_n Σ_m r_nm ℓ_nm + Σ_units Σ_m r_m (E log π_m − log r_m) − KL``, the collapsed bound's form (B.15)."""
    t = batch_terms(model, q, S, A)
    w = torch.ones(S.shape[0], dtype=S.dtype) if z_weights is None else z_weights
    elogpi = expected_log_pi(q.beta_a, q.beta_b)
    lik = (r * t.ell).sum()
    logr = torch.where(r > 0, torch.log(r.clamp_min(1e-300)), torch.zeros_like(r))
    z = (w[:, None] * r * (elogpi[None] - logr)).sum()
    return lik + z - kl_terms(model, q)
