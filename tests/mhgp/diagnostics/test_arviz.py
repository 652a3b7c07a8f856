"""ArviZ export of MHGP (issue 15, item 1): every group with its dims and coords; ArviZ's tools run on it
without schema warnings; seeds reproduce the draws; the draws follow the variational posterior and the prior
they claim to come from (Monte-Carlo tolerances computed from the number of draws); bad input is refused."""

from __future__ import annotations

import warnings

import arviz as az
import matplotlib
import numpy as np
import pyro.distributions as dist
import pytest
import torch
from pyro.nn import PyroSample
from scipy.special import logsumexp
from scipy.stats import norm

from bdi_ppl.mhgp.diagnostics.arviz import INFERENCE_LIBRARY, to_inference_data, varying_var_names
from bdi_ppl.mhgp.diagnostics.prior import prior_indices
from bdi_ppl.mhgp.model import MHGP

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

Z = 5.0  # Monte-Carlo tolerance in standard errors (fixed seeds; many elements are compared at once)
POINTS = np.array([[0.4], [1.5], [2.9]])


def _data():
    rng = np.random.default_rng(0)
    s = np.linspace(0.2, np.pi - 0.2, 30)[:, None]
    S = np.concatenate([s, s])
    return S, np.concatenate([np.sin(s), -np.sin(s)]) + 0.05 * rng.normal(size=(60, 1))


def _with_lengthscale_prior() -> MHGP:
    m = MHGP(2, seed=0, max_iter=3)
    m.kernel_f[0].base_kernel.raw_lengthscale = PyroSample(  # LogNormal(0, 0.3) on component 0's lengthscale
        dist.Normal(torch.zeros(1, 1, dtype=torch.float64), 0.3).to_event(2))
    m.beta = PyroSample(dist.Gamma(torch.tensor(2.0, dtype=torch.float64), torch.tensor(0.1, dtype=torch.float64)))
    return m


VARIANTS = {
    "mixture-hetero": lambda: MHGP(3, seed=0, max_iter=8),
    "mixture-homo": lambda: MHGP(2, heteroscedastic=False, seed=0, max_iter=5),
    "single-hetero": lambda: MHGP(1, seed=0, max_iter=4),
    "lengthscale-prior": _with_lengthscale_prior,
}


@pytest.fixture(scope="module")
def fits():
    S, A = _data()
    return {name: make().fit(S, A) for name, make in VARIANTS.items()}


@pytest.fixture(scope="module")
def big(fits):
    """2,000 draws of the 3-component heteroscedastic fit (for the Monte-Carlo checks)."""
    return to_inference_data(fits["mixture-hetero"], num_samples=500, chains=4, seed=3, points=POINTS)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_groups_dims_and_coords(fits, name):
    m = fits[name]
    M, het = m.num_components, m.heteroscedastic
    idata = m.to_inference_data(num_samples=30, chains=3, points=POINTS, max_prior_points=40)
    assert set(idata.groups()) == {"posterior", "sample_stats", "log_likelihood", "posterior_predictive",
                                   "observed_data", "constant_data", "prior", "prior_predictive"}
    po = idata.posterior
    cd = ("chain", "draw")
    expect = {
        "pi": (cd + ("component",), (3, 30, M)),
        "f": (cd + ("component", "obs", "action_dim"), (3, 30, M, 60, 1)),
        "g": (cd + ("obs", "action_dim"), (3, 30, 60, 1)),
        "z": (cd + ("obs",), (3, 30, 60)),
        "f_new": (cd + ("component", "point", "action_dim"), (3, 30, M, 3, 1)),
        "g_new": (cd + ("point", "action_dim"), (3, 30, 3, 1)),
        "f_lengthscale": (cd + ("component",), (3, 30, M)),
        "f_outputscale": (cd + ("component",), (3, 30, M)),
        "beta": (cd, (3, 30)),
    }
    if M > 1:
        expect["v"] = (cd + ("stick",), (3, 30, M - 1))
    if het:
        expect.update({"mu0": (cd + ("action_dim",), (3, 30, 1)), "g_lengthscale": (cd, (3, 30)),
                       "g_outputscale": (cd, (3, 30))})
    else:
        expect["noise"] = (cd + ("action_dim",), (3, 30, 1))
    assert set(po.data_vars) == set(expect)
    for var, (dims, shape) in expect.items():
        assert po[var].dims == dims and po[var].shape == shape, var
    np.testing.assert_array_equal(po.chain, np.arange(3))
    np.testing.assert_array_equal(po.obs, np.arange(60))
    np.testing.assert_array_equal(po.component, np.arange(M))
    np.testing.assert_array_equal(po.point, np.arange(3))
    assert idata.sample_stats["z_prob"].dims == cd + ("obs", "component")
    assert idata.log_likelihood["a"].dims == cd + ("obs",) and idata.log_likelihood["a"].shape == (3, 30, 60)
    assert idata.posterior_predictive["a"].dims == cd + ("obs", "action_dim")
    assert idata.observed_data["a"].dims == ("obs", "action_dim")
    np.testing.assert_array_equal(idata.observed_data["a"], m._A.numpy())
    assert idata.constant_data["S"].dims == ("obs", "state_dim")
    np.testing.assert_array_equal(idata.constant_data["S"], m._S.numpy())
    np.testing.assert_array_equal(idata.constant_data["points"], POINTS)
    # prior: capped at 40 of the 60 inputs; its obs coordinate holds their indices
    idx = prior_indices(60, 40)
    assert idx.shape == (40,)
    np.testing.assert_array_equal(idata.prior.obs, idx)
    assert idata.prior["f"].shape == (3, 30, M, 40, 1) and idata.prior["z"].shape == (3, 30, 40)
    assert ("v" in idata.prior) == (M > 1)
    assert idata.prior_predictive["a"].dims == cd + ("obs", "action_dim")
    assert idata.prior_predictive["a"].shape == (3, 30, 40, 1)
    np.testing.assert_allclose(po["pi"].sum("component"), 1.0)
    np.testing.assert_allclose(idata.prior["pi"].sum("component"), 1.0)
    for group in idata.groups():
        assert idata[group].attrs["inference_library"] == INFERENCE_LIBRARY
    assert po.attrs["num_components"] == M and po.attrs["chains"] == 3 and po.attrs["draws_per_chain"] == 30
    assert po.attrs["elbo"] == pytest.approx(m.elbo(), rel=1e-8)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_arviz_tools_run_without_schema_warnings(fits, name):
    """``az.summary``, ``az.plot_trace``, ``az.loo``, ``az.waic``, ``az.plot_ppc`` (posterior and prior)
    with every ``UserWarning`` (ArviZ's shape, chain-count and missing-group warnings) an error. Two
    statistical diagnostics stay warnings: PSIS's Pareto-k and WAIC's variance check are statements about
    the model (every point has its own latent f_n and g_n), not about the record."""
    m = fits[name]
    idata = m.to_inference_data(num_samples=100, chains=4, seed=1, max_prior_points=30)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", message="Estimated shape parameter of Pareto", category=UserWarning)
        warnings.filterwarnings("ignore", message="For one or more samples the posterior variance",
                                category=UserWarning)
        # point-valued variables (beta, the lengthscales): ArviZ's r_hat and ess divide 0 by 0 (its RuntimeWarning)
        warnings.filterwarnings("ignore", message="invalid value encountered in scalar divide",
                                category=RuntimeWarning, module="arviz")
        full = az.summary(idata)  # point-valued variables: r_hat nan
        assert {"pi[0]", "beta", "z[0]", "f[0, 0, 0]"} <= set(full.index)
        loo = az.loo(idata, pointwise=True)
        assert np.isfinite(loo.elpd_loo) and loo.pareto_k.shape == (60,)
        assert np.isfinite(az.waic(idata).elpd_waic)
        trace_vars = ["pi", "v"] if m.num_components > 1 else ["g"]
        az.plot_trace(idata, var_names=trace_vars, coords={"obs": [0, 30], "action_dim": [0]})
        az.plot_ppc(idata, num_pp_samples=20)
        az.plot_ppc(idata, group="prior", num_pp_samples=20)
        plt.close("all")
    varying = varying_var_names(idata)
    assert "f" in varying and "beta" not in varying and "f_lengthscale" not in varying
    assert ("pi" in varying) == (m.num_components > 1) and ("g" in varying) == m.heteroscedastic
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # NumPy's RuntimeWarning too: r_hat is defined for all of these
        warnings.filterwarnings("default", category=DeprecationWarning)
        summ = az.summary(idata, var_names=varying)
    # independent draws: r_hat ≈ 1 and ess ≈ the number of draws (400). Both are estimates with their own
    # Monte-Carlo spread; over the ~250 elements of the 3-component fit (seed 1) the largest r_hat was 1.04
    # and the smallest ess_bulk 110, while the medians sit at 1.00 and ≈ 390.
    assert summ["r_hat"].median() < 1.01 and summ["r_hat"].max() < 1.1, summ.sort_values("r_hat").tail()
    assert summ["ess_bulk"].median() > 300, summ.sort_values("ess_bulk").head()


def test_a_capped_prior_still_plots(fits):
    idata = fits["mixture-hetero"].to_inference_data(num_samples=20, chains=2, max_prior_points=7)
    assert idata.prior_predictive["a"].shape == (2, 20, 7, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        az.plot_ppc(idata, group="prior", num_pp_samples=10)
        plt.close("all")


def _assert_same(a: az.InferenceData, b: az.InferenceData) -> None:
    assert a.groups() == b.groups()
    for group in a.groups():
        for var in a[group].data_vars:
            np.testing.assert_array_equal(a[group][var].values, b[group][var].values, err_msg=f"{group}.{var}")


def test_seeds_reproduce_the_draws_and_no_global_rng_is_used(fits):
    m = fits["mixture-hetero"]
    np_state, torch_state = np.random.get_state(), torch.get_rng_state()
    one = to_inference_data(m, num_samples=15, chains=3, seed=11, points=POINTS)
    two = to_inference_data(m, num_samples=15, chains=3, seed=11, points=POINTS)
    assert np.array_equal(np.random.get_state()[1], np_state[1]) and torch.equal(torch.get_rng_state(), torch_state)
    _assert_same(one, two)
    other = to_inference_data(m, num_samples=15, chains=3, seed=12, points=POINTS)
    assert not np.array_equal(one.posterior["f"].values, other.posterior["f"].values)
    assert not np.array_equal(one.prior["f"].values, other.prior["f"].values)
    f = one.posterior["f"].values
    assert not np.array_equal(f[0], f[1]) and not np.array_equal(f[1], f[2])  # chains are different streams
    # points are drawn last: asking for them changes no other draw; store_f=False changes no other draw
    without = to_inference_data(m, num_samples=15, chains=3, seed=11)
    lean = to_inference_data(m, num_samples=15, chains=3, seed=11, store_f=False)
    assert "f" not in lean.posterior
    for idata in (without, lean):
        for group in ("posterior", "log_likelihood", "posterior_predictive", "prior", "prior_predictive"):
            for var in idata[group].data_vars:
                np.testing.assert_array_equal(idata[group][var].values, one[group][var].values)
    # the model's entry point uses the model's seed by default
    _assert_same(m.to_inference_data(num_samples=15, chains=3), to_inference_data(m, 15, 3, seed=m.seed))


def test_draws_follow_the_variational_posterior(fits, big):
    m = fits["mixture-hetero"]
    post = m.posterior()
    po = big.posterior
    S = po.sizes["chain"] * po.sizes["draw"]

    def close_mean(draws: np.ndarray, mean: np.ndarray, var: np.ndarray, what: str) -> None:
        se = np.sqrt(var / S)
        err = np.abs(draws.reshape((S,) + mean.shape).mean(0) - mean)
        assert np.all(err <= Z * se + 1e-12), f"{what}: max |error| / se = {np.max(err / (se + 1e-300)):.2f}"

    f = po["f"].values
    close_mean(f, post.f_mean, post.f_var, "f mean")
    rel = f.reshape((S,) + post.f_mean.shape).var(0) / post.f_var - 1
    assert np.all(np.abs(rel) < Z * np.sqrt(2 / S)), np.abs(rel).max()  # sample variance: sd ≈ sqrt(2/S)
    close_mean(po["g"].values, post.g_mean, post.g_var, "g mean")
    # π: E[π_m] = E[v_m] Π_{j<m} (1 − E[v_j]) for independent Beta sticks (4.16)
    ev = post.beta_a / (post.beta_a + post.beta_b)
    e_pi = ev * np.concatenate([[1.0], np.cumprod(1 - ev[:-1])])
    pi = po["pi"].values.reshape(S, -1)
    close_mean(pi, e_pi, pi.var(0), "pi mean")
    np.testing.assert_allclose(e_pi, m.predictor().weights)
    # z ~ Cat(r_n): frequencies match the responsibilities (one-hot rows exactly)
    z = po["z"].values.reshape(S, -1)
    freq = np.stack([(z == k).mean(0) for k in range(m.num_components)], 1)
    r = post.resp
    assert np.all(np.abs(freq - r) <= Z * np.sqrt(r * (1 - r) / S) + 1e-12)
    np.testing.assert_array_equal(big.sample_stats["z_prob"].values[2, 7], r)
    # at new points: the predictive marginals (4.28, 4.29, 4.31, 4.33)
    mean_new, c2 = m.predictor().components(POINTS)
    gm, gv = m.predictor().disturbance(POINTS)
    close_mean(po["f_new"].values, mean_new, c2, "f_new mean")
    close_mean(po["g_new"].values, gm, gv, "g_new mean")
    # hyperparameters: the fitted values in every draw
    hyp = post.hyper
    for k in range(m.num_components):
        assert np.all(po["f_lengthscale"].values[..., k] == hyp[f"kernel_f.{k}.base_kernel.lengthscale"].item())
        assert np.all(po["f_outputscale"].values[..., k] == hyp[f"kernel_f.{k}.outputscale"].item())
    assert np.all(po["mu0"].values == hyp["mu0"][0]) and np.all(po["beta"].values == hyp["beta"])


def test_likelihood_and_replicates_follow_their_definitions(fits, big):
    m = fits["mixture-hetero"]
    A = m._A.numpy()
    po = big.posterior
    c, d = 1, 42  # one draw, recomputed independently with scipy
    pi, f, g = po["pi"].values[c, d], po["f"].values[c, d], po["g"].values[c, d]  # [M], [M, N, D], [N, D]
    comp = norm.logpdf(A[None], loc=f, scale=np.exp(0.5 * g)[None]).sum(-1)  # [M, N]
    expect = logsumexp(np.log(pi)[:, None] + comp, axis=0)
    np.testing.assert_allclose(big.log_likelihood["a"].values[c, d], expect, rtol=1e-10)
    # replicated actions: E[ã_n] = Σ_m E[π_m] E[f_mn] (π and f independent under q)
    post = m.posterior()
    rep = big.posterior_predictive["a"].values
    S = rep.shape[0] * rep.shape[1]
    e_pi = po["pi"].values.reshape(S, -1).mean(0)
    mean = np.einsum("m,mnd->nd", e_pi, post.f_mean)
    sd = rep.reshape((S,) + A.shape).std(0)
    assert np.all(np.abs(rep.reshape((S,) + A.shape).mean(0) - mean) <= Z * sd / np.sqrt(S) + 0.01 * sd)


def test_prior_draws_follow_the_generative_model(fits):
    """(4.14)–(4.18) at the fitted hyperparameters: sticks Beta(1, β), f ~ GP(0, k_f), g ~ GP(μ0, k_g)."""
    m = fits["mixture-hetero"]
    idata = m.to_inference_data(num_samples=500, chains=4, seed=5)
    pr = idata.prior
    S = 2000
    beta = float(m.posterior().hyper["beta"])
    M = m.num_components
    ev = 1.0 / (1.0 + beta)  # E[v] of Beta(1, β)
    e_pi = np.array([ev * (1 - ev) ** k for k in range(M - 1)] + [(1 - ev) ** (M - 1)])
    pi = pr["pi"].values.reshape(S, M)
    assert np.all(np.abs(pi.mean(0) - e_pi) <= Z * pi.std(0) / np.sqrt(S))
    Sx = m._S
    with torch.no_grad(), m._hyper_values():
        Kf = m.kernel_f[1](Sx).to_dense().numpy()
        Kg = m.kernel_g(Sx).to_dense().numpy()
        mu0 = m.mu0.detach().numpy()
    f1 = pr["f"].values[:, :, 1, :, 0].reshape(S, -1)  # component 1, all 60 inputs
    # mean 0 and covariance K: each entry of the sample covariance has sd ≈ sqrt((K_ii K_jj + K_ij²) / S)
    assert np.all(np.abs(f1.mean(0)) <= Z * np.sqrt(np.diag(Kf) / S))
    cov = np.cov(f1, rowvar=False)
    assert np.all(np.abs(cov - Kf) <= Z * np.sqrt((np.outer(np.diag(Kf), np.diag(Kf)) + Kf**2) / S) + 1e-9)
    g = pr["g"].values[..., 0].reshape(S, -1)
    assert np.all(np.abs(g.mean(0) - mu0[0]) <= Z * np.sqrt(np.diag(Kg) / S))
    cov_g = np.cov(g, rowvar=False)
    assert np.all(np.abs(cov_g - Kg) <= Z * np.sqrt((np.outer(np.diag(Kg), np.diag(Kg)) + Kg**2) / S) + 1e-9)
    # z ~ Cat(π) and a | z ~ N(f_z, e^g): reconstruct the residuals and standardise them
    z = pr["z"].values
    f_z = np.take_along_axis(pr["f"].values, z[:, :, None, :, None], 2)[:, :, 0]
    resid = (idata.prior_predictive["a"].values - f_z) / np.exp(0.5 * pr["g"].values)
    assert abs(resid.mean()) < Z / np.sqrt(resid.size) and abs(resid.std() - 1) < Z * np.sqrt(0.5 / resid.size)
    # homoscedastic: g is the log noise in every draw of both groups
    h = fits["mixture-homo"]
    hd = h.to_inference_data(num_samples=10, chains=2)
    log_noise = np.log(h.posterior().hyper["noise"])
    assert np.all(hd.prior["g"].values == log_noise) and np.all(hd.posterior["g"].values == log_noise)


def test_hyperparameters_with_a_prior_are_named_and_map_valued(fits):
    m = fits["lengthscale-prior"]
    idata = m.to_inference_data(num_samples=10, chains=2)
    attrs = idata.posterior.attrs
    assert sorted(attrs["hyper_priors"].split(",")) == ["beta", "f_lengthscale[0]"]
    hyp = m.posterior().hyper  # read at the hyper-guide's (AutoDelta) values
    ls = idata.posterior["f_lengthscale"].values
    assert np.all(ls[..., 0] == hyp["kernel_f.0.base_kernel.lengthscale"].item())
    assert np.all(ls[..., 1] == hyp["kernel_f.1.base_kernel.lengthscale"].item())
    assert np.all(idata.posterior["beta"].values == hyp["beta"])
    # the MAP is not the prior's centre (exp(0) = 1): the data moved it
    assert abs(hyp["kernel_f.0.base_kernel.lengthscale"].item() - 1.0) > 1e-3
    assert "f_lengthscale" in attrs["point_valued"].split(",")


def test_netcdf_round_trip(fits, tmp_path):
    idata = fits["single-hetero"].to_inference_data(num_samples=8, chains=2, points=POINTS)
    path = tmp_path / "mhgp.nc"
    idata.to_netcdf(str(path), engine="h5netcdf")
    back = az.from_netcdf(str(path), engine="h5netcdf")
    _assert_same(idata, back)
    assert back.posterior.attrs["inference_library"] == INFERENCE_LIBRARY


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(num_samples=0), "num_samples"),
        (dict(num_samples=2.5), "num_samples"),
        (dict(chains=0), "chains"),
        (dict(points=np.zeros((3, 2))), "points"),
        (dict(points=np.zeros(3)), "points"),
        (dict(points=np.array([[np.nan]])), "points"),
        (dict(max_prior_points=0), "max_prior_points"),
    ],
)
def test_bad_input_names_the_argument(fits, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fits["single-hetero"].to_inference_data(**kwargs)


def test_unfitted_model_is_refused():
    with pytest.raises(RuntimeError, match="fit"):
        MHGP(2).to_inference_data()


def test_per_component_kernels_name_their_hyperparameters():
    """A lengthscale every component's kernel has is one variable over ``component`` (with ARD over
    ``state_dim``); an outputscale only component 0 has is ``f0_outputscale``."""
    import gpytorch

    rng = np.random.default_rng(1)
    S = rng.uniform(0, 2, (30, 2))
    A = np.c_[np.sin(S[:, 0]), S[:, 1]] + 0.05 * rng.normal(size=(30, 2))
    kernels = [gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=2)),
               gpytorch.kernels.RBFKernel(ard_num_dims=2)]
    m = MHGP(2, kernel=kernels, seed=0, max_iter=2).fit(S, A)
    po = m.to_inference_data(num_samples=5, chains=2).posterior
    hyp = m.posterior().hyper
    assert po["f_lengthscale"].dims == ("chain", "draw", "component", "state_dim")
    np.testing.assert_array_equal(po["f_lengthscale"].values[1, 4, 0], hyp["kernel_f.0.base_kernel.lengthscale"][0])
    np.testing.assert_array_equal(po["f_lengthscale"].values[0, 0, 1], hyp["kernel_f.1.lengthscale"][0])
    assert po["f0_outputscale"].dims == ("chain", "draw") and "f_outputscale" not in po
    assert po["f0_outputscale"].values[0, 0] == hyp["kernel_f.0.outputscale"]
    assert po["f"].shape == (2, 5, 2, 30, 2) and po["mu0"].shape == (2, 5, 2)
