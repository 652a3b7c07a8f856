"""Saving and loading a fitted MHGP (bdi_ppl.mhgp.saving): bit-identical predictions for every model variant,
custom kernels and priors loaded into a model built the same way, and clear refusals."""

from __future__ import annotations

import gpytorch
import numpy as np
import pyro.distributions as dist
import pytest
import torch
from pyro.nn import PyroSample

from bdi_ppl.mhgp import MHGP
from bdi_ppl.mhgp.hyper import DT
from bdi_ppl.mhgp.svi import SVIEngine


def _data(n: int = 40):
    rng = np.random.default_rng(1)
    S = rng.uniform(0, 6, (n, 1))
    return S, np.sin(S) + 0.1 * rng.normal(size=S.shape)


def _assert_same_predictions(a: MHGP, b: MHGP, S: np.ndarray) -> None:
    pa, pb = a.predict(S), b.predict(S)
    for name in ("action", "mean", "var", "selected", "disturbance"):
        np.testing.assert_array_equal(getattr(pb, name), getattr(pa, name), err_msg=name)
    np.testing.assert_array_equal(b.as_policy().act(S[0]), a.as_policy().act(S[0]))
    assert b.elbo() == a.elbo()
    np.testing.assert_array_equal(b.posterior().resp, a.posterior().resp)


VARIANTS = {
    "default": lambda: MHGP(2, max_iter=3),
    "thesis-unit-rbf": lambda: MHGP.thesis_defaults(num_components=2, max_iter=3),
    "homoscedastic": lambda: MHGP(2, heteroscedastic=False, max_iter=3),
    "warm-start-local-select": lambda: MHGP(3, max_iter=3, warm_start=True, select="local"),
    "low-rank": lambda: MHGP(2, max_iter=2, lowrank_min_points=10, rank_tol=1e-3),
}


@pytest.mark.parametrize("make", VARIANTS.values(), ids=VARIANTS.keys())
def test_round_trip_predicts_bit_identically(make, tmp_path):
    S, A = _data()
    m = make().fit(S, A)
    back = MHGP.load(m.save(tmp_path / "m.pt"))
    Snew = np.linspace(-1, 7, 25)[:, None]
    _assert_same_predictions(m, back, Snew)
    assert back.history == m.history and back.select == m.select and back.num_components == m.num_components


def test_groups_and_episode_gate_round_trip(tmp_path):
    S, A = _data(40)
    m = MHGP(2, max_iter=3, episode_gate=True).fit(S, A, groups=np.repeat(np.arange(4), 10))
    back = MHGP.load(m.save(tmp_path / "g.pt"))
    assert back.num_groups == 4 and back.episode_gate
    _assert_same_predictions(m, back, S[:7])


def test_svi_engine_state_round_trips(tmp_path):
    S, A = _data(60)
    m = MHGP(2, engine=SVIEngine(batch_size=16, num_inducing=8, max_epochs=2, min_epochs=2)).fit(S, A)
    back = MHGP.load(m.save(tmp_path / "svi.pt"))
    assert back.state_.sparse is not None and back.engine is None
    _assert_same_predictions(m, back, S[:9])


def test_a_loaded_model_starts_a_continued_fit(tmp_path):
    S, A = _data(40)
    m = MHGP(2, max_iter=3).fit(S[:30], A[:30])
    back = MHGP.load(m.save(tmp_path / "c.pt"))
    a = MHGP(2, max_iter=2).fit(S, A, init_from=m)
    b = MHGP(2, max_iter=2).fit(S, A, init_from=back)
    np.testing.assert_array_equal(b.predict(S).action, a.predict(S).action)


def _with_prior(m: MHGP) -> MHGP:
    m.kernel_f[0].base_kernel.raw_lengthscale = PyroSample(dist.Normal(torch.full((1, 1), -1.0, dtype=DT),
                                                                       0.1).to_event(2))
    return m


def test_custom_kernel_and_prior_load_into_a_model_built_the_same_way(tmp_path):
    S, A = _data()
    kernel = gpytorch.kernels.ScaleKernel(gpytorch.kernels.MaternKernel(nu=1.5))
    m = _with_prior(MHGP(2, kernel=kernel, max_iter=3)).fit(S, A)
    path = m.save(tmp_path / "custom.pt")
    with pytest.raises(ValueError, match="priors on kernel_f.0.base_kernel.raw_lengthscale.*pass it as model="):
        MHGP.load(path)
    with pytest.raises(ValueError, match="model has priors on nothing"):
        MHGP.load(path, model=MHGP(2, kernel=kernel))
    with pytest.raises(ValueError, match=r"kernel_f\[0\] is not built like the saved one"):
        MHGP.load(path, model=_with_prior(MHGP(2)))
    back = MHGP.load(path, model=_with_prior(MHGP(2, kernel=kernel)))
    _assert_same_predictions(m, back, S[:11])


def test_custom_kernel_without_model_is_refused(tmp_path):
    S, A = _data(20)
    m = MHGP(1, kernel=gpytorch.kernels.MaternKernel(nu=2.5), max_iter=2).fit(S, A)
    with pytest.raises(ValueError, match="custom kernel"):
        MHGP.load(m.save(tmp_path / "k.pt"))
    with pytest.raises(ValueError, match="num_components=2, the file"):
        MHGP.load(tmp_path / "k.pt", model=MHGP(2, kernel=gpytorch.kernels.MaternKernel(nu=2.5)))


def test_unfitted_model_cannot_be_saved(tmp_path):
    with pytest.raises(RuntimeError, match="fit"):
        MHGP(2).save(tmp_path / "u.pt")


def test_a_policy_keeps_its_model(tmp_path):
    """A loop hands back the policy view; its ``model`` is the fitted MHGP, which saves and loads as usual."""
    S, A = _data()
    m = MHGP(2, max_iter=3).fit(S, A)
    policy = m.as_policy()
    assert policy.model is m
    back = MHGP.load(policy.model.save(tmp_path / "p.pt")).as_policy()
    np.testing.assert_array_equal(back.act(S[3]), policy.act(S[3]))
