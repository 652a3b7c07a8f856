"""ArviZ export: the groups exist and az.summary / az.loo / az.plot_ppc work on them."""

from __future__ import annotations

import arviz as az
import matplotlib
import numpy as np
import pyro.distributions as dist
import torch
from pyro.nn import PyroSample

from bdi_ppl.models.mixture_gp import MHGP

matplotlib.use("Agg")


def _data():
    rng = np.random.default_rng(0)
    s = np.linspace(0.2, np.pi - 0.2, 30)[:, None]
    S = np.concatenate([s, s])
    return S, np.concatenate([np.sin(s), -np.sin(s)]) + 0.05 * rng.normal(size=(60, 1))


def test_inference_data_groups_and_tools():
    S, A = _data()
    m = MHGP(3, seed=0, max_iter=8).fit(S, A)
    idata = m.to_inference_data(num_samples=100)
    assert {"posterior", "log_likelihood", "posterior_predictive", "observed_data"} <= set(idata.groups())
    assert idata.posterior["pi"].shape == (1, 100, 3)
    assert idata.log_likelihood["a"].shape == (1, 100, 60)
    assert idata.posterior_predictive["a"].shape == (1, 100, 60, 1)
    assert np.allclose(idata.posterior["pi"].sum("component"), 1)
    summ = az.summary(idata, var_names=["pi"], kind="stats")
    assert len(summ) == 3
    loo = az.loo(idata)
    assert np.isfinite(loo.elpd_loo)
    az.plot_ppc(idata, num_pp_samples=20)


def test_latent_hyperparameters_appear_in_the_posterior():
    S, A = _data()
    m = MHGP(2, seed=0, max_iter=3)
    m.beta = PyroSample(dist.Gamma(torch.tensor(2.0, dtype=torch.float64), torch.tensor(0.1, dtype=torch.float64)))
    m.fit(S, A)
    idata = m.to_inference_data(num_samples=10)
    assert "beta" in idata.posterior
    assert np.allclose(idata.posterior["beta"].values.ravel(), m.posterior().hyper["beta"])
