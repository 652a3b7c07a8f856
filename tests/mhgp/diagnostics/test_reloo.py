"""Exact leave-one-out for MHGP through ``az.reloo`` (issue 15): the wrapper leaves out one point or one group,
refits, and scores the left-out actions by the refit's predictive (4.31, 4.32)."""

from __future__ import annotations

import copy
import warnings

import arviz as az
import numpy as np
import pytest
from scipy.stats import norm

from bdi_ppl.mhgp.diagnostics.compare import two_branch_data, two_branch_groups
from bdi_ppl.mhgp.diagnostics.reloo import MHGPSamplingWrapper, heldout_loglik
from bdi_ppl.mhgp.model import MHGP


@pytest.fixture(scope="module")
def grouped():
    S, A = two_branch_data(16, seed=0)
    groups = two_branch_groups(16, 4)
    return S, A, groups, MHGP(2, seed=0, max_iter=5).fit(S, A, groups=groups)


def test_heldout_loglik_is_the_mixture_of_predictive_products(grouped):
    S, A, groups, m = grouped
    pi = np.array([[0.3, 0.7], [0.9, 0.1]])
    X, Y = S[:3], A[:3]
    pred = m.predict(X)
    dens = norm.pdf(Y[None, :, 0], pred.mean[..., 0], np.sqrt(pred.var[..., 0]))  # [M, P]
    joint = np.log(pi @ dens.prod(1))  # one z for the three points
    np.testing.assert_allclose(heldout_loglik(m, X, Y, pi, grouped=True), joint, rtol=1e-10)
    np.testing.assert_allclose(heldout_loglik(m, X, Y, pi, grouped=False), np.log(pi @ dens), rtol=1e-10)


def test_sel_observations_leaves_out_one_group_or_one_point(grouped):
    S, A, groups, m = grouped
    w = MHGPSamplingWrapper(m, num_samples=5, chains=2)
    (S_in, A_in, g_in), (S_out, A_out) = w.sel_observations(np.array([2]))
    np.testing.assert_array_equal(S_out, S[groups == 2])
    np.testing.assert_array_equal(A_in, A[groups != 2])
    assert set(g_in) == {0, 1, 3}
    with pytest.raises(ValueError, match="idx must be one of"):
        w.sel_observations(4)
    S1, A1 = two_branch_data(8, seed=1)
    point = MHGPSamplingWrapper(MHGP(2, seed=0, max_iter=2).fit(S1, A1), num_samples=5, chains=2)
    (S_in, _, g_in), (S_out, _) = point.sel_observations(5)
    assert S_in.shape == (7, 1) and g_in is None and np.array_equal(S_out, S1[5:6])


def test_exact_loo_of_every_group_is_below_the_in_sample_density(grouped):
    """Refitting without each group (``k_thresh=-inf``: all four) gives each group's exact ``loo_i``; data the
    fit did not see are predicted worse than the same data in sample, group by group."""
    S, A, groups, m = grouped
    w = MHGPSamplingWrapper(m, num_samples=100, chains=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loo = az.reloo(w, k_thresh=-np.inf, verbose=False)
    assert int(loo.n_data_points) == 4 and np.all(loo.pareto_k.values == 0)
    pi = m.to_inference_data(num_samples=100, chains=2, store_f=False).posterior["pi"].values.reshape(-1, 2)
    for e in range(4):
        rows = groups == e
        ll = heldout_loglik(m, S[rows], A[rows], pi, grouped=True)
        in_sample = np.log(np.mean(np.exp(ll - ll.max()))) + ll.max()
        assert np.isfinite(loo.loo_i.values[e]) and loo.loo_i.values[e] < in_sample, e
    assert loo.elpd_loo == pytest.approx(loo.loo_i.values.sum())


def test_each_record_is_scored_by_its_own_refit(grouped):
    """Two refits' records used out of order are each scored by the refit that made them; a record the wrapper
    did not make (or one used twice) is refused, named."""
    S, A, groups, m = grouped
    w = MHGPSamplingWrapper(m, num_samples=5, chains=2)
    kept, out = {}, {}
    for e in (1, 3):
        kept[e], out[e] = w.sel_observations(e)
    idata = {e: w.get_inference_data(w.sample(kept[e])) for e in (1, 3)}
    refit3 = copy.deepcopy(m).fit(*kept[3][:2], groups=kept[3][2])
    pi3 = idata[3].posterior["pi"].values.reshape(-1, 2)
    ll3 = w.log_likelihood__i(out[3], idata[3])  # the later refit's record first
    np.testing.assert_allclose(ll3.values.ravel(), heldout_loglik(refit3, *out[3], pi3, grouped=True), rtol=1e-8)
    assert np.isfinite(w.log_likelihood__i(out[1], idata[1]).values).all()
    with pytest.raises(ValueError, match="idata__i must be a record made by this wrapper"):
        w.log_likelihood__i(out[1], idata[1])
    with pytest.raises(ValueError, match="idata__i must be a record made by this wrapper"):
        w.log_likelihood__i(out[1], m.to_inference_data(num_samples=5, chains=2, store_f=False))
