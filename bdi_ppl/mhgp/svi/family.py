r"""The sparse (uncollapsed) variational family of the SVI engine: every GP of :class:`~bdi_ppl.mhgp.MHGP`
gets inducing variables at inducing inputs :math:`\mathbf Z` (Titsias 2009; Hensman et al. 2013), whitened.

For one GP with kernel ``k`` and ``D`` independent outputs sharing it, :math:`\mathbf u_d = \mathbf L\mathbf w_d`
with :math:`\mathbf L\mathbf L^\top = \mathbf K_{ZZ}` (jitter included) and
:math:`p(\mathbf w_d) = \mathcal N(\mathbf 0, \mathbf I)`. The family is
:math:`q(\mathbf w_d) = \mathcal N(\mathbf m_d, \mathbf P_d^{-1})`, held by its mean and the Cholesky factor
:math:`\mathbf R_d` of its *precision* :math:`\mathbf P_d = \mathbf R_d\mathbf R_d^\top` (so that a natural-gradient
step, a convex combination of precisions, stays positive definite), and
:math:`q(f_d) = \int p(f_d\mid\mathbf u_d)\,q(\mathbf u_d)\,d\mathbf u_d`. With
:math:`\mathbf a(\mathbf s) = \mathbf L^{-1}\mathbf k_Z(\mathbf s)`, the marginal at a state is

.. math::

    \mathbb E[f_d(\mathbf s)] = \mathbf a^\top\mathbf m_d,\qquad
    \mathrm{Var}[f_d(\mathbf s)] = k(\mathbf s, \mathbf s) - \|\mathbf a\|^2 + \|\mathbf R_d^{-1}\mathbf a\|^2,

and :math:`\mathrm{KL}(q(\mathbf u_d)\|p(\mathbf u_d)) = \tfrac12\big[\mathrm{tr}\,\mathbf P_d^{-1} +
\mathbf m_d^\top\mathbf m_d - P + \log|\mathbf P_d|\big]`. A prediction is the same marginal at a new state, in the
predictor's basis form ``k_*·coef`` and ``k** − k_*ᵀ Q k_*`` with ``coef = L^{-T} m``,
``Q = L^{-T}(I − P^{-1})L^{-1}``
((4.31), (4.33) and (4.28), (4.29) in this family).

The noise GP's marginals add the prior mean :math:`\mu_{0d}` (4.17). Everything is float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bdi_ppl.mhgp.collapsed.terms import JITTER

__all__ = ["SparseGP", "KernelParts", "inducing_chol", "kernel_parts", "marginals", "kl_whitened", "conjugate_update",
           "predictive_parts"]


@dataclass
class SparseGP:
    """Whitened q(u) of one GP with ``D`` outputs: inducing inputs ``Z [P, Q]`` (fixed during a fit), means
    ``mean [D, P]`` and the lower Cholesky factors ``prec_tril [D, P, P]`` of the precisions of q(w)."""

    Z: torch.Tensor
    mean: torch.Tensor
    prec_tril: torch.Tensor

    @classmethod
    def prior(cls, Z: torch.Tensor, D: int) -> SparseGP:
        """q(u) = p(u): zero mean, unit precision."""
        P = Z.shape[0]
        eye = torch.eye(P, dtype=Z.dtype).expand(D, P, P).clone()
        return cls(Z=Z, mean=Z.new_zeros(D, P), prec_tril=eye)

    @property
    def num_inducing(self) -> int:
        return int(self.Z.shape[0])

    def detach(self) -> SparseGP:
        return SparseGP(self.Z.detach(), self.mean.detach(), self.prec_tril.detach())


@dataclass
class KernelParts:
    """``L = chol(K_ZZ + δI) [P, P]``, ``A = L⁻¹ K_ZX [P, B]`` and ``k(x, x) [B]`` of one kernel at a batch ``X``."""

    L: torch.Tensor
    A: torch.Tensor
    kxx: torch.Tensor


def inducing_chol(kernel, Z: torch.Tensor) -> torch.Tensor:
    """``L = chol(K_ZZ + δI) [P, P]``, the whitening factor of the inducing variables."""
    return torch.linalg.cholesky(kernel(Z).to_dense() + JITTER * torch.eye(Z.shape[0], dtype=Z.dtype))


def kernel_parts(kernel, Z: torch.Tensor, X: torch.Tensor, L: torch.Tensor | None = None) -> KernelParts:
    """The kernel quantities the marginals need (``L`` may be passed when it is already known)."""
    if L is None:
        L = inducing_chol(kernel, Z)
    # the jitter is part of the prior (a white process of variance δ, as in the collapsed engine's K + δI): an inducing
    # input that is also a batch input shares it
    Kzx = kernel(Z, X).to_dense() + JITTER * (torch.cdist(Z, X) == 0).to(Z.dtype)
    A = torch.linalg.solve_triangular(L, Kzx, upper=False)
    kxx = kernel(X, diag=True) + JITTER
    return KernelParts(L=L, A=A, kxx=kxx)


def marginals(q: SparseGP, parts: KernelParts, cov: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Mean and variance ``[B, D]`` of q(f) at the batch of ``parts`` (see the module docstring); ``cov`` is
    :math:`\mathbf P^{-1}` ``[D, P, P]`` when the caller has it (one ``P × P`` inverse per step instead of a
    triangular solve per batch point)."""
    A = parts.A
    mean = q.mean @ A  # [D, B]
    cov = torch.cholesky_inverse(q.prec_tril) if cov is None else cov  # P⁻¹ [D, P, P]
    var = parts.kxx - (A * A).sum(0) + (A * (cov @ A)).sum(-2)  # [D, B]
    return mean.T, var.clamp_min(1e-12).T


def kl_whitened(q: SparseGP) -> torch.Tensor:
    """``Σ_d KL(q(u_d) ‖ p(u_d))`` (scalar)."""
    R = q.prec_tril
    P = R.shape[-1]
    eye = torch.eye(P, dtype=R.dtype).expand_as(R)
    Rinv = torch.linalg.solve_triangular(R, eye, upper=False)
    tr = (Rinv * Rinv).sum((-2, -1))
    logdet_prec = 2.0 * torch.log(torch.diagonal(R, dim1=-2, dim2=-1)).sum(-1)
    return 0.5 * (tr + (q.mean * q.mean).sum(-1) - P + logdet_prec).sum()


def conjugate_update(q: SparseGP, A: torch.Tensor, b: torch.Tensor, y: torch.Tensor, scale: float,
                     rho: float) -> SparseGP:
    r"""A natural-gradient step of size ``rho`` on q(w) for the Gaussian terms of a batch: with precisions
    ``b [B, D]`` (``r_nm E[e^{-g_nd}]``), targets ``y [B, D]`` and the batch's weight ``scale`` (``N/B``), the
    optimum of the bound in q(w) for these data repeated ``scale`` times is

    .. math::

        \hat{\mathbf P}_d = \mathbf I + s\,\mathbf A\,\mathrm{diag}(\mathbf b_d)\mathbf A^\top,\qquad
        \hat{\mathbf P}_d\hat{\mathbf m}_d = s\,\mathbf A(\mathbf b_d\circ\mathbf y_d),

    and the step moves the natural parameters ``(P, P m)`` by ``rho`` towards it (``rho = 1`` with the full
    batch is the closed-form update (B.2)–(B.4) in this family)."""
    Aw = A[None] * (b.T * scale)[:, None, :]  # [D, P, B]
    P_hat = torch.eye(A.shape[0], dtype=A.dtype) + Aw @ A.T  # [D, P, P]
    h_hat = (Aw * y.T[:, None, :]).sum(-1)  # [D, P]
    R = q.prec_tril
    P_cur = R @ R.transpose(-1, -2)
    h_cur = (P_cur @ q.mean[..., None])[..., 0]
    P_new = (1.0 - rho) * P_cur + rho * P_hat
    h_new = (1.0 - rho) * h_cur + rho * h_hat
    R_new = torch.linalg.cholesky(0.5 * (P_new + P_new.transpose(-1, -2)))
    mean = torch.cholesky_solve(h_new[..., None], R_new)[..., 0]
    return SparseGP(Z=q.Z, mean=mean, prec_tril=R_new)


def predictive_parts(q: SparseGP, L: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(coef [D, P], Q [D, P, P])`` on the basis ``Z``: a new state's mean is ``k_*·coef`` and its latent
    variance ``k** − k_*ᵀ Q k_*``."""
    Linv = torch.linalg.solve_triangular(L, torch.eye(L.shape[0], dtype=L.dtype), upper=False)  # L⁻¹
    coef = q.mean @ Linv  # m L⁻¹ = (L⁻ᵀ m)ᵀ
    R = q.prec_tril
    eye = torch.eye(L.shape[0], dtype=L.dtype).expand_as(R)
    Rinv = torch.linalg.solve_triangular(R, eye, upper=False)
    S = Rinv.transpose(-1, -2) @ Rinv  # P⁻¹
    Q = Linv.T @ (eye - S) @ Linv
    return coef, Q
