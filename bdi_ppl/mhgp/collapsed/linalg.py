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

:func:`woodbury_terms` does the same for the low-rank (Nyström) bound of ``collapsed.lowrank``: with
:math:`\mathbf R_d = \mathbf I + \mathbf U^\top\mathbf W_d\mathbf U`, :math:`\mathbf v_d =
\mathbf U^\top(\mathbf w_d\circ\mathbf a_d)`, :math:`\mathbf m_d = \mathbf R_d^{-1}\mathbf v_d`,
:math:`\mathbf P_d = \mathbf U\mathbf R_d^{-1}` and :math:`h_{dn} = [\mathbf P_d]_n\cdot\mathbf U_n`,

.. math::

    \frac{\partial\log|\mathbf R_d|}{\partial\mathbf U} = 2\mathbf W_d\mathbf P_d,\quad
    \frac{\partial\log|\mathbf R_d|}{\partial w_{dn}} = h_{dn};\qquad
    \frac{\partial\,\mathbf v_d^\top\mathbf m_d}{\partial\mathbf U}
        = 2\big(\mathbf w_d\circ(\mathbf a_d - \mathbf U\mathbf m_d)\big)\mathbf m_d^\top,\quad
    \frac{\partial\,\mathbf v_d^\top\mathbf m_d}{\partial w_{dn}}
        = 2a_{dn}(\mathbf U\mathbf m_d)_n - (\mathbf U\mathbf m_d)_n^2;

and for an upstream gradient :math:`\boldsymbol\gamma_d` of :math:`\mathbf h_d`, with
:math:`\mathbf Q_d = \mathbf P_d^\top\boldsymbol\Gamma_d\mathbf P_d`: :math:`\partial_{\mathbf U} =
2\boldsymbol\Gamma_d\mathbf P_d - 2\mathbf W_d\mathbf U\mathbf Q_d` and :math:`\partial_{w_{dn}} =
-[\mathbf U\mathbf Q_d\mathbf U^\top]_{nn}`. Each is one or two ``N × r × r`` products per ``d``, where
autograd through the same forward builds several ``[D, N, r]`` temporaries (measured in
``benchmarks/mhgp_fit.py``'s ``--eval`` cells).
"""

from __future__ import annotations

import torch

__all__ = ["gauss_logdet_quad", "logdet_and_inv_diag", "woodbury_terms"]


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


class _Woodbury(torch.autograd.Function):
    @staticmethod
    def forward(ctx, U: torch.Tensor, w: torch.Tensor, a: torch.Tensor | None, want_h: bool):
        r = U.shape[-1]
        X = U.unsqueeze(0) * w.sqrt().unsqueeze(-1)  # [D, N, r]  W½U
        LR = torch.linalg.cholesky(torch.eye(r, dtype=U.dtype) + X.mT @ X)
        del X
        logdet = 2.0 * torch.log(LR.diagonal(dim1=-2, dim2=-1)).sum(-1)
        Rinv = torch.cholesky_inverse(LR)
        quad = c = m = P = h = None
        if a is not None:
            v = (w * a) @ U  # [D, r]
            c = torch.linalg.solve_triangular(LR, v.unsqueeze(-1), upper=False).squeeze(-1)
            m = (Rinv @ v.unsqueeze(-1)).squeeze(-1)
            quad = (c * c).sum(-1)
        if want_h:
            P = U @ Rinv  # [D, N, r]
            h = (U * P).sum(-1)
        ctx.save_for_backward(U, w, a, Rinv, m, P)
        ctx.mark_non_differentiable(LR)
        if c is not None:
            ctx.mark_non_differentiable(c)
        return LR, logdet, quad, c, h

    @staticmethod
    def backward(ctx, g_LR, g_logdet, g_quad, g_c, g_h):
        U, w, a, Rinv, m, P = ctx.saved_tensors
        gU, gw = torch.zeros_like(U), torch.zeros_like(w)
        if (g_logdet is not None or g_h is not None) and P is None:
            P = U @ Rinv
        if g_logdet is not None:
            gU = gU + 2.0 * ((g_logdet[:, None] * w).unsqueeze(-1) * P).sum(0)
            gw = gw + g_logdet[:, None] * (U * P).sum(-1)
        if g_quad is not None and a is not None:
            Um = m @ U.T  # [D, N]
            gU = gU + (2.0 * g_quad[:, None] * w * (a - Um)).T @ m
            gw = gw + g_quad[:, None] * (2.0 * a * Um - Um * Um)
        if g_h is not None:
            GP = g_h.unsqueeze(-1) * P
            UQ = U @ (P.mT @ GP)  # [D, N, r]
            gU = gU + (2.0 * GP - 2.0 * w.unsqueeze(-1) * UQ).sum(0)
            gw = gw - (U * UQ).sum(-1)
        return gU, gw, None, None


def woodbury_terms(U: torch.Tensor, w: torch.Tensor, a: torch.Tensor | None = None, want_h: bool = False):
    r"""The Woodbury pieces of a low-rank factor, with a hand-written backward (module docstring).

    :param U: ``[N, r]`` Nyström factor :math:`\mathbf U` (shared by every ``d``).
    :param w: ``[D, N]`` nonnegative weights :math:`w_{dn}`.
    :param a: ``[D, N]`` targets (no gradient), or ``None`` (no quadratic form).
    :param want_h: also return :math:`h_{dn} = \mathbf U_n\mathbf R_d^{-1}\mathbf U_n^\top`.
    :returns: ``(L_R [D, r, r], log|R| [D], vᵀR⁻¹v [D] or None, c = L_R⁻¹v [D, r] or None, h [D, N] or None)``;
        differentiable in ``U`` and ``w`` through ``log|R|``, ``vᵀR⁻¹v`` and ``h`` (``L_R`` and ``c`` are
        returned without gradient).
    """
    return _Woodbury.apply(U, w, a, want_h)
