r"""Closed-form coordinate updates of the MHGP variational factors (B.2)–(B.14).

Each update is exact coordinate ascent on the bound, so the bound never decreases across them
(``prune_tol = 0``); :math:`q(\mathbf f)` is always the optimum (B.2)–(B.4) for the current
responsibilities and :math:`q(\mathbf g)` and is held implicitly as the Cholesky factors of
:func:`~bdi_ppl.mhgp.collapsed.terms.f_factor` (or the low-rank factors of
:mod:`~bdi_ppl.mhgp.collapsed.lowrank`).

Pruning: after the :math:`q(\mathbf Z)` update, responsibilities below ``prune_tol`` are set to
exactly zero and the row renormalised. The result is still a valid :math:`q(\mathbf Z)` and the
bound is evaluated *exactly* for it; points with ``r_nm = 0`` then drop out of component ``m``'s
factor, and a component with no points is skipped. The truncation changes the bound by at most
about ``N·M·prune_tol·(|log prune_tol| + ...)``, i.e. ``< 1e-4`` nats for ``prune_tol = 1e-10``
(tested).
"""

from __future__ import annotations

import torch

from bdi_ppl.mhgp.collapsed.terms import QG, expected_log_pi

__all__ = ["update_resp", "update_sticks", "expected_sq_residual", "DEFAULT_PRUNE_TOL"]

#: Responsibilities below this are set to zero (exact pruning of the factor; tiny change of q(Z)).
DEFAULT_PRUNE_TOL = 1e-10


def expected_sq_residual(A: torch.Tensor, factors: list) -> torch.Tensor:
    r""":math:`\mathbb E_{q(f)}[(a_{nd} - f^{(m,d)}_n)^2] = (a_{nd} - \mu_{f,nd}^{(m)})^2 + C^{(m,d)}_{nn}`,
    ``[N, M, D]`` (dense or low-rank factors: each provides ``marginals()``)."""
    out = []
    for fac in factors:
        mean, var = fac.marginals()
        out.append((A - mean) ** 2 + var)
    return torch.stack(out, dim=1)


def update_resp(
    A: torch.Tensor,
    factors: list,
    qg: QG,
    beta_a: torch.Tensor,
    beta_b: torch.Tensor,
    prune_tol: float = DEFAULT_PRUNE_TOL,
    groups: torch.Tensor | None = None,
) -> torch.Tensor:
    r""":math:`q^*(\mathbf Z)` (B.8)–(B.10), generalised to ``D`` dimensions sharing one ``z_n``:

    .. math::

        \log\rho_{nm} = \mathbb E\log\pi_m + \sum_d\Big[-\tfrac12\mathbb E[e^{-g_{nd}}]
           \big((a_{nd}-\mu^{(m,d)}_{f,n})^2 + C^{(m,d)}_{nn}\big) - \tfrac12\log 2\pi - \tfrac12\mu_{gnd}\Big],
        \qquad r_{nm} = \mathrm{softmax}_m \log\rho_{nm}

    by log-sum-exp. (B.10 writes :math:`\log(2\pi\mathbf H_{nn})` with
    :math:`\mathbf H_{nn} = e^{\mu_g - \sigma_g^2/2}`; the correct constant is :math:`\mathbb E[g] =
    \mu_g`, which is the same for every ``m`` and cancels in the softmax.)

    With ``groups`` (``[N]`` ids in ``[0, G)``, one assignment per group: a demonstration follows one mode
    throughout, :class:`~bdi_ppl.mhgp.MHGP`'s ``fit(..., groups=)``) the optimal :math:`q(z_e)` of group
    ``e`` sums the likelihood part over its points,

    .. math::

        \log\rho_{em} = \mathbb E\log\pi_m + \sum_{n\in e}\sum_d\Big[-\tfrac12\mathbb E[e^{-g_{nd}}]
           \big((a_{nd}-\mu^{(m,d)}_{f,n})^2 + C^{(m,d)}_{nn}\big)\Big],

    and every point of the group gets its group's row.

    :returns: ``[N, M]`` new responsibilities (pruned at ``prune_tol``, rows sum to one).
    """
    esr = expected_sq_residual(A, factors)  # [N, M, D]
    log_lik = -0.5 * (qg.e_inv[:, None, :] * esr).sum(-1)  # [N, M]
    if groups is not None:
        log_lik = log_lik.new_zeros(int(groups.max()) + 1, log_lik.shape[1]).index_add_(0, groups, log_lik)
    r = torch.softmax(expected_log_pi(beta_a, beta_b) + log_lik, dim=1)
    if prune_tol > 0:
        r = torch.where(r < prune_tol, torch.zeros_like(r), r)
        r = r / r.sum(1, keepdim=True)
    return r if groups is None else r[groups]


def update_sticks(r: torch.Tensor, beta: torch.Tensor,
                  weights: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    r""":math:`q^*(v_m) = \mathrm{Beta}(a_m, b_m)` (B.12)–(B.14) for the ``M − 1`` free sticks:

    .. math::

        a_m = 1 + \sum_n r_{nm},\qquad b_m = \beta + \sum_{j>m}\sum_n r_{nj}.

    With one assignment per group, the sums run over groups: ``weights [N]`` is ``1/|e(n)|``, the inverse
    size of point ``n``'s group, so that :math:`\sum_n w_n r_{nm} = \sum_e r_{em}`.

    :returns: ``(a [M-1], b [M-1])``.
    """
    Nm = (r if weights is None else r * weights[:, None]).sum(0)
    tail = torch.flip(torch.cumsum(torch.flip(Nm, [0]), 0), [0])  # sum_{j >= m}
    a = 1.0 + Nm[:-1]
    b = beta + tail[1:]
    return a, b
