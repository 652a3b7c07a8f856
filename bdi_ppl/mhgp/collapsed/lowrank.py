r"""Low-rank (Nyström) factors of the MHGP bound: inducing inputs at pivoted training inputs.

For smooth kernels on trajectory data the Gram matrix :math:`\mathbf K_0` (jitter-free) is numerically
low-rank: a greedy pivoted Cholesky reaches a tiny residual with a number of pivots that grows with the
length of the demonstrated paths over the lengthscale, not with ``N`` (the data lie on curves). With pivots ``P`` and
:math:`\mathbf U = \mathbf K_{0,NP}\mathbf L_{PP}^{-\top}` (:math:`\mathbf L_{PP}\mathbf L_{PP}^\top =
\mathbf K_{0,PP}`), the Gram used by the model, :math:`\mathbf K = \mathbf K_0 + \delta\mathbf I`
(``δ`` = ``JITTER``), splits into

.. math::

    \mathbf K = \underbrace{\mathbf U\mathbf U^\top + \delta\mathbf I}_{\tilde{\mathbf K}}
        + \boldsymbol\Delta,\qquad \boldsymbol\Delta = \mathbf K_0 - \mathbf U\mathbf U^\top \succeq 0 .

The variational family is Titsias's (2009): inducing variables ``u = (f_0(P), ε)`` (the jitter
process ``ε`` is kept *exactly*, it is diagonal), :math:`q(\mathbf f) = \int p(\mathbf f|\mathbf u)
q(\mathbf u)\,d\mathbf u`. Every term of the bound is then the thesis's term with
:math:`\mathbf K\to\tilde{\mathbf K}` plus the marginal variance :math:`\Delta_{nn}` that
:math:`p(\mathbf f|\mathbf u)` adds, and :math:`\mathrm{KL}(q(\mathbf f)\|p(\mathbf f)) =
\mathrm{KL}(q(\mathbf u)\|p(\mathbf u))`. So:

* it is a true lower bound of the exact (dense) bound — for the GP terms
  :math:`\log\mathcal N(\mathbf a|\mathbf 0,\tilde{\mathbf K}+\mathbf B^{-1})
  - \tfrac12\mathrm{tr}(\mathbf B\boldsymbol\Delta) \le \log\mathcal N(\mathbf a|\mathbf 0,\mathbf K+\mathbf B^{-1})`
  — and equals it when :math:`\boldsymbol\Delta = 0`;
* the closed-form updates keep their form (the optimal :math:`q(\mathbf u)` for given ``r`` and
  :math:`q(\mathbf g)`; the Λ-parametrisation (4.23)–(4.25) of :math:`q(\mathbf g)` with
  :math:`\tilde{\mathbf K}_g`), so the E-step is still exact coordinate ascent on *this* bound;
* everything costs :math:`O(N r^2)` instead of :math:`O(N^3)`, and prediction :math:`O(r^2)` per
  component.

With a precision (or Λ) vector ``b ≥ 0`` and :math:`w_n = b_n/(1+\delta b_n)`,
:math:`\mathbf R = \mathbf I_r + \mathbf U^\top\mathrm{diag}(\mathbf w)\mathbf U` (Woodbury; ``R ⪰ I``):

.. math::

    (\tilde{\mathbf K}+\mathbf B^{-1})^{-1} = \mathbf W - \mathbf W\mathbf U\mathbf R^{-1}\mathbf U^\top\mathbf W,

    \log|\mathbf I+\mathbf B^{1/2}\tilde{\mathbf K}\mathbf B^{1/2}|
      = \textstyle\sum_n\log(1+\delta b_n) + \log|\mathbf R|,

.. math::

    \mathrm{diag}\big[(\tilde{\mathbf K}^{-1}+\mathbf B)^{-1}\big]_n
      = \frac{h_n}{(1+\delta b_n)^2} + \frac{\delta}{1+\delta b_n},\quad
      h_n = \mathbf U_n\mathbf R^{-1}\mathbf U_n^\top,
    \qquad \mathrm{Cov}_q(\mathbf v) = \mathbf R^{-1}

(``v = L_PP⁻¹ f_0(P)`` whitened). A point with ``b_n = 0`` contributes exactly nothing. Pivots are
chosen once per E-step, for each factor where *its* precisions are (:func:`select_pivots` with weights
``Σ_d b_nd``: ``r_nm E[e^{-g_nd}]`` for component ``m``, ``λ_nd`` for ``q(g)``) until its trace term
``½ Σ_n w_n Δ_nn`` is below a tolerance in nats. A component that explains a fifth of the data then
needs about a fifth of the pivots, and the ``O(N r²)`` algebra shrinks by the square. Pivots are
variational parameters (any choice gives a valid bound) held fixed while the M-step moves the
hyperparameters, so the M-step optimises a valid bound too.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bdi_ppl.mhgp.collapsed.linalg import woodbury_terms
from bdi_ppl.mhgp.collapsed.terms import QG

#: Above this many points :func:`select_pivots` evaluates kernel columns on demand instead of the full Gram.
DENSE_PIVOT_MAX_N = 4096

__all__ = ["Nystrom", "select_pivots", "nystrom", "LowRankFactor", "lowrank_f_factor", "lowrank_qg", "LowRankQG"]


@dataclass
class Nystrom:
    """Nyström split of one kernel's Gram on the training inputs.

    :ivar piv: ``[r]`` pivot indices (in pivot order).
    :ivar U: ``[N, r]`` :math:`\\mathbf K_{0,NP}\\mathbf L_{PP}^{-\\top}`.
    :ivar Lpp: ``[r, r]`` ``chol(K_0[P, P])``.
    :ivar resid: ``[N]`` :math:`\\Delta_{nn} = k_0(s_n, s_n) - \\|\\mathbf U_n\\|^2 \\ge 0`.
    :ivar delta: the jitter ``δ`` (kept exactly).
    :ivar rows: ``None`` (``U`` and ``resid`` on every training input) or the training inputs they are on
        (a factor's support, where its precisions are nonzero: all its bound term needs).
    """

    piv: torch.Tensor
    U: torch.Tensor
    Lpp: torch.Tensor
    resid: torch.Tensor
    delta: float
    rows: torch.Tensor | None = None

    @property
    def rank(self) -> int:
        return int(self.piv.numel())

    def dense(self) -> torch.Tensor:
        """:math:`\\tilde{\\mathbf K} = \\mathbf U\\mathbf U^\\top + \\delta\\mathbf I` (tests, full covariances)."""
        return self.U @ self.U.T + self.delta * torch.eye(self.U.shape[0], dtype=self.U.dtype)


def select_pivots(kernel, S: torch.Tensor, tol: float, max_rank: int,
                  weights: torch.Tensor | None = None, dense_fallback: bool = True) -> torch.Tensor | None:
    r"""Greedy pivoted Cholesky of the jitter-free Gram ``kernel(S)`` (Harbrecht et al. 2012).

    With ``weights`` :math:`w_n \ge 0` (a factor's precisions, summed over ``d``) the next pivot is
    :math:`\arg\max_n w_n\Delta_{nn}` and the loop stops once the factor's Titsias trace term
    :math:`\tfrac12\sum_n w_n\Delta_{nn}` is at most ``tol`` **nats**: the pivots go where the factor
    has data and precision, a point with ``w_n = 0`` (pruned, ``r_nm = 0``) needs none, and ``tol``
    bounds what the split costs the bound directly. Without ``weights``: every point weighs 1 and the
    loop stops at a residual trace of ``tol · max_n k_nn``.

    Up to ``DENSE_PIVOT_MAX_N`` points the Gram is formed once (fastest); beyond, only the pivot
    columns are evaluated (``O(N r)`` memory).

    (``linear_operator.functions.pivoted_cholesky`` implements the unweighted rule on a lazy kernel
    tensor; this loop was 2–5× faster at N = 1400 on the benchmark data.)

    :returns: ``[r]`` pivots; if more than ``max_rank`` are needed, ``None`` when ``dense_fallback``
        and ``N ≤ DENSE_PIVOT_MAX_N`` (the caller's exact dense path is affordable), else the first
        ``max_rank`` pivots (a valid but looser bound: a rank budget).
    """
    with torch.no_grad():
        N = S.shape[0]
        if weights is None:
            d = kernel(S, diag=True)
            w, target, rows = torch.ones_like(d), tol * float(d.max()), None
        else:
            w, target = 0.5 * weights.clamp_min(0.0).to(S.dtype), float(tol)
            rows = torch.nonzero(w > 0).squeeze(-1)
            # a point of weight 0 is never chosen and never counts towards the stopping rule: the loop
            # on the weighted points alone returns the same pivots (``O(|rows| r²)``, not ``O(N r²)``)
            rows = rows if 0 < rows.numel() < N else None
        sub = S if rows is None else S[rows]
        piv, full = _pivoted_cholesky(kernel, sub, w if rows is None else w[rows], target, min(max_rank, N))
        if full and dense_fallback and N <= DENSE_PIVOT_MAX_N:
            return None
        if not piv:
            diag = kernel(S, diag=True)
            score = w * diag  # the heaviest point; any point if no weight is positive
            return torch.tensor([int(torch.argmax(score if float(score.max()) > 0 else diag))])
        piv = torch.tensor(piv, dtype=torch.long)
        return piv if rows is None else rows[piv]


def _pivoted_cholesky(kernel, S: torch.Tensor, w: torch.Tensor, target: float, cap: int) -> tuple[list[int], bool]:
    """The greedy loop of :func:`select_pivots` on ``S`` with weights ``w``: ``(pivots, stopped at the cap)``."""
    N = S.shape[0]
    d = kernel(S, diag=True).clone()
    cap = min(cap, N)
    L = S.new_zeros(N, cap)
    piv: list[int] = []
    dense = kernel(S).to_dense() if N <= DENSE_PIVOT_MAX_N else None
    while float((w * d.clamp_min(0)).sum()) > target:
        if len(piv) == cap:
            return piv, True
        j = int(torch.argmax(w * d))
        kj = dense[:, j] if dense is not None else kernel(S, S[j : j + 1]).to_dense()[:, 0]
        m = len(piv)
        col = kj - L[:, :m] @ L[j, :m]
        if float(col[j]) <= 0:  # numerically exhausted
            break
        col = col / col[j].sqrt()
        L[:, m] = col
        d = d - col * col
        d[j] = 0.0
        piv.append(j)
    return piv, False


def nystrom(kernel, S: torch.Tensor, piv: torch.Tensor, delta: float,
            rows: torch.Tensor | None = None) -> Nystrom | None:
    """The Nyström split on given pivots, differentiable in the kernel's hyperparameters; with ``rows``
    (indices), only on those training inputs (``O(|rows| r²)``: the M-step evaluates a component's bound
    term on its support only, which is exact, since a point with ``b_n = 0`` contributes nothing).

    :returns: ``None`` if ``K_0[P, P]`` is not numerically positive definite at the current
        hyperparameters (the caller falls back to the dense path).
    """
    S_rows = S if rows is None else S[rows]
    K_NP = kernel(S_rows, S[piv]).to_dense()
    K_PP = K_NP[piv] if rows is None else kernel(S[piv]).to_dense()
    Lpp, info = torch.linalg.cholesky_ex(0.5 * (K_PP + K_PP.T))
    if int(info) != 0:
        return None
    U = torch.linalg.solve_triangular(Lpp, K_NP.T, upper=False).T
    kdiag = kernel(S_rows, diag=True)
    resid = (kdiag - (U * U).sum(-1)).clamp_min(0.0)
    return Nystrom(piv=piv, U=U, Lpp=Lpp, resid=resid, delta=float(delta), rows=rows)


def _woodbury(ny: Nystrom, b: torch.Tensor, a: torch.Tensor | None = None, want_h: bool = False):
    """``(w [D,N], chol(R) [D,r,r], log|I + B½K̃B½| [D], vᵀR⁻¹v, c, h)`` for precisions ``b [D, N]``
    (``collapsed.linalg.woodbury_terms``: one ``N × r × r`` product per ``d`` forward and one backward)."""
    w = b / (1.0 + ny.delta * b)
    LR, logdet_R, quad, c, h = woodbury_terms(ny.U, w, a, want_h)
    return w, LR, torch.log1p(ny.delta * b).sum(-1) + logdet_R, quad, c, h


def _h(ny: Nystrom, LR: torch.Tensor) -> torch.Tensor:
    """:math:`h_n = \\mathbf U_n\\mathbf R^{-1}\\mathbf U_n^\\top`, ``[D, N]`` (no gradient)."""
    return (ny.U * (ny.U @ torch.cholesky_inverse(LR))).sum(-1)


def _predictive_q(ny: Nystrom, LR: torch.Tensor) -> torch.Tensor:
    """``Q_d = L_PP⁻ᵀ (I − R_d⁻¹) L_PP⁻¹`` ``[D, r, r]``: the latent variance at a new input is
    ``k** − k_*Pᵀ Q_d k_*P``."""
    r = ny.rank
    eye = torch.eye(r, dtype=LR.dtype)
    Linv = torch.linalg.solve_triangular(ny.Lpp, eye, upper=False)
    return Linv.T @ (eye - torch.cholesky_inverse(LR)) @ Linv


@dataclass
class LowRankFactor:
    """Component ``m``'s optimal Titsias :math:`q(\\mathbf u^{(m)})` and its bound term (one per ``d``).

    :ivar term: scalar, the GP term of the bound summed over ``d`` (Titsias trace included).
    """

    ny: Nystrom
    a: torch.Tensor  # [D, N]
    b: torch.Tensor  # [D, N]
    w: torch.Tensor  # [D, N]
    LR: torch.Tensor  # [D, r, r]
    c: torch.Tensor  # [D, r]  L_R⁻¹ Uᵀ w a
    term: torch.Tensor

    def _m_v(self) -> torch.Tensor:
        """Posterior mean of the whitened inducing values ``R⁻¹Uᵀwa``, ``[D, r]``."""
        return torch.linalg.solve_triangular(self.LR.mT, self.c.unsqueeze(-1), upper=True).squeeze(-1)

    def marginals(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Marginal mean and variance ``[N, D]`` of :math:`q(\\mathbf f^{(m)})` at the training inputs
        (the :math:`\\mathbb E_q(a - f)^2` that the :math:`q(\\mathbf Z)` update needs)."""
        ny, mv = self.ny, self._m_v()
        if ny.rows is not None:
            raise ValueError("marginals need the split on every training input (rows=None)")
        Um = mv @ ny.U.T  # [D, N]
        alpha = self.w * (self.a - Um)  # (K̃ + B⁻¹)⁻¹ a
        mean = Um + ny.delta * alpha
        s = 1.0 + ny.delta * self.b
        var = _h(ny, self.LR) / s**2 + ny.delta / s + ny.resid
        return mean.T, var.T

    def predictive(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(basis [r], coef [D, r], Q [D, r, r])``: mean ``k_*·coef``, latent variance ``k** − kᵀQk``."""
        coef = torch.linalg.solve_triangular(self.ny.Lpp.T, self._m_v().T, upper=True).T
        return self.ny.piv, coef, _predictive_q(self.ny, self.LR)

    def dense_cov(self, K: torch.Tensor) -> torch.Tensor:
        """Full covariance ``[D, N, N]`` of :math:`q(\\mathbf f^{(m)})`: :math:`\\mathbf K -
        \\tilde{\\mathbf K}(\\tilde{\\mathbf K}+\\mathbf B^{-1})^{-1}\\tilde{\\mathbf K}` (``K`` the exact Gram)."""
        return K - _sandwich(self.ny, self.w, self.LR)


def _sandwich(ny: Nystrom, w: torch.Tensor, LR: torch.Tensor) -> torch.Tensor:
    """:math:`\\tilde{\\mathbf K}(\\tilde{\\mathbf K}+\\mathbf W^{-1})^{-1}\\tilde{\\mathbf K}` ``[D, N, N]``."""
    Kt = ny.dense()
    WU = w[:, :, None] * ny.U  # [D, N, r]
    X = torch.linalg.solve_triangular(LR, WU.mT, upper=False)  # [D, r, N]
    G = torch.diag_embed(w) - X.mT @ X
    return Kt @ G @ Kt


def lowrank_f_factor(ny: Nystrom, A: torch.Tensor, b_m: torch.Tensor) -> LowRankFactor:
    r"""Component ``m``'s GP term on the Nyström split:

    .. math::

        \sum_d\Big[-\tfrac12\mathbf a_d^\top(\tilde{\mathbf K}+\mathbf B_d^{-1})^{-1}\mathbf a_d
          - \tfrac12\log|\mathbf I+\mathbf B_d^{1/2}\tilde{\mathbf K}\mathbf B_d^{1/2}|
          - \tfrac12\mathrm{tr}(\mathbf B_d\boldsymbol\Delta)\Big]

    (the dense term of ``collapsed.terms.f_factor`` with :math:`\mathbf K\to\tilde{\mathbf K}`, plus
    Titsias's trace term).

    :param A: ``[N, D]`` actions. :param b_m: ``[N, D]`` precisions :math:`b_{nmd}` (on ``ny.rows`` only
        if the split is restricted to them; every other point must have ``b = 0``).
    """
    a, b = A.T, b_m.T
    if ny.rows is not None:
        a, b = a[:, ny.rows], b[:, ny.rows]
    w, LR, logdet, quad_R, c, _ = _woodbury(ny, b, a)
    quad = (w * a * a).sum(-1) - quad_R
    trace = (b * ny.resid).sum(-1)
    term = (-0.5 * (quad + logdet + trace)).sum()
    return LowRankFactor(ny=ny, a=a, b=b, w=w, LR=LR, c=c, term=term)


def lowrank_qg(ny: Nystrom, Lambda: torch.Tensor, mu0: torch.Tensor):
    r""":math:`q(\mathbf g_d)` of (4.23)–(4.25) on the Nyström split of :math:`\mathbf K_g`:

    .. math::

        \boldsymbol\mu_g = \tilde{\mathbf K}_g(\boldsymbol\lambda - \tfrac12) + \mu_0,\qquad
        \sigma^2_{g,n} = \big[(\tilde{\mathbf K}_g^{-1}+\boldsymbol\Lambda)^{-1}\big]_{nn} + \Delta_{nn},

    .. math::

        \mathrm{KL} = \tfrac12\Big[\log|\mathbf I+\boldsymbol\Lambda^{1/2}\tilde{\mathbf K}_g\boldsymbol\Lambda^{1/2}|
          - N + \mathrm{tr}(\mathbf I+\boldsymbol\Lambda^{1/2}\tilde{\mathbf K}_g\boldsymbol\Lambda^{1/2})^{-1}
          + (\boldsymbol\lambda-\tfrac12)^\top\tilde{\mathbf K}_g(\boldsymbol\lambda-\tfrac12)\Big]

    (= KL(q(u)‖p(u)) in whitened inducing coordinates; the same formula as the dense B.17).
    Returns a :class:`LowRankQG` carrying the split for prediction.
    """
    lam = Lambda.T  # [D, N]
    N = lam.shape[1]
    w, LR, logdet, _, _, h = _woodbury(ny, lam, want_h=True)
    s = 1.0 + ny.delta * lam
    var = h / s**2 + ny.delta / s + ny.resid
    u = lam - 0.5
    Utu = u @ ny.U  # [D, r]
    mean = Utu @ ny.U.T + ny.delta * u + mu0[:, None]
    tr = (1.0 / s - lam * h / s**2).sum(-1)
    quad = (Utu * Utu).sum(-1) + ny.delta * (u * u).sum(-1)
    kl = 0.5 * (logdet - N + tr + quad)
    mean, var = mean.T, var.T
    return LowRankQG(mean=mean, var=var, e_inv=torch.exp(-mean + 0.5 * var), kl=kl, ny=ny, LR=LR, w=w, Utu=Utu)


def lowrank_qg_predictive(qg) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(basis [r], coef [D, r], Q [D, r, r])`` of a low-rank :math:`q(\\mathbf g)`:
    ``μ_g* = k_*·coef + μ0``, ``σ²_g* = k** − kᵀQk``."""
    ny = qg.ny
    coef = torch.linalg.solve_triangular(ny.Lpp.T, qg.Utu.T, upper=True).T
    return ny.piv, coef, _predictive_q(ny, qg.LR)


def lowrank_qg_cov(qg, Kg: torch.Tensor) -> torch.Tensor:
    """Full covariance ``[D, N, N]`` of a low-rank :math:`q(\\mathbf g)` (``Kg`` the exact Gram)."""
    return Kg - _sandwich(qg.ny, qg.w, qg.LR)


class LowRankQG(QG):
    """A :class:`~bdi_ppl.mhgp.collapsed.terms.QG` on the Nyström split (:func:`lowrank_qg`): the same moments,
    with prediction and the dense covariance from the split."""

    def predictive(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return lowrank_qg_predictive(self)

    def dense_cov(self, Kg: torch.Tensor) -> torch.Tensor:
        return lowrank_qg_cov(self, Kg)
