"""ArviZ export of PrecisionEstimator and EnsemblePolicy (issue 15, item 1): groups and dims, the values are
the models' own, the likelihood follows its definition (checked against scipy), the replicates follow the
observation model (Monte-Carlo tolerance from the number of draws), seeds reproduce, ArviZ runs without
schema warnings, bad input is refused."""

from __future__ import annotations

import warnings

import arviz as az
import matplotlib
import numpy as np
import pyro.distributions as dist
import pytest
from pyro.nn import PyroSample
from scipy.special import logsumexp
from scipy.stats import norm

from bdi_ppl.models.ensemble import EnsemblePolicy
from bdi_ppl.models.precision import PrecisionEstimator
from tests.models.contracts import toy_data

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

Z = 5.0  # Monte-Carlo tolerance in standard errors


@pytest.fixture(scope="module")
def speed_data():
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (60, 1))
    return s, 0.2 + np.abs(s[:, 0]) * (1 + 0.1 * rng.standard_normal(60))


@pytest.fixture(scope="module")
def precision(speed_data):
    return PrecisionEstimator(max_epochs=20, seed=0).fit(*speed_data)


@pytest.fixture(scope="module")
def ensemble():
    s, a = toy_data(50)
    return EnsemblePolicy(max_epochs=15, seed=0).fit(s, a), s, a


def _arviz_tools(idata) -> None:
    """az.summary (stats), az.waic and az.plot_ppc with every UserWarning an error; az.loo on a point
    posterior warns (PSIS cannot fit a tail to equal importance weights) and gives the in-sample value."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        az.summary(idata, kind="stats")
        waic = az.waic(idata)
        assert waic.p_waic == pytest.approx(0.0, abs=1e-9)
        az.plot_ppc(idata, num_pp_samples=20)
        plt.close("all")
    with pytest.warns(UserWarning, match="Pareto"):
        loo = az.loo(idata)
    assert loo.elpd_loo == pytest.approx(waic.elpd_waic, rel=1e-9)
    var = list(idata.log_likelihood.data_vars)[0]
    assert waic.elpd_waic == pytest.approx(float(idata.log_likelihood[var].values[0, 0].sum()), rel=1e-9)


def test_precision_export(precision, speed_data):
    s, v = speed_data
    idata = precision.to_inference_data(s, v, num_samples=200, chains=4, seed=1, weights=True)
    assert set(idata.groups()) == {"posterior", "log_likelihood", "posterior_predictive", "observed_data",
                                   "constant_data"}
    po = idata.posterior
    assert po["mu"].dims == ("chain", "draw", "obs") and po["mu"].shape == (4, 200, 60)
    mu, sigma = precision.speed(s)
    assert np.all(po["mu"].values == mu) and np.all(po["sigma"].values == sigma)
    np.testing.assert_allclose(po["precision"].values[1, 3], precision.precision(s, kind="ucb"))
    for layer, (w, b) in enumerate(precision._weights):
        assert po[f"weight_{layer}"].dims == ("chain", "draw", "head", f"weight_{layer}_in", f"weight_{layer}_out")
        np.testing.assert_array_equal(po[f"weight_{layer}"].values[0, 0], w)
        np.testing.assert_array_equal(po[f"bias_{layer}"].values[2, 5], b.reshape(w.shape[0], -1))
    assert list(po["head"].values) == ["mean", "log_var"]
    np.testing.assert_allclose(idata.log_likelihood["v"].values[3, 7], norm.logpdf(v, mu, sigma), rtol=1e-12)
    rep = idata.posterior_predictive["v"].values.reshape(800, 60)
    assert np.all(np.abs(rep.mean(0) - mu) <= Z * sigma / np.sqrt(800))
    assert np.all(np.abs(rep.std(0) / sigma - 1) <= Z * np.sqrt(0.5 / 800))
    np.testing.assert_array_equal(idata.observed_data["v"], v)
    np.testing.assert_array_equal(idata.constant_data["states"], s)
    assert po.attrs["guide"] == "empty (maximum likelihood)"
    again = precision.to_inference_data(s, v, num_samples=200, chains=4, seed=1)
    np.testing.assert_array_equal(again.posterior_predictive["v"], idata.posterior_predictive["v"])
    other = precision.to_inference_data(s, v, num_samples=200, chains=4, seed=2)
    assert not np.array_equal(other.posterior_predictive["v"], idata.posterior_predictive["v"])
    _arviz_tools(again)  # (without the ~8,500 weights: az.summary would list every one)


def test_precision_with_a_weight_prior_says_map(speed_data):
    s, v = speed_data
    pe = PrecisionEstimator(state_dim=1, seed=0, max_epochs=3, warmup_epochs=1)
    pe.net.layers[2].weight = PyroSample(dist.Normal(0.0, 1.0).expand([2, 64, 1]).to_event(3))
    pe.fit(s, v)
    idata = pe.to_inference_data(s, v, num_samples=10, chains=2, weights=True)
    assert idata.posterior.attrs["guide"] == "AutoDelta (MAP)"
    np.testing.assert_array_equal(idata.posterior["weight_2"].values[1, 9], pe._weights[2][0])


def test_ensemble_export(ensemble):
    pi, s, a = ensemble
    idata = pi.to_inference_data(s, a, num_samples=250, chains=4, seed=0)
    po = idata.posterior
    assert po["f"].dims == ("chain", "draw", "head", "obs", "action_dim") and po["f"].shape == (4, 250, 5, 50, 2)
    assert "head" not in idata.posterior_predictive["a"].dims and po.sizes["chain"] == 4
    heads = pi.heads_predict(s)
    assert np.all(po["f"].values == heads)
    np.testing.assert_allclose(po["action"].values[0, 0], pi.predict(s)[0])
    np.testing.assert_allclose(po["uncertainty"].values[0, 0], pi.uncertainty(s))
    sd = np.sqrt(0.5) * pi.y_scaler.std
    expect = logsumexp(norm.logpdf(a[None], heads, sd).sum(-1), axis=0) - np.log(5)
    np.testing.assert_allclose(idata.log_likelihood["a"].values[2, 1], expect, rtol=1e-10)
    # replicates: an equal mixture of N(f_h, ½ sd²) → mean = head mean, var = across-head var + ½ sd²
    rep = idata.posterior_predictive["a"].values.reshape(1000, 50, 2)
    var = heads.var(0) + sd**2
    assert np.all(np.abs(rep.mean(0) - heads.mean(0)) <= Z * np.sqrt(var / 1000))
    dev = rep - rep.mean(0)
    se_var = np.sqrt(((dev**4).mean(0) - rep.var(0) ** 2) / 1000)  # sd of a sample variance, from the draws
    assert np.all(np.abs(rep.var(0) - var) <= Z * se_var)
    np.testing.assert_array_equal(idata.observed_data["a"], a)
    again = pi.to_inference_data(s, a, num_samples=250, chains=4, seed=0)
    np.testing.assert_array_equal(again.posterior_predictive["a"], idata.posterior_predictive["a"])
    _arviz_tools(idata)


@pytest.mark.parametrize(
    "kwargs, match",
    [(dict(num_samples=0), "num_samples"), (dict(chains=0), "chains"), (dict(chains=1.5), "chains")],
)
def test_bad_draws_are_refused(precision, ensemble, speed_data, kwargs, match):
    s, v = speed_data
    with pytest.raises(ValueError, match=match):
        precision.to_inference_data(s, v, **kwargs)
    pi, s2, a = ensemble
    with pytest.raises(ValueError, match=match):
        pi.to_inference_data(s2, a, **kwargs)


def test_bad_data_is_refused(precision, ensemble, speed_data):
    s, v = speed_data
    with pytest.raises(ValueError, match="states"):
        precision.to_inference_data(np.zeros((60, 3)), v)
    with pytest.raises(ValueError, match="speeds"):
        precision.to_inference_data(s, v[:-1])
    pi, s2, a = ensemble
    with pytest.raises(ValueError, match="actions"):
        pi.to_inference_data(s2, a[:, :1])
    with pytest.raises(ValueError, match="actions"):
        pi.to_inference_data(s2, a[:-1])
    with pytest.raises(RuntimeError, match="not fitted"):
        EnsemblePolicy().to_inference_data(s2, a)
