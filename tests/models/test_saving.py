"""Saving and loading the chapter-3 models (bdi_ppl.models.saving); the policies' round trip is in the shared
contract (tests/models/contracts.py, SaveLoadContract)."""

from __future__ import annotations

import numpy as np
import pyro.distributions as dist
import pytest
from pyro.nn import PyroSample

from bdi_ppl.models import EnsemblePolicy
from bdi_ppl.models.mlp import MLPPolicy
from bdi_ppl.models.precision import PrecisionEstimator
from bdi_ppl.models.saving import load_model


def _speeds(n: int = 150):
    s = np.linspace(0.0, 10.0, n)[:, None]
    return np.c_[s, np.cos(s)], 1.0 + np.sin(s[:, 0]) ** 2


@pytest.mark.parametrize("input_dims", [None, (0,)], ids=["all-inputs", "input-dims"])
def test_precision_estimator_round_trip(tmp_path, input_dims):
    s, v = _speeds()
    pe = PrecisionEstimator(seed=2, max_epochs=5, input_dims=input_dims).fit(s, v)
    back = PrecisionEstimator.load(pe.save(tmp_path / "precision.pt"))
    for got, want in zip(back.speed(s), pe.speed(s), strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(back.precision(s), pe.precision(s))
    assert back.precision_one(s[3]) == pe.precision_one(s[3])
    assert back.input_dims == pe.input_dims and back.fit_report == pe.fit_report


def test_precision_estimator_with_a_prior_on_weights_predicts_from_its_map_weights(tmp_path):
    s, v = _speeds()
    pe = PrecisionEstimator(state_dim=2, seed=0, max_epochs=3, warmup_epochs=1)
    pe.net.layers[2].weight = PyroSample(dist.Normal(0.0, 1.0).expand([2, 64, 1]).to_event(3))
    pe.fit(s, v)
    back = load_model(pe.save(tmp_path / "p.pt"))
    np.testing.assert_array_equal(back.precision(s), pe.precision(s))


def test_a_loaded_policy_refits_like_a_fresh_one(tmp_path):
    s = np.linspace(-1, 1, 60)[:, None]
    a = np.sin(3 * s)
    pol = MLPPolicy(max_epochs=4, seed=5).fit(s, a)
    back = MLPPolicy.load(pol.save(tmp_path / "m.pt"))
    np.testing.assert_array_equal(back.fit(s, a).predict(s)[0], MLPPolicy(max_epochs=4, seed=5).fit(s, a).predict(s)[0])


def test_refusals(tmp_path):
    s = np.linspace(-1, 1, 30)[:, None]
    with pytest.raises(RuntimeError, match="not fitted"):
        EnsemblePolicy().save(tmp_path / "x.pt")
    path = EnsemblePolicy(heads=2, max_epochs=2).fit(s, s).save(tmp_path / "e.pt")
    with pytest.raises(ValueError, match="holds a EnsemblePolicy, not a PrecisionEstimator"):
        PrecisionEstimator.load(path)
    from bdi_ppl.mhgp import MHGP

    with pytest.raises(ValueError, match="holds a 'chapter3-model', expected 'mhgp'"):
        MHGP.load(path)
