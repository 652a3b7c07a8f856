"""CVAEPolicy: contract, two branches are represented, per-episode latent, ELBO consistency."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pyro.infer import TraceMeanField_ELBO

from bdi_ppl.models.cvae import CVAEPolicy
from bdi_ppl.models.nets import local_params
from tests.models.contracts import PolicyContract, toy_data


class TestCVAEContract(PolicyContract):
    deterministic_act = False

    def make(self, seed):
        return CVAEPolicy(max_epochs=60, kl_warmup_epochs=20, seed=seed)

    def test_act_decodes_the_episode_latent(self, fitted):
        pi, s, _ = fitted
        pi.reset(np.random.default_rng(5))
        z = pi.z.copy()
        np.testing.assert_allclose(pi.act(s[0]), pi.decode(s[:1], z)[0])
        pi.reset(np.random.default_rng(5))
        np.testing.assert_array_equal(pi.z, z)  # same rng ⇒ same episode latent
        assert np.allclose(pi.act(s[1]), pi.decode(s[1:2], z)[0])


@pytest.fixture(scope="module")
def two_branches():
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (500, 1))
    a = np.where(rng.uniform(size=(500, 1)) < 0.5, -1.0, 1.0)  # a = ±1 at the same states
    return CVAEPolicy(max_epochs=120, seed=0).fit(s, a)


def test_represents_two_branches(two_branches):
    pi = two_branches
    acts = []
    for k in range(200):
        pi.reset(np.random.default_rng(k))
        acts.append(pi.act(np.array([0.3]))[0])
    acts = np.asarray(acts)
    # bimodal, not ≈ 0: most decoded actions sit near ±1, both signs occur
    assert np.mean(np.abs(acts) > 0.5) > 0.6, acts
    assert 0.15 < np.mean(acts > 0) < 0.85
    mean, var = pi.predict(np.array([[0.3]]))
    assert var[0, 0] > 0.3  # the latent spread covers both branches


def test_predict_is_reproducible(two_branches):
    s = np.linspace(-1, 1, 5)[:, None]
    np.testing.assert_array_equal(two_branches.predict(s)[0], two_branches.predict(s)[0])


def test_fast_elbo_equals_pyro_meanfield_elbo():
    s, a = toy_data(30)
    pi = CVAEPolicy(max_epochs=2, kl_warmup_epochs=0, seed=0).fit(s, a)
    x, y = torch.randn(8, 2), torch.randn(8, 2)
    with local_params():
        torch.manual_seed(11)
        pyro_loss = TraceMeanField_ELBO().differentiable_loss(pi, pi.guide, x, y, 30) / 30
        torch.manual_seed(11)
        fast = pi._elbo_fast(x, y, 30)
    torch.testing.assert_close(fast, pyro_loss, rtol=1e-5, atol=1e-5)


def test_defaults_follow_table_c5():
    pi = CVAEPolicy()
    assert (pi.latent_dim, pi.hidden, pi.activation, pi.lr, pi.weight_decay, pi.batch_size) == (
        5, (64, 64), "relu", 1e-3, 1e-5, 64)
