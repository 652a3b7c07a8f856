r"""Cholesky-based primitives of the MHGP bound with hand-written backward passes.

Autograd through ``torch.linalg.cholesky`` costs several ``N³`` per factor; these functions use the
closed-form matrix derivatives instead and need one ``cholesky_inverse`` (``2N³/3``) per factor:

.. math::

    \frac{\partial}{\partial\mathbf C}\Big[-\tfrac12\mathbf y^\top\mathbf C^{-1}\mathbf y
        - \tfrac12\log|\mathbf C|\Big] = \tfrac12(\boldsymbol\alpha\boldsymbol\alpha^\top - \mathbf C^{-1}),
    \quad \boldsymbol\alpha = \mathbf C^{-1}\mathbf y;
    \qquad
    \frac{\partial\log|\mathbf C|}{\partial\mathbf C} = \mathbf C^{-1},\quad
    \frac{\partial [\mathbf C^{-1}]_{ii}}{\partial\mathbf C} = -\mathbf C^{-1}\mathbf e_i\mathbf e_i^\top\mathbf C^{-1}.

All matrices are symmetric positive definite (``I + B½KB½`` and ``I + Λ½KΛ½``); gradients are
returned symmetric. Batched over leading dimensions.
"""

from __future__ import annotations

import torch

__all__ = ["gauss_logdet_quad", "logdet_and_inv_diag"]


class _GaussLogdetQuad(torch.autograd.Function):
    @staticmethod
    def forward(ctx, C: torch.Tensor, y: torch.Tensor):
        L = torch.linalg.cholesky(C)
        c = torch.linalg.solve_triangular(L, y.unsqueeze(-1), upper=False)
        alpha = torch.linalg.solve_triangular(L.mT, c, upper=True).squeeze(-1)
        value = -0.5 * (c.squeeze(-1) ** 2).sum(-1) - torch.log(L.diagonal(dim1=-2, dim2=-1)).sum(-1)
        ctx.save_for_backward(L, alpha)
        return value, L, alpha

    @staticmethod
    def backward(ctx, g_value, g_L, g_alpha):
        L, alpha = ctx.saved_tensors
        if g_L is not None and torch.any(g_L != 0):
            raise RuntimeError("gauss_logdet_quad: gradients through the returned factor are not supported")
        Cinv = torch.cholesky_inverse(L)
        gv = g_value[..., None, None]
        gC = 0.5 * gv * (alpha[..., :, None] * alpha[..., None, :] - Cinv)
        gy = -g_value[..., None] * alpha
        if g_alpha is not None:  # alpha = C⁻¹ y
            w = (Cinv @ g_alpha.unsqueeze(-1)).squeeze(-1)
            gy = gy + w
            gC = gC - 0.5 * (w[..., :, None] * alpha[..., None, :] + alpha[..., :, None] * w[..., None, :])
        return gC, gy


def gauss_logdet_quad(C: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r"""``(−½ yᵀC⁻¹y − Σ log diag L, L, α = C⁻¹y)`` with ``L = chol(C)``; differentiable in ``C``, ``y``
    (not through ``L``)."""
    return _GaussLogdetQuad.apply(C, y)


class _LogdetInvDiag(torch.autograd.Function):
    @staticmethod
    def forward(ctx, C: torch.Tensor):
        L = torch.linalg.cholesky(C)
        P = torch.cholesky_inverse(L)
        ctx.save_for_backward(P)
        logdet = 2.0 * torch.log(L.diagonal(dim1=-2, dim2=-1)).sum(-1)
        return logdet, P.diagonal(dim1=-2, dim2=-1).clone(), L

    @staticmethod
    def backward(ctx, g_logdet, g_diag, g_L):
        (P,) = ctx.saved_tensors
        if g_L is not None and torch.any(g_L != 0):
            raise RuntimeError("logdet_and_inv_diag: gradients through the returned factor are not supported")
        gC = torch.zeros_like(P)
        if g_logdet is not None:
            gC = gC + g_logdet[..., None, None] * P
        if g_diag is not None:
            gC = gC - (P * g_diag[..., None, :]) @ P
        return gC


def logdet_and_inv_diag(C: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(log|C|, diag(C⁻¹), chol(C))``; differentiable in ``C`` (not through the factor)."""
    return _LogdetInvDiag.apply(C)
