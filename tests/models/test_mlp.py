"""MLPPolicy tests (the shared policy contract is in tests/models/contracts.py)."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.models.mlp import MLPPolicy
from tests.models.contracts import PolicyContract, SaveLoadContract, toy_data


class TestMLPContract(PolicyContract, SaveLoadContract):
    def make(self, seed):
        return MLPPolicy(max_epochs=60, seed=seed)


def test_mlp_variance_is_zero_and_defaults_follow_table_c4():
    s, a = toy_data()
    pi = MLPPolicy(max_epochs=30).fit(s, a)
    assert np.all(pi.predict(s)[1] == 0.0)
    assert (pi.lr, pi.weight_decay, pi.batch_size, pi.activation, pi.hidden) == (1e-2, 1e-5, 128, "tanh", (64, 64))


def test_mlp_hgdagger_configuration_runs():
    s, a = toy_data()
    pi = MLPPolicy(activation="hardswish", lr=1e-3, batch_size=100, max_epochs=5).fit(s, a)
    assert pi.net.activation == "hardswish"


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="activation"):
        MLPPolicy(activation="gelu").fit(*toy_data(10))
    with pytest.raises(ValueError, match="lr"):
        MLPPolicy(lr=0.0)


def test_mlp_pins_constant_and_thresholds_two_valued_action_dimensions():
    s, a = toy_data(60)
    a = np.column_stack([a, np.full(len(a), 0.5), np.where(s[:, 0] > 0, 1.0, -1.0)])
    pi = MLPPolicy(max_epochs=20, seed=0).fit(s, a)
    mean, var = pi.predict(s)
    assert np.all(mean[:, 2] == 0.5) and np.all(np.isin(mean[:, 3], (-1.0, 1.0))) and np.all(var == 0.0)
    np.testing.assert_allclose(pi.act(s[0]), mean[0])
    old = MLPPolicy(max_epochs=20, seed=0, constant_actions="fit", binary_actions="fit").fit(s, a)
    assert not np.all(np.isin(old.predict(s)[0][:, 3], (-1.0, 1.0)))


def test_held_out_stopping_trains_one_network_on_the_other_demonstrations():
    from bdi_ppl.models.mlp import MLPPolicy

    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (200, 2))
    groups = np.repeat(np.arange(5), 40)
    pi = MLPPolicy(validation=0.2, max_epochs=200, patience=10, seed=0).fit(s, np.sin(3 * s), groups=groups)
    assert pi.validation == 0.2 and len(pi.fit_report.best_epochs) == 1
    assert pi.fit_report.best_epochs[0] < pi.fit_report.epochs <= pi.fit_report.best_epochs[0] + 1 + 10
