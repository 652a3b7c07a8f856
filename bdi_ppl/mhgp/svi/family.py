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

__all__ = ["SparseGP", "KernelParts", "inducing_chol", "kernel_parts", "marginals", "kl_whitened", "site_stats",
           "conjugate_stats", "noise_sites", "from_natural", "predictive_parts"]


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


def site_stats(A: torch.Tensor, prec: torch.Tensor, shift: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    r"""Gaussian sites :math:`\exp(-\tfrac12 p_{nd} f_{nd}^2 + h_{nd} f_{nd})` of a batch in q(w)'s natural
    parameters: ``(A diag(p_d) Aᵀ [D, P, P], A h_d [D, P])`` for ``A [P, B]``, site precisions ``prec [B, D]`` and
    shifts ``shift [B, D]``; see :func:`from_natural`."""
    return (A[None] * prec.T[:, None, :]) @ A.T, shift.T @ A.T


def conjugate_stats(A: torch.Tensor, b: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    r"""A batch's conjugate statistics for q(w): ``(A diag(b_d) Aᵀ [D, P, P], A (b_d ∘ y_d) [D, P])`` for
    ``A [P, B]``, precisions ``b [B, D]`` (``r_nm E[e^{-g_nd}]``) and targets ``y [B, D]``: the data's part of the
    natural parameters of the optimal q(w) (B.2)–(B.4) in this family; see :func:`from_natural`."""
    return site_stats(A, b, b * y)


def noise_sites(mean_g: torch.Tensor, var_g: torch.Tensor, rss: torch.Tensor,
                mu0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    r"""The noise GP's Gaussian sites at a batch (conjugate-computation VI, Khan & Lin 2017): with
    :math:`R_{nd} = \sum_m r_{nm}\big((a_{nd}-\mu^{(m)}_{f,nd})^2 + \sigma^{2(m)}_{f,nd}\big)` (``rss [B, D]``),
    the expected log-likelihood in :math:`g_{nd}` is
    :math:`E = -\tfrac12\mu_{g} - \tfrac12 R\,e^{-\mu_g + \sigma^2_g/2}`, and the site matching its gradients
    in the marginal's mean and variance has precision :math:`p = -2\,\partial E/\partial\sigma^2_g =
    \tfrac12 R\,e^{-\mu_g+\sigma^2_g/2} \ge 0` and shift :math:`p\,(\mu_g - \mu_0) + \partial E/\partial\mu_g`
    (in the whitened coordinates of g − μ0; the same fixed point as the collapsed engine's λ update (B.5)–(B.7)).
    ``mean_g`` includes μ0. Returns ``(prec, shift)`` ``[B, D]``."""
    p = 0.5 * rss * torch.exp(-mean_g + 0.5 * var_g)
    return p, p * (mean_g - mu0) + (p - 0.5)


def from_natural(Z: torch.Tensor, prec_data: torch.Tensor, shift: torch.Tensor) -> SparseGP:
    r"""q(w) with precision :math:`\mathbf I + ` ``prec_data`` ``[D, P, P]`` and precision-times-mean ``shift``
    ``[D, P]`` (the prior's natural parameters plus the data's, e.g. the sum of :func:`conjugate_stats` over all
    batches)."""
    P = prec_data.shape[-1]
    prec = torch.eye(P, dtype=prec_data.dtype) + 0.5 * (prec_data + prec_data.transpose(-1, -2))
    R = torch.linalg.cholesky(prec)
    return SparseGP(Z=Z, mean=torch.cholesky_solve(shift[..., None], R)[..., 0], prec_tril=R)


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
