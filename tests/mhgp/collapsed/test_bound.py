"""The analytic MHGP bound against independent estimates (Monte Carlo with torch.distributions and
Pyro's Trace_ELBO on model/guide), each KL term against torch.distributions.kl_divergence, and the
monotonicity of the closed-form updates."""

from __future__ import annotations

import numpy as np
import pyro.poutine as poutine
import pytest
import torch
from torch.distributions import Beta, Categorical, MultivariateNormal, Normal, kl_divergence

from bdi_ppl.mhgp.collapsed.bound import collapsed_bound
from bdi_ppl.mhgp.collapsed.cavi import update_resp, update_sticks
from bdi_ppl.mhgp.collapsed.terms import expected_log_pi, kl_beta, qg_moments, z_terms
from bdi_ppl.mhgp.hyper import torch_threads
from bdi_ppl.mhgp.model import MHGP

DT = torch.float64


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny matrices: single-threaded LAPACK is much faster (and the machine is shared)."""
    with torch_threads(1):
        yield


def _data(N: int, D: int, seed: int):
    rng = np.random.default_rng(seed)
    S = rng.uniform(-2, 2, (N, 1))
    A = np.concatenate([np.sin(2 * S + d) for d in range(D)], 1) * rng.choice([-1, 1], (N, 1))
    return S, A + 0.1 * rng.normal(size=A.shape)


def _fitted(M: int, D: int, het: bool, N: int = 7, seed: int = 0) -> MHGP:
    S, A = _data(N, D, seed)
    # one cold start (the thesis's initialisation): these tests check the bound's algebra at a fitted state,
    # not the choice of start
    m = MHGP(M, heteroscedastic=het, seed=seed, max_iter=2, m_steps=3, max_e_sweeps=3, prune_tol=0.0,
             warm_start=False)
    m.fit(S, A)
    with torch.no_grad():  # move Λ off its fixed point so q(g) is non-trivial
        m.Lambda = torch.as_tensor(np.random.default_rng(seed).uniform(0.2, 1.5, (N, D)), dtype=DT)
    return m


def _mc_elbo(m: MHGP, K: int, seed: int) -> tuple[float, float]:
    """E_q[log p(a, f, g, Z, v) − log q] with torch.distributions only, from posterior(full_cov)."""
    post = m.posterior(full_cov=True)
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    A = m._A
    N, D = A.shape
    M = m.num_components
    t = lambda x: torch.as_tensor(x, dtype=DT)  # noqa: E731
    beta = t(post.hyper["beta"])
    eye = 1e-9 * torch.eye(N, dtype=DT)
    lp = torch.zeros(K, dtype=DT)
    lq = torch.zeros(K, dtype=DT)
    if M > 1:
        qv = Beta(t(post.beta_a[:-1]), t(post.beta_b[:-1]))
        v = qv.sample((K,))
        lq += qv.log_prob(v).sum(-1)
        lp += Beta(torch.ones(M - 1, dtype=DT), beta).log_prob(v).sum(-1)
        ones = torch.ones(K, 1, dtype=DT)
        pi = torch.cat([v, ones], -1) * torch.cat([ones, torch.cumprod(1 - v, -1)], -1)
    else:
        pi = torch.ones(K, 1, dtype=DT)
    if m.heteroscedastic:
        qg = MultivariateNormal(t(post.g_mean).T, t(post.g_cov) + eye)
        gs = qg.sample((K,))  # [K, D, N]
        lq += qg.log_prob(gs).sum(-1)
        mu0 = t(post.hyper["mu0"])
        lp += MultivariateNormal(mu0[:, None].expand(D, N), t(post.Kg)).log_prob(gs).sum(-1)
        var = torch.exp(gs).transpose(-1, -2)  # [K, N, D]
    else:
        var = t(post.hyper["noise"]).expand(K, N, D)
    qf = MultivariateNormal(t(post.f_mean).transpose(-1, -2), t(post.f_cov) + eye)
    fs = qf.sample((K,))  # [K, M, D, N]
    lq += qf.log_prob(fs).sum((-1, -2))
    lp += MultivariateNormal(torch.zeros(M, D, N, dtype=DT), t(post.Kf)[:, None]).log_prob(fs).sum((-1, -2))
    qz = Categorical(t(post.resp))
    z = qz.sample((K,))  # [K, N]
    lq += qz.log_prob(z).sum(-1)
    lp += torch.log(torch.gather(pi, 1, z)).sum(-1)
    fz = fs.permute(0, 3, 1, 2)[torch.arange(K)[:, None], torch.arange(N)[None, :], z]  # [K, N, D]
    lp += Normal(fz, var.sqrt()).log_prob(A).sum((-1, -2))
    w = (lp - lq).numpy()
    del g
    return float(w.mean()), float(w.std(ddof=1) / np.sqrt(K))


CASES = [(M, D, het) for M in (1, 3) for D in (1, 2) for het in (True, False)]


@pytest.mark.parametrize("M,D,het", CASES, ids=[f"M{M}-D{D}-{'het' if h else 'homo'}" for M, D, h in CASES])
def test_analytic_elbo_matches_monte_carlo(M, D, het):
    m = _fitted(M, D, het)
    mc, se = _mc_elbo(m, K=20000, seed=1)
    an = m.elbo()
    assert abs(mc - an) < 3 * se + 1e-6, (an, mc, se)


def test_analytic_elbo_matches_pyro_trace_elbo():
    """Pyro's own Monte-Carlo ELBO on MHGP.model / MHGP.guide (z sampled)."""
    m = _fitted(3, 2, True)
    torch.manual_seed(3)
    vals = []
    for _ in range(300):
        gtr = poutine.trace(m.guide).get_trace()
        mtr = poutine.trace(poutine.replay(m.model, trace=gtr)).get_trace()
        vals.append(float((mtr.log_prob_sum() - gtr.log_prob_sum()).detach()))
    vals = np.array(vals)
    se = vals.std(ddof=1) / np.sqrt(len(vals))
    assert abs(vals.mean() - m.elbo()) < 3 * se, (vals.mean(), m.elbo(), se)


def test_mc_check_can_fail():
    """The MC comparison detects a wrong bound (dropping −½ log|B|)."""
    m = _fitted(3, 1, True)
    mc, se = _mc_elbo(m, K=20000, seed=2)
    post = m.posterior()
    b = post.resp[:, :, None] * np.exp(-post.g_mean + 0.5 * post.g_var)[:, None, :]
    wrong = m.elbo() - 0.5 * np.log(b[b > 0]).sum()
    assert abs(mc - wrong) > 3 * se


def test_kl_beta_against_torch():
    a = torch.tensor([1.5, 3.0, 20.0], dtype=DT)
    b = torch.tensor([100.0, 2.0, 0.7], dtype=DT)
    beta = torch.tensor(4.0, dtype=DT)
    ref = kl_divergence(Beta(a, b), Beta(torch.ones(3, dtype=DT), beta))
    assert torch.allclose(kl_beta(a, b, 1.0, beta), ref, rtol=1e-10, atol=1e-12)


def test_kl_qg_against_torch():
    rng = np.random.default_rng(0)
    N, D = 9, 2
    X = torch.as_tensor(rng.normal(size=(N, 1)), dtype=DT)
    Kg = 0.7 * torch.exp(-0.5 * (X - X.T) ** 2) + 1e-6 * torch.eye(N, dtype=DT)
    lam = torch.as_tensor(rng.uniform(0.1, 2.0, (N, D)), dtype=DT)
    mu0 = torch.tensor([-1.0, 0.5], dtype=DT)
    qg = qg_moments(Kg, lam, mu0)
    for d in range(D):
        Sigma = torch.linalg.inv(torch.linalg.inv(Kg) + torch.diag(lam[:, d]))  # reference only
        mu = Kg @ (lam[:, d] - 0.5) + mu0[d]
        ref = kl_divergence(MultivariateNormal(mu, Sigma), MultivariateNormal(mu0[d].expand(N), Kg))
        assert torch.allclose(qg.kl[d], ref, rtol=1e-7)
        assert torch.allclose(qg.mean[:, d], mu, rtol=1e-10)
        assert torch.allclose(qg.var[:, d], Sigma.diagonal(), rtol=1e-6)


def _state(m: MHGP):
    with torch.no_grad(), m._hyper_values():
        return m._gram_f(), m._qg(), m.beta.detach()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("het", [True, False])
def test_bound_never_decreases_across_closed_form_updates(seed, het):
    rng = np.random.default_rng(seed)
    N, D, M = 25, int(rng.integers(1, 3)), int(rng.integers(2, 5))
    S = rng.normal(size=(N, 2))
    A = rng.normal(size=(N, D)) * rng.choice([-1, 3], (N, 1))
    m = MHGP(M, heteroscedastic=het, seed=seed, prune_tol=0.0).setup(S, A)
    with torch.no_grad():
        m.Lambda = torch.as_tensor(rng.uniform(0.1, 2.0, (N, D)), dtype=DT)
        m.beta = torch.tensor(float(rng.uniform(0.5, 50)), dtype=DT)
    Kf, qg, beta = _state(m)
    bound = lambda: float(collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta).total)  # noqa: E731
    prev = bound()
    for _ in range(15):
        bv = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta)
        m.r = update_resp(m._A, bv.factors, qg, m.beta_a, m.beta_b, prune_tol=0.0)
        now = bound()
        assert now >= prev - 1e-9 * abs(prev), ("q(Z)", prev, now)
        prev = now
        m.beta_a, m.beta_b = update_sticks(m.r, beta)
        now = bound()
        assert now >= prev - 1e-9 * abs(prev), ("q(v)", prev, now)
        prev = now


def test_pruning_leaves_bound_unchanged():
    """Responsibilities below prune_tol are zeroed: the bound moves by < 1e-4 nats."""
    rng = np.random.default_rng(0)
    S = rng.uniform(0.2, np.pi - 0.2, (120, 1))
    A = np.sin(S) * rng.choice([-1, 1], (120, 1)) + 0.05 * rng.normal(size=S.shape)
    m = MHGP(4, seed=0, max_iter=4, prune_tol=0.0).fit(S, A)
    Kf, qg, beta = _state(m)
    bv = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta)
    exact = update_resp(m._A, bv.factors, qg, m.beta_a, m.beta_b, prune_tol=0.0)
    pruned = update_resp(m._A, bv.factors, qg, m.beta_a, m.beta_b, prune_tol=1e-10)
    assert (pruned == 0).sum() > 0.3 * pruned.numel()  # the pruning actually bites
    b_exact = float(collapsed_bound(Kf, m._A, exact, m.beta_a, m.beta_b, qg, beta).total)
    b_pruned = float(collapsed_bound(Kf, m._A, pruned, m.beta_a, m.beta_b, qg, beta).total)
    assert abs(b_exact - b_pruned) < 1e-4


def test_analytic_elbo_matches_trace_enum_elbo():
    """Pyro's TraceEnum_ELBO with z enumerated in the guide (f, g, v sampled)."""
    from pyro.infer import TraceEnum_ELBO, config_enumerate

    m = _fitted(3, 1, True)
    torch.manual_seed(5)
    est = TraceEnum_ELBO(max_plate_nesting=1, num_particles=40, vectorize_particles=False)
    vals = np.array([-est.loss(m.model, config_enumerate(m.guide, "parallel")) for _ in range(4)])
    se = vals.std(ddof=1) / np.sqrt(len(vals))
    assert abs(vals.mean() - m.elbo()) < 3 * se + 1e-3, (vals, m.elbo())


@pytest.mark.parametrize("het", [True, False], ids=["het", "homo"])
def test_lowrank_elbo_is_a_valid_bound_by_monte_carlo(het):
    """Low-rank path (Titsias family, ``collapsed.lowrank``): its analytic bound is at most the Monte-Carlo
    ELBO of its own marginals q(f_N), q(g_N) (the KL of marginals is at most the KL of the inducing
    variables) and at most the exact bound; with a tight pivot tolerance all three agree."""
    from bdi_ppl.mhgp.collapsed.lowrank import select_pivots

    m = _fitted(3, 2, het, N=12)
    exact = m.elbo()
    with torch.no_grad(), m._hyper_values():
        m._piv_f = [select_pivots(k, m._S, 1e-6, 12) for k in m.kernel_f]
        m._piv_g = select_pivots(m.kernel_g, m._S, 1e-6, 12) if het else None
    assert all(p is not None and p.numel() < 12 for p in m._piv_f)  # genuinely low-rank
    an = m.elbo()
    mc, se = _mc_elbo(m, K=20000, seed=4)
    assert an <= exact + 1e-9
    assert an <= mc + 3 * se, (an, mc, se)
    assert abs(mc - an) < 3 * se + 1e-3 * abs(an), (an, mc, se, exact)


# ------------------------------------------------------------------ one assignment per group (fit(groups=))
def _fitted_grouped(M: int = 3, het: bool = True) -> MHGP:
    S, A = _data(9, 2, 0)
    groups = np.repeat([2, 0, 1], 3)  # any integer labels; relabelled in order of appearance
    m = MHGP(M, heteroscedastic=het, seed=0, max_iter=2, m_steps=3, max_e_sweeps=3, prune_tol=0.0,
             warm_start=False)
    m.fit(S, A, groups=groups)
    with torch.no_grad():
        m.Lambda = torch.as_tensor(np.random.default_rng(0).uniform(0.2, 1.5, (9, 2)), dtype=DT)
    return m


@pytest.mark.parametrize("het", [True, False], ids=["het", "homo"])
def test_grouped_elbo_matches_pyro_trace_elbo(het):
    """With one assignment per group the analytic bound (group-weighted z terms and sticks) is Pyro's
    Monte-Carlo ELBO of the grouped MHGP.model / MHGP.guide (z in plate("groups"))."""
    m = _fitted_grouped(het=het)
    r = m.r.numpy()
    assert np.allclose(r[0:3], r[0]) and np.allclose(r[6:9], r[6])  # one row per group
    torch.manual_seed(7)
    vals = []
    for _ in range(400):
        gtr = poutine.trace(m.guide).get_trace()
        assert gtr.nodes["z"]["value"].shape == (3,)
        mtr = poutine.trace(poutine.replay(m.model, trace=gtr)).get_trace()
        vals.append(float((mtr.log_prob_sum() - gtr.log_prob_sum()).detach()))
    vals = np.array(vals)
    se = vals.std(ddof=1) / np.sqrt(len(vals))
    assert abs(vals.mean() - m.elbo()) < 3 * se, (vals.mean(), m.elbo(), se)
    # the check can fail: the per-point z terms of (4.16) give a different number
    e_log_pi = expected_log_pi(m.beta_a, m.beta_b)
    wrong = m.elbo() - float(z_terms(m.r, e_log_pi, m._z_weights)) + float(z_terms(m.r, e_log_pi))
    assert abs(vals.mean() - wrong) > 3 * se


def test_grouped_updates_never_lower_the_bound():
    """The grouped q(Z) update is exact coordinate ascent: the bound does not decrease across it."""
    m = _fitted_grouped()
    with torch.no_grad(), m._hyper_values():
        Kf, qg, beta = m._grams_f(), m._qg(), m.beta
        values = []
        for _ in range(4):
            bv = collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta, z_weights=m._z_weights)
            values.append(float(bv.total))
            m.r = update_resp(m._A, bv.factors, qg, m.beta_a, m.beta_b, prune_tol=0.0, groups=m._groups)
            values.append(float(collapsed_bound(Kf, m._A, m.r, m.beta_a, m.beta_b, qg, beta,
                                                z_weights=m._z_weights).total))
            m.beta_a, m.beta_b = update_sticks(m.r, beta, m._z_weights)
    assert all(b >= a - 1e-9 for a, b in zip(values, values[1:], strict=False)), values
