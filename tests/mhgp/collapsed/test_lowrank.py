"""The Nyström low-rank path of the MHGP bound (``collapsed.lowrank``) against the exact dense path:
identities on the Nyström Gram, the lower-bound property and its stated tolerance, gradients,
predictions, monotone updates, and the safeguarded M-step."""

from __future__ import annotations

import numpy as np
import pyro
import pytest
import torch

from bdi_ppl.mhgp.collapsed.bound import collapsed_bound
from bdi_ppl.mhgp.collapsed.cavi import update_resp, update_sticks
from bdi_ppl.mhgp.collapsed.em import _objective, e_step, m_step, make_engine
from bdi_ppl.mhgp.collapsed.lowrank import lowrank_f_factor, lowrank_qg, nystrom, select_pivots
from bdi_ppl.mhgp.collapsed.terms import JITTER, f_factor, f_marginals, qg_moments
from bdi_ppl.mhgp.hyper import torch_threads
from bdi_ppl.mhgp.model import MHGP

DT = torch.float64
#: The stated tolerance of the default low-rank path (rank_tol = 1e-8): exact − low-rank bound, in nats.
BOUND_TOL = 1e-3


@pytest.fixture(autouse=True)
def _one_thread():
    with torch_threads(1):
        yield


def branches(N: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two 2-D trajectories (through y > 0 and y < 0) with 2-D velocity actions: smooth, low-rank data."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 10, N // 2)
    S, A = [], []
    for sign in (1.0, -1.0):
        y = sign * 2.0 * np.sin(np.pi * x / 10)
        S.append(np.stack([x, y], 1))
        A.append(np.stack([np.full_like(x, 0.2), sign * 0.2 * np.pi / 5 * np.cos(np.pi * x / 10)], 1))
    S, A = np.concatenate(S), np.concatenate(A)
    return S, A + 0.01 * (1 + S[:, :1] / 5) * rng.normal(size=A.shape)


def lowrank_model(N=300, M=3, het=True, max_iter=3, **kw) -> MHGP:
    S, A = branches(N)
    return MHGP(M, heteroscedastic=het, seed=0, max_iter=max_iter, lowrank_min_points=0, **kw).fit(S, A)


def dense_bound(m: MHGP) -> float:
    with m.exact():
        return m.elbo()


def test_lowrank_path_is_used_and_cheap():
    m = lowrank_model()
    ranks = m.ranks
    assert all(r is not None and r < 100 for r in ranks["f"]) and 0 < ranks["g"] < 100, ranks


def test_factor_equals_dense_factor_on_the_nystrom_gram():
    """On K̃ = UUᵀ + δI the Woodbury factor reproduces the dense one; the Titsias trace and the
    residual variance are the only differences from the dense path."""
    m = lowrank_model(max_iter=1)
    S, A = m._S, m._A
    rng = torch.Generator().manual_seed(0)
    with torch.no_grad(), m._hyper_values():
        k = m.kernel_f[0]
        ny = nystrom(k, S, select_pivots(k, S, 1e-8, 300), JITTER)
        Kt = ny.dense()
        b = torch.rand(S.shape[0], 2, generator=rng, dtype=DT) * 100
        b[:40] = 0.0  # pruned points contribute nothing
        lf, df = lowrank_f_factor(ny, A, b), f_factor(Kt, A, b, fast=False)
        trace = -0.5 * float((b.T * ny.resid).sum())
        assert float(lf.term) == pytest.approx(float(df.term) + trace, rel=1e-10, abs=1e-8)
        (lm, lv), (dm, dv) = lf.marginals(), f_marginals(Kt, df)
        assert torch.allclose(lm, dm, atol=1e-9, rtol=1e-9)
        assert torch.allclose(lv - ny.resid[:, None], dv, atol=1e-12, rtol=1e-8)
        cov = lf.dense_cov(Kt + torch.diag(ny.resid))
        assert torch.allclose(cov.diagonal(dim1=-2, dim2=-1).T, lv, atol=1e-10)


def test_qg_equals_dense_qg_on_the_nystrom_gram():
    m = lowrank_model(max_iter=1)
    S = m._S
    lam = torch.as_tensor(np.random.default_rng(1).uniform(0.1, 2.0, (S.shape[0], 2)), dtype=DT)
    mu0 = torch.tensor([-3.0, -4.0], dtype=DT)
    with torch.no_grad(), m._hyper_values():
        ny = nystrom(m.kernel_g, S, select_pivots(m.kernel_g, S, 1e-8, 300), JITTER)
        lq, dq = lowrank_qg(ny, lam, mu0), qg_moments(ny.dense(), lam, mu0, fast=False)
        assert torch.allclose(lq.mean, dq.mean, atol=1e-10)
        assert torch.allclose(lq.var - ny.resid[:, None], dq.var, atol=1e-12, rtol=1e-8)
        assert torch.allclose(lq.kl, dq.kl, rtol=1e-9)
        cov = lq.dense_cov(ny.dense() + torch.diag(ny.resid))
        assert torch.allclose(cov.diagonal(dim1=-2, dim2=-1).T, lq.var, atol=1e-10)


@pytest.mark.parametrize("het", [True, False], ids=["het", "homo"])
def test_lowrank_bound_is_a_lower_bound_within_tolerance(het):
    """Exact ≥ low-rank at every tolerance (Titsias), and within BOUND_TOL at the default one."""
    m = lowrank_model(het=het, max_iter=4)
    exact = dense_bound(m)
    assert 0.0 <= exact - m.elbo() < BOUND_TOL, (exact, m.elbo())
    gaps = []
    for tol in (1e-2, 1e-4):
        m.rank_tol = tol
        m.refresh_pivots()
        gaps.append(exact - m.elbo())
    assert all(g >= -1e-9 * abs(exact) for g in gaps), gaps
    assert gaps[0] > BOUND_TOL  # a loose tolerance visibly costs bound: the check can fail


def test_gradients_match_the_dense_path():
    """M-step gradients agree to 0.5 % of the largest component (measured: ≤ 0.2 %, on a kernel
    lengthscale; the Nyström split itself depends on the hyperparameters)."""
    m = lowrank_model(max_iter=2)

    def grads():
        with pyro.settings.context(module_local_params=True):
            loss = -m._bound().total
            params = [p for p in m.parameters() if p.requires_grad]
            g = torch.autograd.grad(loss, params, allow_unused=True)
        return torch.cat([x.reshape(-1) for x in g if x is not None])

    g_lr = grads()
    with m.exact():
        g_dense = grads()
    assert torch.allclose(g_lr, g_dense, rtol=0.0, atol=5e-3 * float(g_dense.abs().max()))


def test_predictions_match_the_dense_path():
    """Where a component has data the split is as good as exact; where it has none its pivots are
    sparse (they follow the component's precisions), so its prediction there is only close."""
    m = lowrank_model(max_iter=3)
    x = np.linspace(0.3, 9.7, 25)
    y = 2.0 * np.sin(np.pi * x / 10)
    X = np.concatenate([np.stack([x, y], 1), np.stack([x, -y], 1)])  # on both demonstrated branches
    p_lr = m.predict(X)
    with m.exact():
        p_dense = m.predict(X)
    assert np.array_equal(p_lr.selected, p_dense.selected)
    i, sel = np.arange(len(X)), p_dense.selected
    assert np.allclose(p_lr.mean[sel, i], p_dense.mean[sel, i], atol=1e-5)
    assert np.allclose(p_lr.var[sel, i], p_dense.var[sel, i], rtol=1e-4, atol=1e-9)
    assert np.allclose(p_lr.mean, p_dense.mean, atol=1e-3)  # every component, anywhere on the branches
    assert np.allclose(p_lr.g_mean, p_dense.g_mean, atol=1e-5)


def test_closed_form_updates_never_lower_the_lowrank_bound():
    m = lowrank_model(max_iter=1)
    rng = np.random.default_rng(3)
    r = rng.dirichlet(np.ones(3), m._S.shape[0])
    m.r = torch.as_tensor(r, dtype=DT)
    with torch.no_grad(), m._hyper_values():
        Kf, qg, beta = m._grams_f(), m._qg(), m.beta
        m.beta_a, m.beta_b = update_sticks(m.r, beta)
        bv = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta)
        values = [float(bv.total)]
        for _ in range(6):
            m.r = update_resp(m._A, bv.factors, qg, m.beta_a, m.beta_b, prune_tol=0.0)
            values.append(float(collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta).total))
            m.beta_a, m.beta_b = update_sticks(m.r, beta)
            bv = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta)
            values.append(float(bv.total))
    assert all(b >= a - 1e-9 * abs(a) for a, b in zip(values, values[1:], strict=False)), values


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
def test_m_step_never_lowers_the_objective(optimizer):
    S, A = branches(40)
    m = MHGP(2, seed=0, optimizer=optimizer).setup(S, A)
    engine = make_engine(m)
    for _ in range(4):
        e_step(m)
        before = _objective(m)
        after = m_step(m, engine)
        assert after >= before and after == pytest.approx(_objective(m), rel=1e-12)


def test_fit_history_is_monotone_and_lbfgs_beats_adam():
    """Dense path: the bound never decreases across loops; on these data L-BFGS reaches a higher bound
    than Adam in the same number of loops."""
    S, A = branches(60)
    lb = MHGP(2, seed=0, max_iter=8).fit(S, A)
    h = np.array(lb.history)
    assert np.all(np.diff(h) >= -1e-9 * np.abs(h[:-1])), h
    ad = MHGP(2, seed=0, max_iter=8, optimizer="adam").fit(S, A)
    assert lb.elbo() > ad.elbo()


def test_bad_settings():
    with pytest.raises(ValueError, match="rank_tol"):
        MHGP(2, rank_tol=-1.0)
    with pytest.raises(ValueError, match="optimizer"):
        MHGP(2, optimizer="sgd")


def test_pivots_on_demand_equal_dense_pivots(monkeypatch):
    """Large N evaluates kernel columns on demand; the pivots are the same as from the full Gram."""
    import bdi_ppl.mhgp.collapsed.lowrank as lr

    S = torch.as_tensor(branches(200)[0], dtype=DT)
    m = MHGP(2).setup(S.numpy(), np.zeros((200, 1)))
    with torch.no_grad():
        k = m.kernel_f[0]
        k.base_kernel.lengthscale = 2.0
        dense = select_pivots(k, S, 1e-8, 200)
        dense_capped = select_pivots(k, S, 1e-8, 3)
        monkeypatch.setattr(lr, "DENSE_PIVOT_MAX_N", 0)
        lazy = lr.select_pivots(k, S, 1e-8, 200)
        capped = lr.select_pivots(k, S, 1e-8, 3)
    # the same pivots (symmetric data: ties may be broken in another order by round-off)
    assert torch.equal(dense.sort().values, lazy.sort().values) and 3 < dense.numel() < 100
    assert dense_capped is None  # more than max_rank pivots needed → the caller uses the dense path
    assert torch.equal(capped, lazy[:3])  # … unless N is too large for it: then the first max_rank pivots


def test_m_step_survives_a_failing_factorisation(monkeypatch):
    """A trial point that breaks a Cholesky factorisation at every step length undoes the M-step instead
    of ending the fit."""
    import bdi_ppl.mhgp.collapsed.em as em

    S, A = branches(40)
    m = MHGP(2, seed=0).setup(S, A)
    engine = make_engine(m)
    e_step(m)
    before = [p.detach().clone() for p in em.m_step_parameters(m)]
    objective = _objective(m)

    def broken(steps):  # leaves the parameters at a far worse point, then fails
        with torch.no_grad():
            for p in em.m_step_parameters(m):
                p.sub_(20.0)
        raise torch.linalg.LinAlgError("not positive-definite")

    monkeypatch.setattr(engine, "run", broken)
    assert m_step(m, engine) == objective
    assert all(torch.equal(a, p) for a, p in zip(before, em.m_step_parameters(m), strict=True))


def test_m_step_retries_with_a_shorter_step_after_a_failing_trial_point(monkeypatch):
    """If the first L-BFGS step breaks a factorisation, the M-step restarts from its initial point with a
    10× shorter step (and then 100×) rather than being undone, so EM does not stall where it stands (the
    failure that stopped UHGP-BDI's wall_complex fits after 4 loops at 14,464 nats; README)."""
    import bdi_ppl.mhgp.collapsed.em as em

    S, A = branches(40)
    m = MHGP(2, seed=0).setup(S, A)
    engine = make_engine(m)
    e_step(m)
    objective = _objective(m)
    real, tried = engine.run, []

    def fragile(steps):  # a long first step lands on a point where a factorisation fails
        tried.append(engine.lr)
        if engine.lr >= 1.0:
            with torch.no_grad():
                for p in em.m_step_parameters(m):
                    p.sub_(20.0)
            raise torch.linalg.LinAlgError("not positive-definite")
        real(steps)

    monkeypatch.setattr(engine, "run", fragile)
    after = m_step(m, engine)
    assert tried == [1.0, pytest.approx(0.1)] and engine.lr == 1.0
    assert after > objective and after == pytest.approx(_objective(m), rel=1e-12)


def test_weighted_pivots_follow_the_precisions():
    """Weighted pivots: none where the weight is zero, the trace term ½Σ w Δ within the tolerance (nats),
    and fewer pivots for a factor that has data on one branch only."""
    S = torch.as_tensor(branches(300)[0], dtype=DT)
    m = MHGP(2).setup(S.numpy(), np.zeros((300, 1)))
    k = m.kernel_f[0]
    with torch.no_grad():
        k.base_kernel.lengthscale, k.outputscale = 1.0, 1.0
        w = torch.full((300,), 1e3, dtype=DT)
        w_half = torch.where(S[:, 1] > 0, w, torch.zeros_like(w))  # one branch only (y > 0)
        both = select_pivots(k, S, 1e-6, 300, weights=w)
        half = select_pivots(k, S, 1e-6, 300, weights=w_half)
        assert bool((S[half, 1] > 0).all())
        assert half.numel() < 0.7 * both.numel(), (half.numel(), both.numel())
        for piv, wt in ((both, w), (half, w_half)):
            resid = nystrom(k, S, piv, JITTER).resid
            assert 0.5 * float((wt * resid).sum()) <= 1e-6


def test_weighted_pivots_on_the_support_equal_the_loop_on_every_point():
    """``select_pivots`` runs the greedy loop on the points of positive weight only; the pivots (and the
    cap) are those of the same loop over all points, where a zero-weight point is never chosen."""
    import bdi_ppl.mhgp.collapsed.lowrank as lr

    S = torch.as_tensor(branches(300)[0], dtype=DT)
    m = MHGP(2).setup(S.numpy(), np.zeros((300, 1)))
    k = m.kernel_f[0]
    with torch.no_grad():
        k.base_kernel.lengthscale, k.outputscale = 1.0, 1.0
        w = torch.where(S[:, 1] > 0, torch.linspace(1.0, 1e3, 300, dtype=DT), torch.zeros(300, dtype=DT))
        for max_rank in (300, 4):
            every, capped = lr._pivoted_cholesky(k, S, 0.5 * w, 1e-6, max_rank)
            support = select_pivots(k, S, 1e-6, max_rank, weights=w, dense_fallback=False)
            assert support.tolist() == every and capped == (max_rank == 4)
            assert every and all(float(w[j]) > 0 for j in every)


def test_no_dense_fallback_above_the_dense_limit(monkeypatch):
    """Above ``DENSE_PIVOT_MAX_N`` a failing pivot block raises (an M-step trial point is undone) instead of
    allocating an ``N × N`` Gram; below it the exact dense path takes over."""
    import bdi_ppl.mhgp.collapsed.grams as alg

    m = lowrank_model(max_iter=1)
    monkeypatch.setattr(alg, "nystrom", lambda *a, **k: None)
    assert all(isinstance(g, torch.Tensor) and g.shape == (300, 300) for g in m._grams_f())
    monkeypatch.setattr(alg, "DENSE_PIVOT_MAX_N", 100)
    with pytest.raises(torch.linalg.LinAlgError):
        m._grams_f()


def test_rank_budget_caps_every_factor():
    m = lowrank_model(max_iter=2, max_rank=5)
    ranks = m.ranks
    assert all(r is not None and r <= 5 for r in ranks["f"]) and ranks["g"] <= 5, ranks
    assert dense_bound(m) - m.elbo() > 0.0  # still a lower bound of the exact one, now a looser one
    with pytest.raises(ValueError, match="max_rank"):
        MHGP(2, max_rank=0)


def test_support_only_bound_is_the_same_bound():
    """The M-step evaluates each component's factor on its support only: the same value (points with
    ``r_nm = 0`` contribute nothing), fewer rows."""
    m = lowrank_model(max_iter=3)
    with torch.no_grad():
        m.r[:150, 0] = 0.0  # one component gives up half of the points
        m.r = m.r / m.r.sum(1, keepdim=True)
    with torch.no_grad(), m._hyper_values():
        full = m._grams_f()
        part = m._grams_f(support_only=True)
        args = (m._A, m.r, m.beta_a, m.beta_b, m._qg(), m.beta)
        assert part[0].U.shape[0] == 150 and full[0].U.shape[0] == 300
        assert float(collapsed_bound(part, *args).total) == pytest.approx(float(collapsed_bound(full, *args).total),
                                                                          rel=1e-11)
    with pytest.raises(ValueError, match="marginals"):
        collapsed_bound(part, *args).factors[0].marginals()
