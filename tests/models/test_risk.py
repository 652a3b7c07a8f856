"""Risk (3.4) on hand-made precision / policy models."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.models.risk import CollisionRisk, UncertaintyRisk
from bdi_ppl.protocols import RiskModel


class HandPrecision:
    def precision(self, s, kind="ucb"):
        mu, sigma = 1.0 + s[:, 0] ** 2, 0.5 * np.ones(len(s))
        return 1 / mu if kind == "mu" else 1 / (mu + sigma)


class HandPolicy:
    """Variance 2|x| in dim 0 and 4|x| in dim 1 ⇒ σ² = 3|x| (mean over dims); no .uncertainty."""

    def predict(self, s):
        x = np.abs(s[:, :1])
        return np.zeros((len(s), 2)), np.hstack([2 * x, 4 * x])


S = np.array([[0.0], [1.0], [2.0]])


def test_collision_risk_is_precision_times_uncertainty():
    r_ucb = CollisionRisk(HandPrecision(), HandPolicy(), kind="ucb").risk(S)
    r_mu = CollisionRisk(HandPrecision(), HandPolicy(), kind="mu").risk(S)
    np.testing.assert_allclose(r_ucb, [0.0, 3 / 2.5, 6 / 5.5])
    np.testing.assert_allclose(r_mu, [0.0, 3 / 2.0, 6 / 5.0])
    assert isinstance(CollisionRisk(HandPrecision(), HandPolicy()), RiskModel)


def test_uncertainty_risk_uses_policy_uncertainty():
    np.testing.assert_allclose(UncertaintyRisk(HandPolicy()).risk(S), [0.0, 3.0, 6.0])

    class WithUnc(HandPolicy):
        def uncertainty(self, s):
            return np.full(len(s), 7.0)

    np.testing.assert_allclose(UncertaintyRisk(WithUnc()).risk(S), 7.0)


def test_bad_input():
    with pytest.raises(ValueError, match="kind"):
        CollisionRisk(HandPrecision(), HandPolicy(), kind="lcb")
    with pytest.raises(TypeError, match="precision"):
        CollisionRisk(object(), HandPolicy())
    with pytest.raises(TypeError, match="policy"):
        UncertaintyRisk(object())
    with pytest.raises(ValueError, match="states"):
        UncertaintyRisk(HandPolicy()).risk(np.zeros(3))


def test_single_state_paths_agree_with_batched_ones():
    from bdi_ppl.models.ensemble import EnsemblePolicy
    from bdi_ppl.models.precision import PrecisionEstimator

    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (80, 2))
    pe = PrecisionEstimator(max_epochs=3).fit(s, np.abs(rng.standard_normal(80)))
    pi = EnsemblePolicy(max_epochs=3).fit(s, np.sin(s))
    for kind in ("mu", "ucb"):
        risk = CollisionRisk(pe, pi, kind=kind)
        batched = risk.risk(s[:6])
        np.testing.assert_allclose([risk.risk_one(x) for x in s[:6]], batched, rtol=1e-10)
        np.testing.assert_allclose([pe.precision_one(x, kind) for x in s[:6]], pe.precision(s[:6], kind), rtol=1e-10)
    unc = UncertaintyRisk(pi)
    np.testing.assert_allclose([unc.risk_one(x) for x in s[:6]], unc.risk(s[:6]), rtol=1e-10)
    # a risk model without the fast path falls back to the batched one
    plain = CollisionRisk(HandPrecision(), HandPolicy())
    assert plain.risk_one(np.array([1.0])) == pytest.approx(3 / 2.5)
