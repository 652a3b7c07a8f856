"""MHGP component selection: (4.34) versus the local-responsibility rule, on a constructed mixture where a
flat (very long lengthscale) component has the least predictive variance everywhere."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.model import MHGP


def flat_versus_local(select: str) -> MHGP:
    """Two components on 1-D data: component 0 owns 16 points in ``s ∈ [0, 3]`` where ``a = sin(2s)``
    (lengthscale 0.4), component 1 owns 200 points in ``s ∈ [6, 12]`` where ``a = 0.5`` (lengthscale
    1000, i.e. flat: its latent variance is tiny everywhere, like the traced 286 cm component).
    The responsibilities and hyperparameters are set by hand (no fit), so the case is exact."""
    n0, n1 = 16, 200
    s0 = np.linspace(0, 3, n0)
    s1 = np.linspace(6, 12, n1)
    S = np.r_[s0, s1][:, None]
    A = np.r_[np.sin(2 * s0), np.full(n1, 0.5)][:, None]
    m = MHGP(2, kernel=MHGP.unit_rbf(), noise_kernel=MHGP.unit_rbf(), select=select, rank_tol=0.0, seed=0)
    m.setup(S, A)
    with torch.no_grad():
        m.kernel_f[0].lengthscale = 0.4
        m.kernel_f[1].lengthscale = 1000.0
        m.r = torch.tensor(np.c_[np.r_[np.ones(n0), np.zeros(n1)], np.r_[np.zeros(n0), np.ones(n1)]])
        m.beta_a, m.beta_b = update_sticks(m.r, m.beta.detach())
    return m


QUERIES = np.array([[0.4], [1.1], [2.0], [2.7]])  # inside component 0's data, where a = sin(2s) ≠ 0.5


def test_variance_rule_picks_the_flat_component():
    """The premise: (4.34) picks the flat component inside the other component's data."""
    m = flat_versus_local("variance")
    pred = m.predict(QUERIES)
    assert np.all(pred.selected == 1), pred.selected
    assert np.abs(pred.action[:, 0] - np.sin(2 * QUERIES[:, 0])).max() > 0.3


@pytest.mark.parametrize("policy_view", [False, True])
@pytest.mark.parametrize("select", ["local", "gated"])
def test_local_rules_pick_the_owner(policy_view, select):
    m = flat_versus_local(select)
    pred = m.predict(QUERIES)
    assert np.all(pred.selected == 0), pred.selected
    assert np.abs(pred.action[:, 0] - np.sin(2 * QUERIES[:, 0])).max() < 0.05
    if policy_view:  # act() takes the same choice as predict()
        pol = m.as_policy()
        for q, a in zip(QUERIES, pred.action, strict=True):
            assert np.allclose(pol.act(q), a, atol=1e-9)
    far = m.predict(np.array([[9.0]]))  # inside component 1's data both rules agree
    assert far.selected[0] == 1


def test_gated_rule_keeps_the_variance_choice_where_several_explain_the_data():
    """Where two components share the local responsibility, "gated" is (4.34) between them; where no
    component reaches the share, it falls back to (4.34) over all active components."""
    m = flat_versus_local("gated")
    with torch.no_grad():  # the flat component also explains half of component 0's points
        r = m.r.clone()
        r[:16, 0], r[:16, 1] = 0.5, 0.5
        m.r = r
    assert np.all(m.predict(QUERIES).selected == 1)  # both allowed: the flat one has the least variance
    m.select_min_resp = 0.6
    m._predictor = None
    assert np.all(m.predict(QUERIES).selected == 1)  # none reaches 0.6: every active one is allowed
    with pytest.raises(ValueError, match="select_min_resp"):
        MHGP(2, select="gated", select_min_resp=1.5)


def test_local_rule_skips_near_empty_components():
    m = flat_versus_local("local")
    m.min_component_mass = 50.0  # component 0 holds 16 points: below the threshold, never selected
    assert np.all(m.predict(QUERIES).selected == 1)


def test_bad_select():
    with pytest.raises(ValueError, match="select"):
        MHGP(2, select="nearest")


def two_ways(episode_gate: bool) -> MHGP:
    """Two demonstrations of opposite ways on 1-D data, one component each (hand-set, no fit): way A (13 points,
    ``s ∈ [0, 1.2]``, ``a = +1``) and way B (200 points, ``s ∈ [0.8, 2]``, ``a = −1``) overlap on
    ``[0.8, 1.2]``, where B's many points hold the local responsibility and the least variance, as the table
    sweep's two orders do where their states nearly coincide."""
    n0, n1 = 13, 200
    s0, s1 = np.linspace(0, 1.2, n0), np.linspace(0.8, 2.0, n1)
    S = np.r_[s0, s1][:, None]
    A = np.r_[np.ones(n0), -np.ones(n1)][:, None]
    groups = np.r_[np.zeros(n0, int), np.ones(n1, int)]
    m = MHGP(2, kernel=MHGP.unit_rbf(), noise_kernel=MHGP.unit_rbf(), select="gated", rank_tol=0.0, seed=0,
             episode_gate=episode_gate)
    m.setup(S, A, groups=groups)
    with torch.no_grad():
        for k in m.kernel_f:
            k.lengthscale = 0.4
        m.r = torch.tensor(np.c_[1.0 - groups, groups].astype(float))
        m.beta_a, m.beta_b = update_sticks(m.r, m.beta.detach())
    return m


def roll(policy, s0: float = 0.1, steps: int = 60, dt: float = 0.05) -> np.ndarray:
    """States of ``s_{t+1} = s_t + dt · a_t`` under ``policy`` from ``s0``."""
    policy.reset()
    s = [s0]
    for _ in range(steps):
        s.append(s[-1] + dt * float(policy.act(np.array([s[-1]]))[0]))
    return np.array(s)


def test_episode_gate_keeps_an_episode_on_the_way_it_started():
    """Per state, the episode started on way A turns back where B's data begins and chatters there; under
    ``episode_gate`` B is implausible given the episode's first steps (it would have moved the other way),
    so the episode goes on through the overlap to A's end."""
    per_state = roll(two_ways(False).as_policy())
    assert per_state.max() < 1.0, per_state.max()  # the premise: B takes over in the overlap
    gated = two_ways(True)
    pol = gated.as_policy()
    s = roll(pol)
    assert s.max() > 1.3 and np.all(np.diff(s[:25]) > 0), s
    assert np.allclose(roll(pol), s)  # reset() starts a new episode: the same states again
    # the first action is the per-state rule's; predict() stays per state
    assert np.allclose(gated.as_policy().act(np.array([0.1])), two_ways(False).as_policy().act(np.array([0.1])))
    assert gated.predict(np.array([[1.0]])).selected[0] == 1


def test_episode_gate_needs_groups_and_a_bool():
    S = np.linspace(0, 1, 10)[:, None]
    with pytest.raises(ValueError, match="episode_gate needs one assignment per demonstration"):
        MHGP(2, episode_gate=True).setup(S, S)
    with pytest.raises(ValueError, match="episode_gate must be True or False"):
        MHGP(2, episode_gate="yes")
