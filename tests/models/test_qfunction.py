"""QFunction: learns where on-policy episodes succeed vs fail (TD as ThriftyDAgger, and MC)."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.data import Demonstrations
from bdi_ppl.models.qfunction import QFunction


class SignPolicy:
    """π(s) = +0.1 right of 0.5 (heads to the goal at 1), −0.1 left of it (falls off at 0)."""

    def predict(self, s):
        a = np.where(s[:, :1] > 0.5, 0.1, -0.1)
        return a, np.zeros_like(a)


def episodes(n_ep: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    pi = SignPolicy()
    S, A, S2, succ, done = [], [], [], [], []
    for _ in range(n_ep):
        x = rng.uniform(0.05, 0.95)
        while True:
            a = pi.predict(np.array([[x]]))[0][0, 0]
            x2 = x + a + 0.01 * rng.standard_normal()
            end = x2 >= 1.0 or x2 <= 0.0
            for lst, val in ((S, [x]), (A, [a]), (S2, [x2]), (succ, x2 >= 1.0), (done, end)):
                lst.append(val)
            x = x2
            if end:
                break
    return tuple(np.asarray(v, dtype=float) for v in (S, A, S2)) + (np.array(succ), np.array(done))


@pytest.mark.parametrize("target", ["td", "mc"])
def test_safety_is_high_where_episodes_succeed(target):
    s, a, s2, succ, done = episodes()
    q = QFunction(target=target, num_steps=1500, seed=0).fit(s, a, s2, succ, done, policy=SignPolicy())
    good = np.array([[0.7], [0.8], [0.9]])
    bad = np.array([[0.1], [0.2], [0.3]])
    pg, pb = SignPolicy().predict(good)[0], SignPolicy().predict(bad)[0]
    assert q.safety(good, pg).min() > 0.6
    assert q.safety(bad, pb).max() < 0.4
    np.testing.assert_allclose(q.risk(good, pg), 1 - q.safety(good, pg))
    assert q.fit_report.seconds > 0


def test_same_seed_same_fit_and_fit_demos():
    s, a, s2, succ, done = episodes(10)
    ep = np.cumsum(np.r_[0, done[:-1]]).astype(int)
    ep_success = np.array([succ[ep == e].any() for e in range(ep.max() + 1)])
    demos = Demonstrations.from_arrays(s, a, next_states=s2, episode=ep, success=ep_success,
                                       speeds=np.zeros(len(s)))
    q1 = QFunction(target="mc", num_steps=100, seed=3).fit_demos(demos)
    q2 = QFunction(target="mc", num_steps=100, seed=3).fit(s, a, s2, succ, done)
    np.testing.assert_array_equal(q1.safety(s, a), q2.safety(s, a))


def test_bad_input():
    s, a, s2, succ, done = episodes(3)
    with pytest.raises(ValueError, match="policy"):
        QFunction(target="td").fit(s, a, s2, succ, done)
    with pytest.raises(ValueError, match="success"):
        QFunction(target="mc").fit(s, a, s2, np.ones(len(s), bool), np.zeros(len(s), bool))
    with pytest.raises(ValueError, match="target"):
        QFunction(target="sarsa")
    with pytest.raises(ValueError, match="actions"):
        QFunction(target="mc").fit(s, a[:-1], s2, succ, done)
