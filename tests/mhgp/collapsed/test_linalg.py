"""Hand-written backward passes of the bound's Cholesky terms, and the M-step helpers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bdi_ppl.mhgp.collapsed.bound import collapsed_bound
from bdi_ppl.mhgp.collapsed.em import e_step, lambda_fixed_point
from bdi_ppl.mhgp.collapsed.linalg import gauss_logdet_quad, logdet_and_inv_diag, woodbury_terms
from bdi_ppl.mhgp.collapsed.terms import qg_moments
from bdi_ppl.mhgp.model import MHGP

DT = torch.float64


def _spd(B: int, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    X = torch.randn(B, n, n, generator=g, dtype=DT)
    return X @ X.mT + n * torch.eye(n, dtype=DT)


def test_gradcheck_custom_backward():
    sym = lambda W: 0.5 * (W + W.mT)  # noqa: E731
    C = _spd(2, 6).requires_grad_()
    y = torch.randn(2, 6, dtype=DT, requires_grad=True)
    f1 = lambda W, y: (lambda o: o[0].sum() + (o[2] ** 2).sum())(gauss_logdet_quad(sym(W), y))  # noqa: E731
    f2 = lambda W: (lambda o: 1.3 * o[0].sum() + (o[1] * torch.arange(6.0)).sum())(  # noqa: E731
        logdet_and_inv_diag(sym(W))
    )
    assert torch.autograd.gradcheck(f1, (C, y))
    assert torch.autograd.gradcheck(f2, (C,))


@pytest.mark.parametrize("with_a, want_h", [(True, True), (True, False), (False, True)])
def test_woodbury_terms_values_and_gradcheck(with_a, want_h):
    """``woodbury_terms`` against the plain formulas (log|R|, vᵀR⁻¹v, diag(UR⁻¹Uᵀ)) and its hand-written
    backward against finite differences, for every combination of outputs the low-rank bound uses."""
    g = torch.Generator().manual_seed(1)
    U = torch.randn(9, 4, generator=g, dtype=DT, requires_grad=True)
    w = (torch.rand(2, 9, generator=g, dtype=DT) + 0.1).requires_grad_()
    a = torch.randn(2, 9, generator=g, dtype=DT) if with_a else None
    LR, logdet, quad, c, h = woodbury_terms(U, w, a, want_h)
    R = torch.eye(4, dtype=DT) + (U.T * w[:, None, :]) @ U
    assert torch.allclose(LR @ LR.mT, R) and torch.allclose(logdet, torch.logdet(R))
    if with_a:
        v = ((w * a) @ U).unsqueeze(-1)
        assert torch.allclose(quad, (v.mT @ torch.linalg.solve(R, v)).flatten())
        assert torch.allclose(c, torch.linalg.solve_triangular(LR, v, upper=False).squeeze(-1))
    if want_h:
        assert torch.allclose(h, torch.diagonal(U @ torch.linalg.solve(R, U.T.expand(2, -1, -1)), dim1=-2, dim2=-1))
    weights = torch.arange(18.0, dtype=DT).view(2, 9)

    def f(U, w):
        _, ld, q, _, hh = woodbury_terms(U, w, a, want_h)
        out = 1.3 * ld.sum()
        if q is not None:
            out = out + (q * torch.tensor([0.7, -1.1], dtype=DT)).sum()
        return out + ((hh * weights).sum() if hh is not None else 0.0)

    assert torch.autograd.gradcheck(f, (U, w))


def test_fast_and_plain_autograd_agree_on_the_bound_gradient():
    rng = np.random.default_rng(0)
    S, A = rng.normal(size=(20, 2)), rng.normal(size=(20, 2))
    m = MHGP(3, seed=0).setup(S, A)
    grads = []
    lam_value = torch.as_tensor(rng.uniform(0.2, 2, (20, 2)), dtype=DT)
    for fast in (True, False):
        lam = lam_value.clone().requires_grad_()
        with m._hyper_values():
            Kf, Kg = m._gram_f().detach(), m._gram_g().detach()
        qg = qg_moments(Kg, lam, m.mu0.detach(), fast=fast)
        total = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, m.beta.detach(), fast=fast).total
        grads.append(torch.autograd.grad(total, lam)[0])
    assert torch.allclose(grads[0], grads[1], rtol=1e-7, atol=1e-9)


def test_lambda_fixed_point_never_lowers_the_bound():
    rng = np.random.default_rng(1)
    s = rng.uniform(0, 1, (60, 1))
    A = np.sin(3 * s) + 0.1 * 10 ** s * rng.normal(size=s.shape)
    m = MHGP(2, seed=0).setup(s, A)
    for _ in range(4):
        bv, _ = e_step(m)
        before = float(bv.total)
        lambda_fixed_point(m, bv)
        assert m.elbo() >= before - 1e-9
