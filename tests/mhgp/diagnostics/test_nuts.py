"""NUTS as the reference for MHGP's variational posterior (issue 15, item 2): the NUTS record has the VI export's
names, dims and coords; seeds reproduce it; data too large is refused with the size supported; the marginalised
likelihood equals a brute-force sum over the assignments (one per point, and one per group); a model fitted with one
assignment per group gets one per group in its record too; on a one-component homoscedastic GP with fixed
hyperparameters NUTS recovers the closed-form Gaussian posterior within Monte-Carlo error computed from its ESS;
the comparison report is written."""

from __future__ import annotations

import itertools
import math
import warnings

import arviz as az
import numpy as np
import pytest
import torch

from bdi_ppl.mhgp.collapsed.terms import JITTER
from bdi_ppl.mhgp.diagnostics.arviz import _mixture_loglik
from bdi_ppl.mhgp.diagnostics.compare import compare_vi_nuts, two_branch_data, two_branch_groups, write_report
from bdi_ppl.mhgp.diagnostics.nuts import INFERENCE_LIBRARY, MAX_LATENT_DIM, mixture_loglik, nuts_inference_data
from bdi_ppl.mhgp.model import MHGP

POINTS = np.array([[0.5], [2.0]])
Z = 5.0  # Monte-Carlo tolerance in standard errors (fixed seeds, several elements compared at once)


@pytest.fixture(scope="module")
def tiny():
    S, A = two_branch_data(12, seed=0)
    m = MHGP(2, seed=0, max_iter=5).fit(S, A)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata = nuts_inference_data(m, num_samples=40, warmup_steps=40, num_chains=2, seed=3, points=POINTS,
                                    disable_progbar=True)
    return m, idata


def test_schema_matches_the_vi_export(tiny):
    m, nuts = tiny
    vi = m.to_inference_data(num_samples=40, chains=2, points=POINTS)
    assert set(vi.groups()) == set(nuts.groups())
    for group in vi.groups():
        a, b = vi[group], nuts[group]
        extra = {"diverging"} if group == "sample_stats" else set()
        assert set(b.data_vars) == set(a.data_vars) | extra, group
        for name in a.data_vars:
            assert b[name].dims == a[name].dims, (group, name)
            for dim in a[name].dims:
                if dim not in ("chain", "draw"):
                    np.testing.assert_array_equal(b[name][dim].values, a[name][dim].values)
    assert nuts.posterior.attrs["inference_library"] == INFERENCE_LIBRARY
    assert nuts.posterior["f_new"].shape == (2, 40, 2, 2, 1)
    zp = nuts.sample_stats["z_prob"].values
    np.testing.assert_allclose(zp.sum(-1), 1.0, atol=1e-12)
    assert zp.std(axis=(0, 1)).max() > 0  # p(z_n | f, g, pi, a_n) varies per draw (unlike VI's r_nm)
    assert np.all(np.isfinite(nuts.log_likelihood["a"].values))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert np.isfinite(az.loo(nuts).elpd_loo)


def test_seeds_reproduce():
    S, A = two_branch_data(10, seed=1)
    m = MHGP(2, seed=0, max_iter=3).fit(S, A)
    run = lambda seed: nuts_inference_data(m, num_samples=8, warmup_steps=8, num_chains=2, seed=seed,  # noqa: E731
                                           points=POINTS, disable_progbar=True)
    state = torch.get_rng_state()
    a, b, c = run(5), run(5), run(6)
    assert torch.equal(state, torch.get_rng_state())  # the global RNG is left as it was
    for name in ("pi", "f", "g", "f_new", "g_new", "z"):
        np.testing.assert_array_equal(a.posterior[name].values, b.posterior[name].values)
    assert not np.array_equal(a.posterior["f"].values, c.posterior["f"].values)


def test_too_large_is_refused_with_the_size_supported():
    rng = np.random.default_rng(0)
    S = rng.uniform(0, 3, (150, 1))
    m = MHGP(5, seed=0).setup(S, np.sin(S))  # 150·(5+1) + 4 = 904 latent dimensions
    with pytest.raises(ValueError, match=f"at most {MAX_LATENT_DIM} latent dimensions.*has 904"):
        nuts_inference_data(m, num_samples=5, warmup_steps=5, num_chains=1, disable_progbar=True)


@pytest.fixture(scope="module")
def grouped():
    """Four groups of four points (one assignment per group, as the registry fits one per demonstration);
    groups 0 and 2 on the + branch, 1 and 3 on the − branch (VI separates them here; with 12 points it puts
    all four groups in one component)."""
    S, A = two_branch_data(16, seed=0)
    groups = two_branch_groups(16, 4)
    m = MHGP(2, seed=0, max_iter=10).fit(S, A, groups=groups)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata = nuts_inference_data(m, num_samples=30, warmup_steps=30, num_chains=2, seed=3, points=POINTS,
                                    disable_progbar=True)
    return m, idata, groups


def test_grouped_record_has_one_assignment_and_one_likelihood_term_per_group(grouped):
    m, nuts, groups = grouped
    vi = m.to_inference_data(num_samples=30, chains=2, points=POINTS)
    for idata in (vi, nuts):
        assert idata.log_likelihood["a"].dims == ("chain", "draw", "group")
        np.testing.assert_array_equal(idata.log_likelihood["group"].values, np.arange(4))
        np.testing.assert_array_equal(idata.constant_data["groups"].values, groups)
        z = idata.posterior["z"].values  # [C, K, N]: every point of a group shares its group's draw
        for e in range(4):
            assert np.all(z[..., groups == e] == z[..., groups == e][..., :1])
        zp = idata.sample_stats["z_prob"].values
        for e in range(4):
            np.testing.assert_array_equal(zp[:, :, groups == e], np.repeat(zp[:, :, groups == e][:, :, :1], 4, 2))
        rep = idata.posterior_predictive["a"].values  # replicated: one z per group, so each group on one branch
        assert rep.shape == (2, 30, 16, 1)
        S = idata.constant_data["S"].values[:, 0]
        for e in range(4):
            clear = (groups == e) & (np.sin(S) > 0.3)  # points whose branches are far apart
            side = np.sign(rep[..., clear, 0])  # [C, K, points]: the branch each replicated point lies on
            assert np.all(side == side[..., :1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert np.isfinite(az.loo(idata).elpd_loo)
    for group in vi.groups():  # same variables, dims and coords as the VI export
        extra = {"diverging"} if group == "sample_stats" else set()
        assert set(nuts[group].data_vars) == set(vi[group].data_vars) | extra, group
        for name in vi[group].data_vars:
            assert nuts[group][name].dims == vi[group][name].dims, (group, name)
    # the NUTS assignment probabilities are p(z_e | π, f, g, a_e) with the group's points together: the + and −
    # branch groups go to different components in (nearly) every draw
    zp = nuts.sample_stats["z_prob"].values.mean((0, 1))  # [N, M]
    first = [int(np.flatnonzero(groups == e)[0]) for e in range(4)]
    assert np.argmax(zp[first[0]]) == np.argmax(zp[first[2]]) != np.argmax(zp[first[1]]) == np.argmax(zp[first[3]])


def test_grouped_likelihood_equals_brute_force_enumeration():
    """(4.18) with one z per group: Σ over all M^G assignments of Π_e π_{z_e} Π_{n∈e} N(a_n | f_{z_e n}, e^{g_n});
    the torch (NUTS) and numpy (ArviZ export) versions both equal it."""
    g = torch.Generator().manual_seed(1)
    N, M, D = 6, 3, 2
    groups = torch.tensor([0, 1, 0, 2, 1, 2])
    A = torch.randn(N, D, generator=g, dtype=torch.float64)
    f = torch.randn(M, N, D, generator=g, dtype=torch.float64)
    lg = 0.5 * torch.randn(N, D, generator=g, dtype=torch.float64)
    pi = torch.tensor([0.5, 0.3, 0.2], dtype=torch.float64)
    total = 0.0
    for z in itertools.product(range(M), repeat=3):  # all M^G assignments of the three groups
        p = float(np.prod([float(pi[ze]) for ze in z]))
        for n in range(N):
            zn = z[int(groups[n])]
            for d in range(D):
                var = math.exp(lg[n, d])
                p *= math.exp(-0.5 * (A[n, d] - f[zn, n, d]) ** 2 / var) / math.sqrt(2 * math.pi * var)
        total += p
    torch_value = mixture_loglik(A, torch.log(pi), f, lg, groups)
    assert torch_value.shape == (3,)
    assert float(torch_value.sum()) == pytest.approx(math.log(total), rel=1e-12)
    numpy_value = _mixture_loglik(A.numpy(), pi.numpy()[None], f.numpy()[None], lg.numpy()[None], groups.numpy())
    np.testing.assert_allclose(numpy_value[0], torch_value.numpy(), rtol=1e-12)


def test_marginalised_likelihood_equals_brute_force_enumeration():
    g = torch.Generator().manual_seed(0)
    N, M, D = 4, 3, 2
    A = torch.randn(N, D, generator=g, dtype=torch.float64)
    f = torch.randn(M, N, D, generator=g, dtype=torch.float64)
    lg = 0.5 * torch.randn(N, D, generator=g, dtype=torch.float64)
    pi = torch.tensor([0.5, 0.3, 0.2], dtype=torch.float64)
    total = 0.0
    for z in itertools.product(range(M), repeat=N):  # all M^N assignments
        p = 1.0
        for n, zn in enumerate(z):
            for d in range(D):
                var = math.exp(lg[n, d])
                p *= math.exp(-0.5 * (A[n, d] - f[zn, n, d]) ** 2 / var) / math.sqrt(2 * math.pi * var)
            p *= float(pi[zn])
        total += p
    assert float(mixture_loglik(A, torch.log(pi), f, lg).sum()) == pytest.approx(math.log(total), rel=1e-12)


def test_single_gp_matches_the_closed_form_posterior():
    """M = 1, homoscedastic, hyperparameters fixed: p(f | a) is Gaussian with mean K(K + σ²I)⁻¹a and covariance
    K − K(K + σ²I)⁻¹K; NUTS must match it at training inputs and new points. (The VI preconditioner is q(f), which
    here is that posterior, but NUTS's target is the program's density: a wrong likelihood, prior or whitening
    moves the draws away from it; measured: a program whose likelihood has twice the noise variance fails this.)"""
    rng = np.random.default_rng(0)
    S = np.sort(rng.uniform(0, 3, 10))[:, None]
    A = np.sin(2 * S) + 0.3 * rng.normal(size=S.shape)
    m = MHGP(1, heteroscedastic=False, seed=0, max_iter=4).fit(S, A)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata = nuts_inference_data(m, num_samples=200, warmup_steps=150, num_chains=2, seed=0, points=POINTS,
                                    disable_progbar=True)
    with torch.no_grad(), m._hyper_values():
        X = torch.tensor(np.concatenate([S, POINTS]), dtype=torch.float64)
        K = m.kernel_f[0](X).to_dense() + JITTER * torch.eye(X.shape[0], dtype=torch.float64)
        s2 = float(m.noise)
    K = K.numpy()
    n = S.shape[0]
    Kn, Kxn = K[:n, :n], K[:, :n]
    L = np.linalg.cholesky(Kn + s2 * np.eye(n))
    sol = lambda B: np.linalg.solve(L.T, np.linalg.solve(L, B))  # noqa: E731  (Kn + σ²I)⁻¹ B
    mean = Kxn @ sol(A[:, 0])
    var = np.diag(K) - np.einsum("ij,ji->i", Kxn, sol(Kxn.T))
    draws = np.concatenate([idata.posterior["f"].values[:, :, 0, :, 0], idata.posterior["f_new"].values[:, :, 0, :, 0]],
                           -1)  # [C, K, n + P]
    ess = az.ess(az.from_dict(posterior={"x": draws}))["x"].values
    assert ess.min() > 50
    nuts_mean, nuts_var = draws.mean((0, 1)), draws.var((0, 1))
    assert np.all(np.abs(nuts_mean - mean) <= Z * np.sqrt(var / ess)), (nuts_mean, mean)
    assert np.all(np.abs(nuts_var - var) <= Z * var * np.sqrt(2 / ess)), (nuts_var, var)
    # the check has power: the prior variance (no data) is far outside these bounds
    assert np.any(np.abs(nuts_var - np.diag(K)) > Z * var * np.sqrt(2 / ess))


def test_comparison_report(tiny, tmp_path):
    m, nuts = tiny
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cmp = compare_vi_nuts(m, POINTS, num_chains=2, vi_samples=40, nuts_idata=nuts)
        path = write_report(cmp, tmp_path)
    text = path.read_text()
    for piece in ("## VI against NUTS", "| mean f* | 0 | 0 | 0 |", "pred var σ²*", "noise E[exp g*]", "pi sd",
                  "elpd_loo", "r_hat"):
        assert piece in text
    for png in ("trace.png", "rank.png", "ppc_nuts.png", "ppc_vi.png"):
        assert (tmp_path / png).stat().st_size > 1000
    vi_mean = [r["vi"] for r in cmp.rows if r["quantity"] == "mean f*"]
    np.testing.assert_allclose(vi_mean, m.predict(POINTS).mean.reshape(-1))


@pytest.mark.slow
def test_full_comparison(tmp_path):
    """N = 60, M = 2, 4 chains × 500 warm-up + 500 draws (about 4–5 minutes on the loaded 2-core machine)."""
    S, A = two_branch_data(60, seed=0)
    m = MHGP(2, seed=0).fit(S, A)
    cmp = compare_vi_nuts(m, np.array([[0.5], [1.5], [2.5]]), disable_progbar=True)
    write_report(cmp, tmp_path)
    summ = az.summary(cmp.nuts, var_names=["pi", "f_new", "g_new"])
    assert summ["r_hat"].max() < 1.05 and summ["ess_bulk"].min() > 200
    assert int(cmp.nuts.sample_stats["diverging"].sum()) < 20
    noise = [r for r in cmp.rows if r["quantity"] == "noise E[exp g*]"]
    assert all(0.5 < r["ratio"] < 2.0 for r in noise)
