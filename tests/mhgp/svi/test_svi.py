"""The SVI engine against the collapsed one: the sparse bound at the collapsed optimum equals the collapsed bound
(Titsias), the minibatch estimate is unbiased, a fit predicts through the same API, and bad settings are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bdi_ppl.mhgp import MHGP
from bdi_ppl.mhgp.collapsed.em import run_em
from bdi_ppl.mhgp.collapsed.grams import gram_g, qg
from bdi_ppl.mhgp.hyper import hyper_values
from bdi_ppl.mhgp.svi import SVIEngine
from bdi_ppl.mhgp.svi.bound import SparseState, batch_terms, minibatch_bound, r_bound
from bdi_ppl.mhgp.svi.engine import full_bound
from bdi_ppl.mhgp.svi.family import SparseGP, conjugate_stats, from_natural, kernel_parts, noise_sites


def two_branches(n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    S = np.sort(rng.uniform(0, 6, n))[:, None]
    A = np.where(np.arange(n)[:, None] % 2 == 0, np.sin(S), -np.sin(S)) + 0.05 * rng.normal(size=(n, 1))
    return S, A


def sparse_at_the_collapsed_optimum(m: MHGP) -> SparseState:
    """Inducing inputs at every training input; q(u_f) the closed-form optimum for the fit's q(Z) and q(g) (the
    prior's natural parameters plus the full batch's conjugate statistics); q(u_g) the collapsed q(g) in whitened
    coordinates."""
    st = m.state_
    with torch.no_grad(), hyper_values(m):
        q_g = qg(m, fast=False)
        f = []
        for k_m, r_m in zip(m.kernel_f, st.r.T, strict=True):
            parts = kernel_parts(k_m, st.S, st.S)
            f.append(from_natural(st.S, *conjugate_stats(parts.A, r_m[:, None] * q_g.e_inv, st.A)))
        g = None
        if m.heteroscedastic:
            Kg = gram_g(m)
            L = torch.linalg.cholesky(Kg)
            cov = q_g.dense_cov(Kg)  # [D, N, N]
            w_mean = torch.linalg.solve_triangular(L, (q_g.mean - m.mu0).T[..., None], upper=False)[..., 0]
            Li = torch.linalg.solve_triangular(L, torch.eye(L.shape[0], dtype=L.dtype), upper=False)
            w_cov = Li @ cov @ Li.T
            prec = torch.linalg.inv(w_cov)
            g = SparseGP(Z=st.S, mean=w_mean, prec_tril=torch.linalg.cholesky(0.5 * (prec + prec.transpose(-1, -2))))
    return SparseState(f=f, g=g, beta_a=st.beta_a.clone(), beta_b=st.beta_b.clone())


@pytest.mark.parametrize("hetero", [True, False], ids=["hetero", "homo"])
@pytest.mark.parametrize("grouped", [False, True], ids=["per-point", "per-group"])
def test_sparse_bound_at_the_collapsed_optimum_equals_the_collapsed_bound(hetero, grouped):
    """(Titsias) With inducing inputs at all training inputs, q(u) at its closed-form optimum and the same q(Z), q(g),
    q(v), the uncollapsed bound is the collapsed one (B.15)."""
    S, A = two_branches()
    groups = np.arange(len(S)) // 5 if grouped else None
    m = MHGP(num_components=2, heteroscedastic=hetero, seed=0, max_iter=4, rank_tol=0).fit(S, A, groups=groups)
    q = sparse_at_the_collapsed_optimum(m)
    with torch.no_grad(), hyper_values(m):
        value = float(r_bound(m, q, m.state_.S, m.state_.A, m.state_.r, m.state_.z_weights))
    assert value == pytest.approx(m.elbo(), rel=1e-6)



def _fitted(groups=None, **kw) -> MHGP:
    S, A = two_branches(60, seed=1)
    engine = SVIEngine(batch_size=16, num_inducing=12, max_epochs=8, min_epochs=8, **kw)
    return MHGP(num_components=2, seed=0, engine=engine).fit(S, A, groups=groups)


@pytest.mark.parametrize("grouped", [False, True], ids=["points", "groups"])
def test_the_minibatch_estimate_is_unbiased(grouped):
    """The mean of many minibatch estimates is the full-batch bound (within 4 standard errors)."""
    groups = np.arange(60) // 6 if grouped else None
    m = _fitted(groups)
    st, q = m.state_, m.state_.sparse
    U = st.num_points if groups is None else st.num_groups
    B = 5 if grouped else 12
    rng = torch.Generator().manual_seed(3)
    with torch.no_grad(), hyper_values(m):
        est = np.array([float(minibatch_bound(m, q, st.S, st.A, st.groups, torch.randperm(U, generator=rng)[:B],
                                              U)[0]) for _ in range(500)])
    full = full_bound(m)
    se = est.std() / np.sqrt(len(est))
    assert est.std() > 0 and abs(est.mean() - full) < 4 * se, (est.mean(), full, se)


def test_an_svi_fit_predicts_through_the_same_api():
    m = _fitted()
    pred = m.predict(np.array([[1.0], [2.5]]))
    assert pred.mean.shape == (2, 2, 1) and pred.action.shape == (2, 1) and np.all(pred.var > 0)
    pol = m.as_policy()
    assert pol.act(np.array([1.0])).shape == (1,) and pol.variance(np.zeros((3, 1))).shape == (3, 1)
    post = m.posterior()
    assert post.resp.shape == (60, 2) and np.allclose(post.resp.sum(1), 1) and post.f_mean.shape == (2, 60, 1)
    assert np.isfinite(m.elbo()) and m.n_iter == 8 and len(m.history) == 8 and m.start_names == ["warm"]
    # the predictor is the family's marginals at new states (4.31)-(4.33): mean, and latent variance plus noise (4.32)
    X = 0.5 * (m.state_.S[1:] + m.state_.S[:-1])
    with torch.no_grad(), hyper_values(m):
        t = batch_terms(m, m.state_.sparse, X, torch.zeros(X.shape[0], 1, dtype=X.dtype))
    pred = m.predict(X.numpy())
    assert np.allclose(pred.mean, t.mean_f.numpy(), rtol=1e-6, atol=1e-8)
    noise = torch.exp(t.mean_g + 0.5 * t.var_g).numpy()
    assert np.allclose(pred.var, t.var_f.numpy() + noise[None], rtol=1e-4)
    with pytest.raises(NotImplementedError, match="full_cov"):
        m.posterior(full_cov=True)


def test_a_continued_svi_fit_starts_from_the_last_one():
    S, A = two_branches(60, seed=1)
    engine = SVIEngine(batch_size=16, num_inducing=12, max_epochs=3, min_epochs=3)
    first = MHGP(num_components=2, seed=0, engine=engine).fit(S[:40], A[:40])
    cont = MHGP(num_components=2, seed=0, engine=engine).fit(S, A, init_from=first)
    assert torch.equal(cont.state_.sparse.f[0].Z, first.state_.sparse.f[0].Z)
    with pytest.raises(ValueError, match="first rows"):
        MHGP(num_components=2, seed=0, engine=engine).fit(S[::-1], A[::-1], init_from=first)


def test_the_same_seed_reproduces_an_svi_fit():
    a, b = _fitted(), _fitted()
    assert a.history == b.history and np.array_equal(a.posterior().resp, b.posterior().resp)


@pytest.mark.parametrize("kw, match", [
    (dict(batch_size=0), "batch_size must be an integer ≥ 1"),
    (dict(num_inducing=0), "num_inducing must be an integer ≥ 1"),
    (dict(lr=float("nan")), "lr must be a finite number > 0"),
    (dict(max_epochs=1.5), "max_epochs must be an integer"),
    (dict(tol=0.0), "tol must be a finite number > 0"),
    (dict(start="cold"), "start must be one of"),
    (dict(noise_update="sgd"), "noise_update must be one of"),
    (dict(noise_step=0.0), "noise_step must be a finite number > 0 and ≤ 1"),
    (dict(prune_tol=1.0), "prune_tol must be a finite number > 0 and < 1"),
    (dict(fixed_epochs=-1), "fixed_epochs must be an integer ≥ 0"),
])
def test_bad_engine_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        SVIEngine(**kw)


def test_bad_data_and_engines_are_refused():
    S, A = two_branches(20)
    with pytest.raises(ValueError, match="num_inducing must be at most the number of points"):
        MHGP(2, engine=SVIEngine(num_inducing=50)).fit(S, A)
    S_nan = S.copy()
    S_nan[3, 0] = np.nan
    with pytest.raises(ValueError, match="S contains NaN"):
        MHGP(2, engine=SVIEngine(num_inducing=5)).fit(S_nan, A)
    with pytest.raises(TypeError, match="engine must be None or an object with a fit method"):
        MHGP(2, engine="svi")


def test_at_the_collapsed_hyperparameters_the_svi_bound_is_not_above_the_collapsed_one():
    """With Ω held at the collapsed fit's values (the start with ``start_points >= N`` is that fit) and an inducing
    input at every point, the optimised sparse bound stays at or below the collapsed bound: the collapsed q(f) is
    the optimum of a family that contains the sparse one. The gap per point is small."""
    S, A = two_branches(60, seed=1)
    kw = dict(num_components=2, seed=0, rank_tol=0)
    collapsed = MHGP(**kw).fit(S, A)
    # then its variational factors to their optimum at these Ω: EM on Λ (the noise GP's factor) and q(Z), q(f), q(v)
    for name, p in collapsed.named_parameters():
        p.requires_grad_(name.startswith("Lambda"))
    collapsed.max_iter, collapsed.tol, collapsed.e_tol, collapsed.max_e_sweeps = 200, 1e-12, 1e-13, 1000
    run_em(collapsed, [("optimum", None)])
    engine = SVIEngine(batch_size=20, num_inducing=60, max_epochs=30, start="mixture", start_points=60,
                       learn_hyperparameters=False)
    svi = MHGP(engine=engine, **kw).fit(S, A)
    for name, value in collapsed.state_dict().items():
        if not name.startswith("Lambda"):
            assert torch.equal(value, svi.state_dict()[name]), name
    gap = (collapsed.elbo() - svi.elbo()) / len(S)
    assert -1e-6 <= gap < 0.5, gap


def test_an_svi_fit_goes_round_the_wall_on_the_two_route_check():
    """The two-route check (bdi_ppl.envs.two_routes): six demonstrations, three above the wall and three below. The
    SVI engine, started from the collapsed configuration on about half the rows, keeps the two routes in two
    components and its policy reaches the goal from the origin and from ±0.02 off it."""
    from bdi_ppl.envs.two_routes import two_routes_demos, two_routes_outcome

    S, A, E = two_routes_demos(seed=0, episodes=True)
    engine = SVIEngine(batch_size=96, num_inducing=64, max_epochs=60, start_points=150)
    m = MHGP(num_components=3, seed=0, episode_gate=True, warm_start=True, warm_lengthscales=(1.0, 0.1),
             engine=engine).fit(S, A, groups=E)
    assert [two_routes_outcome(m.as_policy().act, s) for s in [(0.0, 0.0), (0.0, 0.02), (0.0, -0.02)]] == ["goal"] * 3
    mass = np.sort(m.posterior().resp.sum(0))
    assert mass[-1] == pytest.approx(144, abs=1) and mass[-2] == pytest.approx(144, abs=1)


def test_the_memo_holds_the_closed_form_optimum_of_every_component():
    """After the memo's first pass, each component's q(u) is the closed-form optimum (B.2)-(B.4) for the starting
    q(Z) and q(g) on all the data at once: the batches' statistics sum to the full batch's."""
    S, A = two_branches(60, seed=1)
    engine = SVIEngine(batch_size=16, num_inducing=12, max_epochs=1, min_epochs=1, start_points=None)
    m = MHGP(num_components=2, seed=0, engine=engine)
    m.setup(S, A, None)
    q, r = engine._start(m, None)
    batches = engine._partition(m)
    assert len(batches) == 4 and sorted(torch.cat(batches).tolist()) == list(range(60))
    st = m.state_
    with torch.no_grad(), hyper_values(m):
        t = batch_terms(m, q, st.S, st.A)  # the starting q(g) (the memo's noise pass comes after the components')
    engine._memo(m, q, batches, r)
    with torch.no_grad(), hyper_values(m):
        for k, qf in enumerate(q.f):
            want = from_natural(qf.Z, *conjugate_stats(t.parts_f[k].A, r[:, k:k + 1] * t.e_inv, st.A))
            assert torch.allclose(qf.mean, want.mean, atol=1e-8) and torch.allclose(qf.prec_tril, want.prec_tril)


def test_a_fixed_partition_weighted_by_its_size_is_unbiased():
    """Each batch of a fixed partition into K batches, weighted by K: the mean over the K batches is the bound."""
    m = _fitted()
    st, q = m.state_, m.state_.sparse
    batches = list(torch.tensor_split(torch.randperm(60, generator=torch.Generator().manual_seed(1)), 7))
    with torch.no_grad(), hyper_values(m):
        est = [float(minibatch_bound(m, q, st.S, st.A, None, b, 60, scale=len(batches))[0]) for b in batches]
    assert np.mean(est) == pytest.approx(full_bound(m), rel=1e-10)


def test_the_noise_sites_match_the_expected_log_likelihood_gradients():
    """(CVI) A site's precision is -2 dE/dvar and its shift p (mean - mu0) + dE/dmean, for
    E = -mean/2 - R exp(-mean + var/2) / 2, the expected log-likelihood of N(a | f, e^g) in g."""
    mean = torch.tensor([[0.3, -1.0]], dtype=torch.float64, requires_grad=True)
    var = torch.tensor([[0.2, 0.05]], dtype=torch.float64, requires_grad=True)
    rss, mu0 = torch.tensor([[0.7, 0.01]], dtype=torch.float64), torch.tensor([-0.5, 0.2], dtype=torch.float64)
    E = (-0.5 * mean - 0.5 * rss * torch.exp(-mean + 0.5 * var)).sum()
    d_mean, d_var = torch.autograd.grad(E, (mean, var))
    prec, shift = noise_sites(mean.detach(), var.detach(), rss, mu0)
    assert torch.allclose(prec, -2 * d_var) and torch.allclose(shift, prec * (mean.detach() - mu0) + d_mean)
    assert torch.all(prec >= 0)


def test_pruned_components_keep_the_estimate_a_lower_bound():
    """Evaluating a unit under only some components holds its q(Z) at zero for the others: the estimate can only
    go down, and it is unchanged when the pruned components held (almost) nothing."""
    m = _fitted()
    st, q = m.state_, m.state_.sparse
    units = torch.arange(60)
    with torch.no_grad(), hyper_values(m):
        full, resp, _ = minibatch_bound(m, q, st.S, st.A, None, units, 60)
        keep = (resp > 1e-12) | (resp == resp.max(1, keepdim=True).values)
        same, _, _ = minibatch_bound(m, q, st.S, st.A, None, units, 60, active=keep)
        worst = torch.zeros_like(keep)
        worst[torch.arange(60), resp.argmin(1)] = True  # each point under its least likely component only
        low, r_low, _ = minibatch_bound(m, q, st.S, st.A, None, units, 60, active=worst)
    assert float(same) == pytest.approx(float(full), abs=1e-6)
    assert float(low) < float(full) and torch.equal(r_low > 0.5, worst)


def test_the_start_fits_on_whole_demonstrations():
    S, A = two_branches(60, seed=1)
    groups = np.arange(60) // 6
    engine = SVIEngine(batch_size=16, num_inducing=12, start_points=15)
    m = MHGP(num_components=2, seed=0, engine=engine)
    m.setup(S, A, groups)
    rows = engine._subsample(m)
    chosen = torch.unique(m.state_.groups[rows])
    assert rows.numel() == 18 and chosen.numel() == 3  # three whole demonstrations of six points hold >= 15 rows
    assert torch.equal(rows, torch.nonzero(torch.isin(m.state_.groups, chosen)).squeeze(-1))


def test_the_fixed_epochs_hold_the_hyperparameters_at_their_start():
    S, A = two_branches(60, seed=1)
    kw = dict(batch_size=16, num_inducing=12, start_points=None, max_epochs=3, min_epochs=1)
    held = MHGP(num_components=2, seed=0, engine=SVIEngine(fixed_epochs=3, **kw)).fit(S, A)
    moved = MHGP(num_components=2, seed=0, engine=SVIEngine(fixed_epochs=1, **kw)).fit(S, A)
    start = MHGP(num_components=2, seed=0).setup(S, A)
    names = [k for k in start.state_dict() if not k.startswith("Lambda")]
    assert all(torch.equal(held.state_dict()[k], start.state_dict()[k]) for k in names)
    assert not all(torch.equal(moved.state_dict()[k], start.state_dict()[k]) for k in names)
    assert held.n_iter == moved.n_iter == 3  # the stopping rule waits for min_epochs after the fixed ones
