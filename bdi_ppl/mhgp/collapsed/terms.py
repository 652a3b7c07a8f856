r"""The terms of the MHGP variational lower bound (thesis section 4.3.2, Appendix B.2), as pure
float64 torch functions.

Everything here is a function of tensors only (no module state), so the bound can be checked term by
term and reused by :class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO`, by the closed-form updates in
:mod:`~bdi_ppl.mhgp.collapsed.cavi` and by the predictor.

Notation (``N`` points, ``M`` components, ``D`` action dimensions):

* ``r_nm`` responsibilities of :math:`q(\mathbf Z)`, ``[N, M]``;
* :math:`q(v_m) = \mathrm{Beta}(a_m, b_m)` for ``m < M``, and :math:`v_M = 1`;
* :math:`q(\mathbf g_d) = \mathcal N(\boldsymbol\mu_{gd}, \boldsymbol\Sigma_{gd})` in the
  :math:`\boldsymbol\Lambda` parametrisation (4.23)–(4.25);
* :math:`b_{nmd} = r_{nm}\,\mathbb E_q[e^{-g_{nd}}] = r_{nm}\exp(-\mu_{gnd} + \sigma^2_{gnd}/2)`,
  the precision that point ``n`` lends to component ``m`` in dimension ``d`` (the thesis's
  :math:`\mathbf B^{(m)}`, (B.5)–(B.6), per dimension).

The bound, with :math:`q(\mathbf f)` collapsed at its optimum (B.2)–(B.4):

.. math::

    \mathcal L = \sum_{m,d}\Big[-\tfrac12\|\mathbf L_{md}^{-1}\mathbf B_{md}^{1/2}\mathbf a_d\|^2
        - \textstyle\sum_n \log [\mathbf L_{md}]_{nn}\Big]
      + \sum_{n,d}\big(-\tfrac12\log 2\pi - \tfrac12\mu_{gnd}\big)
      + \sum_{n,m} r_{nm}\big(\mathbb E\log\pi_m - \log r_{nm}\big)
      - \sum_{m<M}\mathrm{KL}(\mathrm{Beta}(a_m,b_m)\,\|\,\mathrm{Beta}(1,\beta))
      - \sum_d \mathrm{KL}(q(\mathbf g_d)\,\|\,\mathcal N(\mu_{0d}\mathbf 1, \mathbf K_g)),

with :math:`\mathbf L_{md} = \mathrm{chol}(\mathbf I + \mathbf B_{md}^{1/2}\mathbf K_f^{(m)}
\mathbf B_{md}^{1/2})`. The first bracket is the stable form of
:math:`\log\mathcal N(\mathbf a_d|\mathbf 0, \mathbf K_f^{(m)} + \mathbf B_{md}^{-1})
- \tfrac12\log|\mathbf B_{md}| + \tfrac N2\log 2\pi` — (B.15) prints the
:math:`-\tfrac12\log|\mathbf B|` term with a misplaced index and the entropy/likelihood constants
inside the sum; a point with :math:`b_{nmd} = 0` contributes exactly nothing to it, so such points
are dropped from component ``m``'s factor. Homoscedastic variant: :math:`\mathbb E[e^{-g}]` is
``1/noise_d``, :math:`\mu_g = \log` ``noise_d`` and there is no KL for ``g``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from bdi_ppl.mhgp.collapsed.linalg import gauss_logdet_quad, logdet_and_inv_diag

__all__ = [
    "JITTER",
    "LOG_2PI",
    "kl_beta",
    "expected_log_pi",
    "stick_weights",
    "QG",
    "qg_moments",
    "qg_homoscedastic",
    "FFactor",
    "f_factor",
    "f_marginals",
    "z_terms",
]

#: Jitter added to the diagonal of every prior Gram matrix (``K_f``, ``K_g``); part of the model.
JITTER = 1e-6
LOG_2PI = math.log(2.0 * math.pi)


def kl_beta(a: torch.Tensor, b: torch.Tensor, a0: torch.Tensor | float, b0: torch.Tensor | float) -> torch.Tensor:
    r"""Elementwise :math:`\mathrm{KL}(\mathrm{Beta}(a, b)\,\|\,\mathrm{Beta}(a_0, b_0))`.

    .. math::

        \log\frac{B(a_0, b_0)}{B(a, b)} + (a - a_0)\psi(a) + (b - b_0)\psi(b)
        + (a_0 - a + b_0 - b)\psi(a + b)

    (B.16 prints ``α`` for the prior's first parameter ``1`` and ``log Beta(v|…)`` for the log Beta
    *function*; this is the standard closed form.)
    """
    a0 = torch.as_tensor(a0, dtype=a.dtype)
    b0 = torch.as_tensor(b0, dtype=a.dtype)
    lbeta = lambda x, y: torch.lgamma(x) + torch.lgamma(y) - torch.lgamma(x + y)  # noqa: E731
    return (
        lbeta(a0, b0)
        - lbeta(a, b)
        + (a - a0) * torch.digamma(a)
        + (b - b0) * torch.digamma(b)
        + (a0 - a + b0 - b) * torch.digamma(a + b)
    )


def expected_log_pi(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    r""":math:`\mathbb E_q[\log\pi_m]` for ``m = 1..M`` from the ``M − 1`` free sticks ``(a, b)``.

    .. math::

        \mathbb E\log\pi_m = \mathbb E\log v_m + \sum_{j<m}\mathbb E\log(1 - v_j),\qquad
        \mathbb E\log v_M = 0\ (v_M = 1).

    :param a: ``[M-1]`` first Beta parameters.
    :param b: ``[M-1]`` second Beta parameters.
    :returns: ``[M]``.
    """
    dig_ab = torch.digamma(a + b)
    e_log_v = torch.cat([torch.digamma(a) - dig_ab, a.new_zeros(1)])
    e_log_1mv = torch.digamma(b) - dig_ab
    cum = torch.cat([a.new_zeros(1), torch.cumsum(e_log_1mv, 0)])
    return e_log_v + cum


def stick_weights(v: torch.Tensor | None) -> torch.Tensor:
    r"""Mixture weights from the ``M − 1`` free sticks (4.15): :math:`\pi_m = v_m\prod_{j<m}(1 - v_j)` with
    :math:`v_M = 1`, batched over leading dimensions; ``None`` (one component) gives ``[1]``."""
    if v is None:
        return torch.ones(1, dtype=torch.float64)
    ones = torch.ones(v.shape[:-1] + (1,), dtype=v.dtype)
    return torch.cat([v, ones], -1) * torch.cat([ones, torch.cumprod(1 - v, -1)], -1)


def _scaled_inverse(L: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """``S C⁻¹ S`` with ``C = L Lᵀ``, ``S = diag(s)``; batched over ``D`` (``L [D, n, n]``, ``s [D, n]``)."""
    return s[:, :, None] * torch.cholesky_inverse(L) * s[:, None, :]


def _posterior_cov(K: torch.Tensor, K_rows: torch.Tensor, s: torch.Tensor, L: torch.Tensor) -> torch.Tensor:
    """``K − K_rowsᵀ S C⁻¹ S K_rows`` (``[D, N, N]``): the posterior covariance of a GP whose data enter as
    ``C = I + S K_AA S = L Lᵀ`` on the rows ``K_rows = K[A]`` (B.2–B.4 for f with ``S = B½``; (4.24)
    for g with ``S = Λ½`` and ``A`` all points)."""
    V = torch.linalg.solve_triangular(L, s[:, :, None] * K_rows, upper=False)
    return K - V.mT @ V


@dataclass
class QG:
    """Moments of :math:`q(\\mathbf g)` per action dimension.

    :ivar mean: ``[N, D]`` :math:`\\mu_g`.
    :ivar var: ``[N, D]`` :math:`\\mathrm{diag}\\,\\Sigma_g`.
    :ivar e_inv: ``[N, D]`` :math:`\\mathbb E[e^{-g}] = e^{-\\mu_g + \\sigma^2_g/2}`.
    :ivar kl: ``[D]`` :math:`\\mathrm{KL}(q(g_d)\\|p(g_d))` (zeros when homoscedastic).
    :ivar L: ``[D, N, N]`` ``chol(I + Λ½ K_g Λ½)`` (dense path), else ``None``.
    :ivar lam: ``[N, D]`` the Λ used (heteroscedastic), else ``None``.
    :ivar ny, LR, w, Utu: the Nyström split and its Woodbury factors (low-rank path: a
        :class:`~bdi_ppl.mhgp.collapsed.lowrank.LowRankQG`, from :func:`~bdi_ppl.mhgp.collapsed.lowrank.lowrank_qg`),
        else ``None``.
    """

    mean: torch.Tensor
    var: torch.Tensor
    e_inv: torch.Tensor
    kl: torch.Tensor
    L: torch.Tensor | None = None
    lam: torch.Tensor | None = None
    ny: object | None = None
    LR: torch.Tensor | None = None
    w: torch.Tensor | None = None
    Utu: torch.Tensor | None = None

    def predictive(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(basis [nb], coef [D, nb], Q [D, nb, nb])`` so that at a new input
        ``μ_g* = k_*·coef + μ0`` and ``σ²_g* = k** − kᵀ Q k`` (4.28, 4.29) (heteroscedastic only)."""
        basis = torch.arange(self.lam.shape[0])
        return basis, (self.lam - 0.5).T, _scaled_inverse(self.L, self.lam.T.sqrt())

    def dense_cov(self, Kg: torch.Tensor) -> torch.Tensor:
        """Full covariance ``[D, N, N]`` of :math:`q(\\mathbf g)` (``Kg`` the exact prior Gram)."""
        return _posterior_cov(Kg, Kg, self.lam.T.sqrt(), self.L)


def qg_moments(Kg: torch.Tensor, Lambda: torch.Tensor, mu0: torch.Tensor, fast: bool = True) -> QG:
    r""":math:`q(\mathbf g_d)` of (4.23)–(4.25) and its KL to the prior (B.17), for every ``d``.

    .. math::

        \boldsymbol\mu_{g} = \mathbf K_g(\boldsymbol\Lambda - \tfrac12\mathbf I)\mathbf 1 + \mu_0\mathbf 1,
        \qquad
        \boldsymbol\Sigma_g = (\mathbf K_g^{-1} + \boldsymbol\Lambda)^{-1}
          = \boldsymbol\Lambda^{-1/2}\big(\mathbf I - (\mathbf I + \mathbf A)^{-1}\big)\boldsymbol\Lambda^{-1/2},
        \quad \mathbf A = \boldsymbol\Lambda^{1/2}\mathbf K_g\boldsymbol\Lambda^{1/2},

    .. math::

        \mathrm{KL} = \tfrac12\Big[\log|\mathbf I + \mathbf A| - N + \mathrm{tr}(\mathbf I + \mathbf A)^{-1}
          + (\boldsymbol\lambda - \tfrac12)^\top\mathbf K_g(\boldsymbol\lambda - \tfrac12)\Big]

    (B.17 prints ``− 1`` where the dimension ``N`` belongs.) One Cholesky factor and one
    ``cholesky_inverse`` per dimension; no explicit inverse of ``K_g``.

    :param Kg: ``[N, N]`` prior Gram matrix (jitter included).
    :param Lambda: ``[N, D]`` positive variational parameters :math:`\lambda_{nd}`.
    :param mu0: ``[D]`` prior means :math:`\mu_{0d}`.
    :param fast: use the hand-written backward of :mod:`~bdi_ppl.mhgp.collapsed.linalg` (no gradient
        through the returned factor ``L``); ``False``: plain autograd.
    """
    N = Kg.shape[-1]
    lam = Lambda.T  # [D, N]
    sl = lam.sqrt()
    eye = torch.eye(N, dtype=Kg.dtype)
    C = eye + sl[:, :, None] * Kg * sl[:, None, :]
    if fast:
        logdet, diagP, L = logdet_and_inv_diag(C)
    else:
        L = torch.linalg.cholesky(C)
        diagP = torch.cholesky_inverse(L).diagonal(dim1=-2, dim2=-1)  # [D, N]
        logdet = 2.0 * torch.log(L.diagonal(dim1=-2, dim2=-1)).sum(-1)
    var = ((1.0 - diagP) / lam).clamp_min(0.0)
    u = Lambda - 0.5  # [N, D]
    Ku = Kg @ u
    mean = Ku + mu0
    kl = 0.5 * (logdet - N + diagP.sum(-1) + (u * Ku).sum(0))
    var = var.T
    return QG(mean=mean, var=var, e_inv=torch.exp(-mean + 0.5 * var), kl=kl, L=L, lam=Lambda)


def qg_homoscedastic(noise: torch.Tensor, N: int) -> QG:
    """The homoscedastic switch: one constant noise variance per dimension, ``noise [D]``."""
    D = noise.shape[0]
    mean = torch.log(noise).expand(N, D)
    return QG(mean=mean, var=torch.zeros_like(mean), e_inv=(1.0 / noise).expand(N, D), kl=noise.new_zeros(D))


@dataclass
class FFactor:
    """Cached factor of component ``m``'s optimal :math:`q(\\mathbf f^{(m,d)})` on its active points.

    :ivar idx: ``[N_m]`` indices of the points with ``r_nm > 0``.
    :ivar sb: ``[D, N_m]`` :math:`b_{nmd}^{1/2}`.
    :ivar L: ``[D, N_m, N_m]`` ``chol(I + B½ K B½)``.
    :ivar alpha: ``[D, N_m]`` ``B½ (I + B½ K B½)⁻¹ B½ a`` (so the posterior mean anywhere is
        ``k(·, S_A) @ alpha``).
    :ivar term: scalar, the collapsed bound term summed over ``d``.
    :ivar K: ``[N, N]`` the component's prior Gram (jitter included).
    """

    idx: torch.Tensor
    sb: torch.Tensor
    L: torch.Tensor
    alpha: torch.Tensor
    term: torch.Tensor
    K: torch.Tensor

    def marginals(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Marginal mean and variance ``[N, D]`` at all training inputs (:func:`f_marginals`)."""
        return f_marginals(self.K, self)

    def predictive(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(basis [n], coef [D, n], Q [D, n, n])``: at a new input the mean is ``k_*·coef`` and the
        latent variance ``k** − kᵀQk`` with ``Q = B½(I + B½KB½)⁻¹B½`` (4.31, 4.33)."""
        if self.idx.numel() == 0:
            D = self.sb.shape[0]
            return self.idx, self.alpha, self.K.new_zeros(D, 0, 0)
        return self.idx, self.alpha, _scaled_inverse(self.L, self.sb)

    def dense_cov(self, K: torch.Tensor | None = None) -> torch.Tensor:
        """Full covariance ``[D, N, N]`` of the optimal :math:`q(\\mathbf f^{(m)})`."""
        K = self.K if K is None else K
        if self.idx.numel() == 0:
            return K.expand(self.sb.shape[0], -1, -1).clone()
        return _posterior_cov(K, K[self.idx], self.sb, self.L)


def f_factor(Kf_m: torch.Tensor, A: torch.Tensor, b_m: torch.Tensor, fast: bool = True) -> FFactor:
    r"""Factor component ``m`` on the points with ``b_nm > 0`` and return its collapsed bound term.

    .. math::

        \sum_d\Big[-\tfrac12\|\mathbf L_d^{-1}\mathbf B_d^{1/2}\mathbf a_d\|^2 - \sum_n\log[\mathbf L_d]_{nn}\Big],
        \qquad \mathbf L_d = \mathrm{chol}(\mathbf I + \mathbf B_d^{1/2}\mathbf K_f\mathbf B_d^{1/2})

    Points with ``b_nm = 0`` (responsibility exactly zero) are dropped: exact, not approximate.

    :param Kf_m: ``[N, N]`` prior Gram matrix of component ``m`` (jitter included).
    :param A: ``[N, D]`` actions.
    :param b_m: ``[N, D]`` precisions :math:`b_{nmd}` (all entries of a row zero or all positive).
    :param fast: hand-written backward (:func:`~bdi_ppl.mhgp.collapsed.linalg.gauss_logdet_quad`);
        the returned ``L`` then carries no gradient.
    """
    idx = torch.nonzero(b_m[:, 0] > 0).squeeze(-1)
    D = A.shape[1]
    n = idx.numel()
    if n == 0:
        z = A.new_zeros(D, 0)
        return FFactor(idx=idx, sb=z, L=A.new_zeros(D, 0, 0), alpha=z, term=A.new_zeros(()), K=Kf_m)
    K = Kf_m[idx][:, idx]
    sb = b_m[idx].T.sqrt()  # [D, n]
    eye = torch.eye(n, dtype=K.dtype)
    C = eye + sb[:, :, None] * K * sb[:, None, :]
    y = sb * A[idx].T  # [D, n]
    if fast:
        value, L, Cinv_y = gauss_logdet_quad(C, y)
        return FFactor(idx=idx, sb=sb, L=L, alpha=sb * Cinv_y, term=value.sum(), K=Kf_m)
    L = torch.linalg.cholesky(C)
    c = torch.linalg.solve_triangular(L, y.unsqueeze(-1), upper=False)
    alpha = sb * torch.linalg.solve_triangular(L.mT, c, upper=True).squeeze(-1)
    term = -0.5 * (c * c).sum() - torch.log(L.diagonal(dim1=-2, dim2=-1)).sum()
    return FFactor(idx=idx, sb=sb, L=L, alpha=alpha, term=term, K=Kf_m)


def f_marginals(Kf_m: torch.Tensor, fac: FFactor) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Marginal mean and variance ``[N, D]`` of the optimal :math:`q(\mathbf f^{(m)})` at all ``N``
    training inputs (B.2)–(B.4), also at points outside the active set:

    .. math::

        \boldsymbol\mu = \mathbf K_{\cdot A}\boldsymbol\alpha,\qquad
        C_{nn} = k_{nn} - \|\mathbf L^{-1}\mathbf B^{1/2}\mathbf K_{An}\|^2 .
    """
    diagK = Kf_m.diagonal()
    D = fac.sb.shape[0]
    if fac.idx.numel() == 0:
        return Kf_m.new_zeros(Kf_m.shape[0], D), diagK[:, None].expand(-1, D).clone()
    KA = Kf_m[fac.idx]  # [n, N]
    mean = (fac.alpha @ KA).T  # [N, D]
    V = torch.linalg.solve_triangular(fac.L, fac.sb[:, :, None] * KA, upper=False)  # [D, n, N]
    var = (diagK - (V * V).sum(-2)).clamp_min(0.0).T
    return mean, var


def z_terms(r: torch.Tensor, e_log_pi: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    r""":math:`\mathbb E_q[\log p(\mathbf Z|\mathbf v)] + \mathrm H[q(\mathbf Z)]
    = \sum_{n,m} r_{nm}(\mathbb E\log\pi_m - \log r_{nm})` (``0 log 0 = 0``); with one assignment per
    group, ``weights [N] = 1/|e(n)|`` makes it :math:`\sum_{e,m} r_{em}(\mathbb E\log\pi_m - \log r_{em})`."""
    t = r * e_log_pi - torch.special.xlogy(r, r)
    return (t if weights is None else t * weights[:, None]).sum()
