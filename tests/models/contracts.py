"""The contract every policy's tests inherit (DESIGN.md example 6): shapes, dtypes, seeding,
act == predict mean, bad input, no global Pyro/torch state."""

from __future__ import annotations

import numpy as np
import pyro
import pytest
import torch

from bdi_ppl.protocols import Policy


def toy_data(n: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1.0, 1.0, (n, 2))
    a = np.stack([np.sin(2 * s[:, 0]), s[:, 0] * s[:, 1]], axis=1)
    return s, a


class PolicyContract:
    """Subclasses set ``make(seed) -> unfitted policy``; ``deterministic_act`` says whether
    ``act(s) == predict(s)[0]``."""

    deterministic_act = True

    def make(self, seed: int):  # pragma: no cover - abstract
        raise NotImplementedError

    @pytest.fixture(scope="class")
    @classmethod
    def fitted(cls):
        s, a = toy_data()
        return cls().make(0).fit(s, a), s, a

    def test_is_policy(self, fitted):
        assert isinstance(fitted[0], Policy)

    def test_shapes_and_dtypes(self, fitted):
        pi, s, a = fitted
        mean, var = pi.predict(s[:7])
        assert mean.shape == var.shape == (7, 2)
        assert mean.dtype == var.dtype == np.float64
        assert np.all(var >= 0) and np.all(np.isfinite(mean))
        pi.reset(np.random.default_rng(0))
        act = pi.act(s[0])
        assert act.shape == (2,) and act.dtype == np.float64

    def test_act_matches_predict(self, fitted):
        pi, s, _ = fitted
        if not self.deterministic_act:
            pytest.skip("stochastic per-episode policy: see its own act test")
        mean, _ = pi.predict(s[:5])
        np.testing.assert_allclose(np.stack([pi.act(x) for x in s[:5]]), mean, rtol=1e-12, atol=1e-12)

    def test_same_seed_same_fit_and_different_seed_differs(self, fitted):
        pi, s, a = fitted
        again = self.make(0).fit(s, a)
        np.testing.assert_array_equal(again.predict(s)[0], pi.predict(s)[0])
        other = self.make(1).fit(s, a)
        assert not np.allclose(other.predict(s)[0], pi.predict(s)[0])

    def test_fits_the_data_better_than_the_mean(self, fitted):
        pi, s, a = fitted
        err = np.mean((pi.predict(s)[0] - a) ** 2)
        assert err < 0.5 * np.mean((a - a.mean(0)) ** 2)

    def test_no_global_state(self):
        s, a = toy_data(40)
        state = torch.random.get_rng_state()
        self.make(3).fit(s, a)
        assert len(pyro.get_param_store().keys()) == 0
        assert torch.equal(state, torch.random.get_rng_state())

    def test_bad_input(self, fitted):
        pi, s, a = fitted
        bad = s.copy()
        bad[0, 0] = np.nan
        with pytest.raises(ValueError, match="states"):
            self.make(0).fit(bad, a)
        with pytest.raises(ValueError, match="actions"):
            self.make(0).fit(s, a[:-1])
        with pytest.raises(ValueError, match="states"):
            pi.predict(s[:, :1])
        with pytest.raises(RuntimeError, match="not fitted"):
            self.make(0).predict(s)


class SaveLoadContract:
    """A fitted model saved and loaded (:mod:`bdi_ppl.models.saving`) predicts bit-identically; uses the policy
    contract's ``fitted`` fixture."""

    def test_save_load_predicts_identically(self, fitted, tmp_path):
        pi, s, _ = fitted
        path = pi.save(tmp_path / "policy.pt")
        back = type(pi).load(path)
        assert type(back) is type(pi) and back is not pi
        for got, want in zip(back.predict(s), pi.predict(s), strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.stack([back.act(x) for x in s[:5]]), np.stack([pi.act(x) for x in s[:5]]))
        assert back.uncertainty_one(s[0]) == pi.uncertainty_one(s[0])

    def test_every_attribute_of_a_fit_is_kept(self, fitted):
        """A new attribute set by ``fit`` must be declared in ``_FITTED`` (kept in a file) or ``_DERIVED``."""
        from bdi_ppl.persist import constructor_settings

        pi = fitted[0]
        fresh = type(pi)(**constructor_settings(pi))
        known = set(vars(fresh)) | set(pi._FITTED) | set(pi._DERIVED)  # beyond a fresh one
        own = {k for k in vars(pi) if not k.startswith(("_pyro", "_forward", "_backward", "_state_dict", "_load"))}
        own -= {"_parameters", "_buffers", "_modules", "_non_persistent_buffers_set", "_is_full_backward_hook"}
        assert own <= known, f"undeclared fitted attributes: {sorted(own - known)}"
