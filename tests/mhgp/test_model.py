"""MHGP: recovery of branches and of a varying noise level, records and shapes, bad input, priors,
the Policy/DisturbanceModel view."""

from __future__ import annotations

import gpytorch
import numpy as np
import pyro.distributions as dist
import pytest
import torch
from pyro.nn import PyroSample

from bdi_ppl.mhgp.model import MHGP
from bdi_ppl.protocols import DisturbanceModel, Policy

DT = torch.float64


def two_branches(n: int = 60, seed: int = 0):
    """a = +sin(s) and a = −sin(s) at the same inputs (s in [0.2, π − 0.2], branches never cross)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.2, np.pi - 0.2, n)[:, None]
    S = np.concatenate([s, s])
    A = np.concatenate([np.sin(s), -np.sin(s)]) + 0.05 * rng.normal(size=(2 * n, 1))
    return S, A


@pytest.fixture(scope="module")
def branches_fit():
    S, A = two_branches()
    return S, A, MHGP(3, seed=0).fit(S, A)


def test_mixture_recovers_two_branches(branches_fit):
    S, A, m = branches_fit
    r = m.posterior().resp
    big = np.argsort(r.sum(0))[-2:]
    assert r.sum(0)[big].min() > 50  # two components hold the data
    top = r.max(1)
    assert np.mean(top > 0.99) > 0.95  # well-separated responsibilities
    branch = np.r_[np.zeros(60), np.ones(60)]
    lab = r.argmax(1)
    assert len(set(lab[branch == 0])) == 1 and len(set(lab[branch == 1])) == 1 and lab[0] != lab[-1]
    s_test = np.array([[0.8], [1.5], [2.3]])
    pred = m.predict(s_test)
    for sign in (+1, -1):
        err = [np.abs(pred.mean[k, :, 0] - sign * np.sin(s_test[:, 0])).max() for k in big]
        assert min(err) < 0.1, (sign, err)


def test_unimodal_predicts_the_mean_of_the_branches():
    S, A = two_branches()
    m = MHGP(1, seed=0, max_iter=10).fit(S, A)
    pred = m.predict(np.array([[0.8], [1.5], [2.3]]))
    assert np.abs(pred.action).max() < 0.15


def test_disturbance_follows_a_tenfold_noise_level():
    rng = np.random.default_rng(1)
    s = rng.uniform(0, 1, (300, 1))
    true_var = 0.01 * 10 ** s[:, 0]
    A = np.sin(3 * s) + np.sqrt(true_var)[:, None] * rng.normal(size=s.shape)
    m = MHGP(1, seed=0, max_iter=60, m_steps=10).fit(s, A)
    grid = np.linspace(0.05, 0.95, 10)[:, None]
    est = m.predict(grid).disturbance[:, 0]
    ratio = est / (0.01 * 10 ** grid[:, 0])
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    assert est[-1] / est[0] > 3  # it varies, not a constant


def test_records_and_shapes(branches_fit):
    S, A, m = branches_fit
    N, M, D = 120, 3, 1
    post = m.posterior(full_cov=True)
    assert post.resp.shape == (N, M) and np.allclose(post.resp.sum(1), 1)
    assert post.beta_a.shape == (M,) and post.beta_b.shape == (M,)
    assert post.f_mean.shape == (M, N, D) and post.f_var.shape == (M, N, D)
    assert post.f_cov.shape == (M, D, N, N) and post.g_cov.shape == (D, N, N)
    assert post.Kf.shape == (M, N, N) and post.Kg.shape == (N, N)
    assert np.allclose(np.diagonal(post.f_cov, axis1=-2, axis2=-1).transpose(0, 2, 1), post.f_var, atol=1e-10)
    assert {"mu0", "beta", "Lambda"} <= set(post.hyper)
    p = m.predict(S[:7])
    assert p.mean.shape == (M, 7, D) and p.var.shape == (M, 7, D)
    assert p.selected.shape == (7,) and p.action.shape == (7, D) and p.disturbance.shape == (7, D)
    assert p.weights.shape == (M,) and abs(p.weights.sum() - 1) < 1e-8
    assert np.allclose(p.action, p.mean[p.selected, np.arange(7)])


def test_predict_matches_posterior_at_training_points(branches_fit):
    S, A, m = branches_fit
    post, pred = m.posterior(), m.predict(S)
    # differs only by the JITTER on the training Gram diagonal (JITTER · alpha_n)
    assert np.allclose(pred.mean, post.f_mean, atol=1e-4)
    assert np.allclose(pred.g_mean, post.g_mean, atol=1e-6)
    assert np.allclose(pred.g_var, post.g_var, atol=1e-6)


def test_policy_protocols(branches_fit):
    S, A, m = branches_fit
    pol = m.as_policy()
    assert isinstance(pol, Policy) and isinstance(pol, DisturbanceModel)
    pol.reset(np.random.default_rng(0))
    pred = m.predict(S[:5])
    for i in range(5):
        assert np.allclose(pol.act(S[i]), pred.action[i], atol=1e-9)
    mean, var = pol.predict(S[:5])
    assert mean.shape == (5, 1) and var.shape == (5, 1) and np.all(var > 0)
    assert np.allclose(pol.variance(S[:5]), pred.disturbance)


def test_homoscedastic_switch_and_variance():
    S, A = two_branches(30)
    m = MHGP(2, heteroscedastic=False, seed=0, max_iter=10).fit(S, A)
    post = m.posterior()
    assert "noise" in post.hyper and "Lambda" not in post.hyper
    v = m.as_policy().variance(S[:3])
    assert np.allclose(v, post.hyper["noise"][None].repeat(3, 0))


@pytest.mark.parametrize(
    "S,A,msg",
    [
        (np.array([[0.0], [np.nan]]), np.zeros((2, 1)), "NaN"),
        (np.zeros((3, 1)), np.zeros((4, 1)), "shape mismatch"),
        (np.zeros((1, 1)), np.zeros((1, 1)), "at least 2"),
        (np.zeros((3, 1, 1)), np.zeros((3, 1)), "2-D"),
        (np.zeros((3, 1)), np.array([[0.0], [np.inf], [1.0]]), "NaN or inf"),
    ],
    ids=["nan-S", "mismatch", "N<2", "3-D", "inf-A"],
)
def test_bad_input(S, A, msg):
    with pytest.raises(ValueError, match=msg):
        MHGP(2).fit(S, A)


@pytest.mark.parametrize("M", [0, -1, 2.5])
def test_bad_num_components(M):
    with pytest.raises(ValueError, match="num_components"):
        MHGP(M)


def test_initialisation_factors_of_table_c2():
    """C.2.1: lengthscales at |max S − min S|, μ0 = log(0.01 var(a*)); Table C.2 scales both."""
    S, A = two_branches(20)
    span, var_a = float(S.max() - S.min()), float(A.var())
    for ls_factor, mu0_factor in [(1.0, 0.01), (0.1, 0.001), (10.0, 0.1)]:
        m = MHGP(2, lengthscale_init=ls_factor, mu0_init=mu0_factor).setup(S, A)
        for k in [*m.kernel_f, m.kernel_g]:
            assert float(k.base_kernel.lengthscale.detach()) == pytest.approx(ls_factor * span)
        assert float(m.mu0.detach()) == pytest.approx(np.log(mu0_factor * var_a))


@pytest.mark.parametrize("name", ["lengthscale_init", "mu0_init"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "1"])
def test_bad_initialisation_factors(name, value):
    with pytest.raises(ValueError, match=name):
        MHGP(2, **{name: value})


def test_unfitted_model_errors():
    with pytest.raises(RuntimeError, match="fit"):
        MHGP(2).elbo()


def test_priors_change_the_fit():
    """PyroSample priors on a lengthscale (LogNormal) and on β (Gamma) make the fit MAP for them."""
    rng = np.random.default_rng(0)
    S = rng.uniform(0, 6, (30, 1))
    A = np.sin(S) + 0.3 * rng.normal(size=S.shape)
    free = MHGP(2, seed=0, max_iter=15, m_steps=10).fit(S, A)
    m = MHGP(2, seed=0, max_iter=15, m_steps=10)
    prior_loc = torch.full((1, 1), np.log(0.3), dtype=DT)
    m.kernel_f[0].base_kernel.raw_lengthscale = PyroSample(  # LogNormal(log 0.3, 0.05) on the lengthscale
        dist.Normal(prior_loc, 0.05).to_event(2)
    )
    m.beta = PyroSample(dist.Gamma(torch.tensor(1000.0, dtype=DT), torch.tensor(1000.0, dtype=DT)))  # β ≈ 1
    m.fit(S, A)
    key = "kernel_f.0.base_kernel.lengthscale"
    ls_free, ls_map = float(free.posterior().hyper[key].squeeze()), float(m.posterior().hyper[key].squeeze())
    assert abs(np.log(ls_map / ls_free)) > np.log(2) and abs(np.log(ls_map / 0.3)) < abs(np.log(ls_free / 0.3))
    assert float(free.posterior().hyper["beta"]) > 20 and abs(float(m.posterior().hyper["beta"]) - 1) < 0.1
    assert np.isfinite(m.elbo())
    # the MAP parameter must not share storage with the prior (init_to_mean returns the prior's loc)
    assert float(prior_loc) == np.log(0.3)


def test_per_component_kernels():
    S, A = two_branches(25)
    kernels = [gpytorch.kernels.MaternKernel(nu=2.5), gpytorch.kernels.RBFKernel()]
    m = MHGP(2, kernel=kernels, seed=0, max_iter=5).fit(S, A)
    assert isinstance(m.kernel_f[0], gpytorch.kernels.MaternKernel)
    p = m.predict(S[:4])
    assert np.all(np.isfinite(p.mean)) and np.all(p.var > 0)
    assert np.allclose(m.as_policy().act(S[0]), p.action[0], atol=1e-9)


def test_fit_is_seeded():
    S, A = two_branches(20)
    a = MHGP(3, seed=4, max_iter=3).fit(S, A).elbo()
    b = MHGP(3, seed=4, max_iter=3).fit(S, A).elbo()
    assert a == b


def test_max_points_thins():
    S, A = two_branches(50)
    m = MHGP(2, max_points=40, max_iter=2).fit(S, A)
    assert m.posterior().resp.shape[0] == 40


def test_no_global_param_store_with_priors():
    """Priors make a hyper-guide (an AutoDelta); fitting, the ThesisELBO and ArviZ export must keep its
    parameters local to the module, never in Pyro's global store."""
    import pyro
    import pyro.distributions as dist
    import torch
    from pyro.nn import PyroSample

    from bdi_ppl.mhgp import ThesisELBO

    pyro.clear_param_store()
    rng = np.random.default_rng(0)
    S = rng.uniform(0, 3, (30, 1))
    m = MHGP(num_components=2, seed=0, max_iter=2)
    m.beta = PyroSample(dist.Gamma(torch.tensor(2.0, dtype=torch.float64), 0.1))
    m.fit(S, np.sin(S))
    ThesisELBO().differentiable_loss(m.model, m.guide)
    m.to_inference_data(num_samples=5)
    assert list(pyro.get_param_store().keys()) == []


def test_restarts_keep_the_best_bound():
    """Restart 0 is the single fit; the kept fit is the restart with the highest bound, restored whole."""
    S, A = two_branches(25)
    one = MHGP(3, seed=1, max_iter=4, warm_start=False).fit(S, A)
    many = MHGP(3, seed=1, max_iter=4, restarts=3, warm_start=False).fit(S, A)
    assert len(many.restart_bounds) == 3 and many.start_names == ["cold0", "cold1", "cold2"]
    assert many.restart_bounds[0] == pytest.approx(one.elbo(), rel=1e-10)
    assert len(set(np.round(many.restart_bounds, 6))) > 1  # the restarts really differ
    assert many.elbo() == pytest.approx(max(many.restart_bounds), rel=1e-10) and many.elbo() >= one.elbo()
    assert np.all(np.isfinite(many.predict(S[:3]).mean))
    with pytest.raises(ValueError, match="restarts"):
        MHGP(2, restarts=0)


def test_best_start_keeps_the_higher_bound_of_cold_and_warm():
    """``warm_start="best"`` fits from the thesis's initialisation and from the uni-modal warm start and
    keeps the higher bound; on branches that overlap in state space the warm start inherits the
    uni-modal fit's large noise and keeps one component, so there the cold start must win."""
    S, A = two_branches(40)
    cold = MHGP(3, seed=0, max_iter=8, warm_start=False).fit(S, A)
    warm = MHGP(3, seed=0, max_iter=8, warm_start=True).fit(S, A)
    best = MHGP(3, seed=0, max_iter=8, warm_start="best").fit(S, A)
    assert best.start_names == ["cold0", "warm0"] and warm.start_names == ["warm0"]
    assert best.restart_bounds == pytest.approx([cold.elbo(), warm.elbo()], rel=1e-9)
    assert best.elbo() == pytest.approx(max(cold.elbo(), warm.elbo()), rel=1e-10)
    assert cold.elbo() > warm.elbo() + 50  # measured: ≈ +210 nats at n = 60
    assert np.sort(warm.posterior().resp.sum(0))[-2] < 5  # the warm start keeps (almost) one component
    assert np.sort(best.posterior().resp.sum(0))[-2] > 30  # the kept fit has both branches
    with pytest.raises(ValueError, match="warm_start"):
        MHGP(2, warm_start="sometimes")


def test_warm_start_keeps_the_best_bound_of_its_lengthscale_starts():
    """``warm_lengthscales``: the warm start's uni-modal fit runs from each factor, keeps the highest bound
    (recorded in ``warm_bounds``), and the mixture starts from it; ``(1,)`` is C.2.1's start alone."""
    rng = np.random.default_rng(0)
    S = np.linspace(0.0, 10.0, 150)[:, None]
    sd = np.where(S[:, 0] > 5.0, 0.3, 0.02)  # a noise level that jumps: quiet left, loud right
    A = np.sin(S) + sd[:, None] * rng.normal(size=S.shape)
    m = MHGP(2, seed=0, warm_start=True, warm_lengthscales=(1.0, 0.1), max_iter=3).fit(S, A)
    assert set(m.warm_bounds) == {1.0, 0.1}
    assert m._uni_cache["bound"] == max(m.warm_bounds.values())
    c21 = MHGP(2, seed=0, warm_start=True, max_iter=3).fit(S, A)
    assert set(c21.warm_bounds) == {1.0} and c21.warm_bounds[1.0] == pytest.approx(m.warm_bounds[1.0])
    with pytest.raises(ValueError, match="warm_lengthscales"):
        MHGP(2, warm_lengthscales=())
    with pytest.raises(ValueError, match="warm_lengthscales"):
        MHGP(2, warm_lengthscales=(1.0, -0.1))


def test_a_single_gp_warm_starts_from_the_best_of_its_lengthscale_starts():
    """``num_components=1`` with ``warm_start=True``: its own fits from each ``warm_lengthscales`` factor, the
    best bound kept, then EM from it: the bound is at least the best start's; without the warm start it is the
    one cold start of C.2.1's lengthscale (what the registry's uni-modal rows did before ``warm_unimodal``)."""
    rng = np.random.default_rng(0)
    S = np.linspace(0.0, 10.0, 150)[:, None]
    sd = np.where(S[:, 0] > 5.0, 0.3, 0.02)
    A = np.sin(S) + sd[:, None] * rng.normal(size=S.shape)
    warm = MHGP(1, seed=0, warm_start=True, warm_lengthscales=(1.0, 0.1), max_iter=5).fit(S, A)
    cold = MHGP(1, seed=0, warm_start=False, max_iter=5).fit(S, A)
    assert warm.start_names == ["warm0"] and cold.start_names == ["cold0"] and set(warm.warm_bounds) == {1.0, 0.1}
    assert warm.elbo() >= max(warm.warm_bounds.values()) - 1e-6 * abs(warm.elbo())
    assert warm.warm_bounds[1.0] == pytest.approx(cold.elbo(), rel=1e-9)  # the ×1 start is the cold fit


def test_the_registry_warm_starts_its_uni_modal_rows_and_keeps_old_folders_readable():
    """The uni-modal rows record ``warm_unimodal=True`` (the mixtures do not: they are unchanged); a row
    without it, as recorded before, resolves to a single GP with no warm start."""
    from bdi_ppl.methods import ADDED_LATER, get_method, split_gp_params

    for name in ("UGP-BC", "UGP-BDI", "UHGP-BDI"):
        params = get_method("disturbance", name).resolve()
        assert params["warm_unimodal"] is True and split_gp_params(params)[0]["warm_start"] is True
        old = {k: v for k, v in params.items() if k != "warm_unimodal"}
        kw = split_gp_params(old)[0]
        assert kw["warm_start"] is False and "warm_unimodal" not in kw
    for name in ("MGP-BC", "MGP-BDI", "MHGP-BDI"):
        params = get_method("disturbance", name).resolve()
        assert "warm_unimodal" not in params and split_gp_params(params)[0]["warm_start"] is True
    assert ADDED_LATER["warm_unimodal"] is False


def test_the_registry_gates_the_mixtures_episodes_and_keeps_old_folders_readable():
    """The mixture rows record ``episode_gate=True`` and pass it to MHGP with one assignment per demonstration;
    the uni-modal rows and the thesis configuration (one assignment per transition) do not gate; a pair recorded
    before has no ``episode_gate`` and ran with ``False`` (``ADDED_LATER``)."""
    from bdi_ppl.methods import ADDED_LATER, get_method, split_gp_params

    for name in ("MGP-BC", "MGP-BDI", "MHGP-BDI"):
        params = get_method("disturbance", name).resolve()
        kw, thesis, assignments = split_gp_params(params)
        assert params["episode_gate"] is True and kw["episode_gate"] is True and assignments == "demonstration"
        kw, thesis, assignments = split_gp_params({**params, "thesis_config": True})
        assert thesis and assignments == "transition" and "episode_gate" not in kw
        kw, thesis, assignments = split_gp_params({**params, "assignments": "transition"})
        assert not thesis and assignments == "transition" and "episode_gate" not in kw
        assert params["continue_resp"] == kw["continue_resp"] == "predictive"
    for name in ("UGP-BC", "UGP-BDI", "UHGP-BDI"):  # so the uni-modal rows of older folders still resume
        params = get_method("disturbance", name).resolve()
        assert "episode_gate" not in params and "continue_resp" not in params
    assert ADDED_LATER["episode_gate"] is False and ADDED_LATER["continue_resp"] == "uniform"


def test_warm_start_on_a_subset_keeps_the_noise_it_finds():
    """``warm_max_points``: the uni-modal start fitted on evenly spaced rows gives every row a λ whose
    μ_g (4.24) matches the start fitted on all rows (the density-ratio scaling of λ − ½)."""
    rng = np.random.default_rng(1)
    s = np.sort(rng.uniform(0, 1, 1200))[:, None]
    A = np.sin(6 * s) + np.where(s < 0.5, 0.02, 0.2) * rng.normal(size=s.shape)  # true variance 4e-4 / 4e-2
    mu = {}
    for wmp in (None, 300):
        m = MHGP(2, warm_start=True, warm_max_points=wmp, seed=0, warm_lengthscales=(1.0, 0.1)).setup(s, A)
        m.warm_init(0)
        assert m.Lambda.shape == (1200, 1)
        with torch.no_grad(), m._hyper_values():
            mu[wmp] = m._qg().mean[:, 0].numpy()
        quiet, loud = np.exp(mu[wmp][s[:, 0] < 0.5]).mean(), np.exp(mu[wmp][s[:, 0] > 0.5]).mean()
        assert quiet < 1.5e-3 and 2e-2 < loud < 6e-2, (wmp, quiet, loud)
    assert np.corrcoef(mu[None], mu[300])[0, 1] > 0.98
    with pytest.raises(ValueError, match="warm_max_points"):
        MHGP(2, warm_max_points=1)


# ------------------------------------------------------------------ one assignment per demonstration
def _branch_groups(n: int = 60, per_branch: int = 3) -> np.ndarray:
    """two_branches as 2·per_branch 'demonstrations' (contiguous runs of points), labels shuffled."""
    labels = np.repeat(np.arange(2 * per_branch), n // per_branch)
    return np.array([7, 3, 11, 0, 5, 9])[labels]


def test_groups_share_one_assignment():
    S, A = two_branches()
    groups = _branch_groups()
    m = MHGP(3, seed=0).fit(S, A, groups=groups)
    r = m.posterior().resp
    for g in np.unique(groups):
        rows = r[groups == g]
        assert np.allclose(rows, rows[0])
    lab, branch = r.argmax(1), np.r_[np.zeros(60), np.ones(60)]
    assert all(len(set(branch[lab == k])) == 1 for k in set(lab))  # no component mixes the branches
    # the sticks count demonstrations, not points: 6 groups in all
    assert m.beta_a.sum() - len(m.beta_a) <= 6 + 1e-9


def test_group_start_puts_a_route_in_one_component():
    """The k-means start on path signatures: demonstrations of one route start in the same component."""
    from bdi_ppl.mhgp.initialise import init_resp

    S = np.concatenate([np.c_[np.linspace(0, 1, 20), sign * np.linspace(0, 1, 20) ** 2]
                        for sign in (1, 1, 1, -1, -1, -1)])
    groups = np.repeat(np.arange(6), 20)
    lab = init_resp(S, np.zeros((120, 1)), 3, "kmeans", 0, groups).argmax(1)
    assert len(set(lab[:60])) == 1 and len(set(lab[60:])) == 1 and lab[0] != lab[-1]
    rand = init_resp(S, np.zeros((120, 1)), 3, "random", 0, groups)
    assert np.allclose(rand[:20], rand[0]) and not np.allclose(rand[0], rand[20])


def test_groups_survive_thinning():
    S, A = two_branches()
    m = MHGP(2, seed=0, max_points=50, max_iter=2).fit(S, A, groups=_branch_groups())
    assert m._groups.shape == (50,) and int(m._groups.max()) == 5


@pytest.mark.parametrize("groups,msg", [(np.zeros(5, int), "shape"), (np.linspace(0, 1, 120), "integer")],
                         ids=["shape", "non-integer"])
def test_bad_groups(groups, msg):
    S, A = two_branches()
    with pytest.raises(ValueError, match=msg):
        MHGP(2).fit(S, A, groups=groups)


def test_grouped_inference_data_draws_one_z_per_group():
    S, A = two_branches(n=30)
    groups = np.repeat(np.arange(4), 15)
    idata = MHGP(2, seed=0, max_iter=3).fit(S, A, groups=groups).to_inference_data(num_samples=20, chains=2)
    z = idata.posterior["z"].values  # [chain, draw, obs]
    for g in range(4):
        assert (z[..., groups == g] == z[..., groups == g][..., :1]).all()


def _interleaved_two_routes():
    """The two-route demonstrations in the order an iteration adds them: one per route, then the next pair."""
    from bdi_ppl.envs.two_routes import two_routes_demos

    S, A, E = two_routes_demos(3, seed=0, episodes=True)
    order = np.concatenate([np.flatnonzero(E == e) for e in [0, 3, 1, 4, 2, 5]])
    return S[order], A[order], E[order], int(np.isin(E, [0, 3]).sum())


def test_continued_fit_starts_from_the_earlier_fit_on_the_first_rows():
    """``fit(init_from=prev)``: kernels, μ0, Λ and q(Z) of the first rows are ``prev``'s, the new rows start at
    λ = ½ with q(Z) from prev's predictive (or uniform); EM then runs from there and the policy takes both routes."""
    from bdi_ppl.envs.two_routes import two_routes_outcome

    S, A, E, n0 = _interleaved_two_routes()
    kw = dict(num_components=3, warm_start=True, warm_lengthscales=(1.0, 0.1), max_iter=6, seed=0)
    prev = MHGP(**kw).fit(S[:n0], A[:n0], groups=E[:n0])
    m = MHGP(**kw).setup(S, A, groups=E)
    m.continue_from(prev)
    for mine, theirs in zip(m.kernel_f, prev.kernel_f, strict=True):
        assert torch.equal(mine.base_kernel.raw_lengthscale, theirs.base_kernel.raw_lengthscale)
    assert torch.equal(m.Lambda.detach()[:n0], prev.Lambda.detach()) and bool((m.Lambda.detach()[n0:] == 0.5).all())
    assert torch.equal(m.r[:n0], prev.r)
    # continue_resp="predictive" (the default): each new demonstration starts in the component of the earlier one of
    # its route (demonstrations 0-2 take one route, 3-5 the other), where prev's predictive explains it
    old_comp = {e: int(prev.r[E[:n0] == e].mean(0).argmax()) for e in (0, 3)}
    assert old_comp[0] != old_comp[3]
    for e in (1, 2, 4, 5):
        r_e = m.r[torch.as_tensor(E == e)]
        assert torch.allclose(r_e, r_e[:1].expand_as(r_e))  # one row per demonstration
        assert int(r_e[0].argmax()) == old_comp[0 if e < 3 else 3] and float(r_e[0].max()) > 0.99, (e, r_e[0])
    uniform = MHGP(**kw, continue_resp="uniform").setup(S, A, groups=E)
    uniform.continue_from(prev)
    assert torch.allclose(uniform.r[n0:], torch.full_like(uniform.r[n0:], 1 / 3))  # the start before 2026-12-22
    with pytest.raises(ValueError, match="continue_resp"):
        MHGP(continue_resp="random")
    assert torch.equal(m.mu0.detach(), prev.mu0.detach())
    cont = MHGP(**kw).fit(S, A, groups=E, init_from=prev)
    assert cont.start_names == ["continued"] and np.isfinite(cont.elbo())
    policy = cont.as_policy()
    assert {two_routes_outcome(policy.act, start=(0.0, y)) for y in (-0.3, 0.0, 0.3)} == {"goal"}


def test_continued_fit_refuses_a_model_that_is_not_its_prefix():
    S, A, E, n0 = _interleaved_two_routes()
    prev = MHGP(num_components=2, max_iter=2, seed=0).fit(S[:n0], A[:n0], groups=E[:n0])
    with pytest.raises(ValueError, match="first rows of S and A"):
        MHGP(num_components=2, max_iter=2).fit(S[1:], A[1:], groups=E[1:], init_from=prev)
    with pytest.raises(ValueError, match="same num_components"):
        MHGP(num_components=3, max_iter=2).fit(S, A, groups=E, init_from=prev)
    with pytest.raises(ValueError, match="groups"):
        MHGP(num_components=2, max_iter=2).fit(S, A, init_from=prev)
    with pytest.raises(ValueError, match="fitted MHGP"):
        MHGP(num_components=2, max_iter=2).fit(S, A, groups=E, init_from=MHGP(num_components=2))
    # the predicate GPMethod asks before fitting: the same answers, without raising
    assert prev.prefix_mismatch(S, A, E) is None
    assert "first rows of S and A" in prev.prefix_mismatch(S[1:], A[1:], E[1:])
    assert "first rows of S and A" in prev.prefix_mismatch(S[:, :1], A, E)  # another state dimension
    assert "groups" in prev.prefix_mismatch(S, A)
    shifted = E.copy()
    shifted[0] = E.max() + 1  # the first row in a group of its own
    assert "groups" in prev.prefix_mismatch(S, A, shifted)


def test_the_registry_fits_its_gp_rows_by_svi_and_keeps_the_collapsed_engine_one_switch_away():
    """Every chapter-4 GP row records ``engine="svi"``: its model gets an SVI engine with the row's inducing budget,
    capped at the points a fit sees; ``engine="collapsed"`` gives no engine object (variational EM), which is what a
    pair recorded before the key existed ran (``ADDED_LATER``); an unknown engine is refused by name."""
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs.two_routes import two_routes_demos
    from bdi_ppl.methods import ADDED_LATER, GPMethod, get_method, gp_engine, split_gp_params
    from bdi_ppl.mhgp.svi import SVIEngine

    for name in ("UGP-BC", "UGP-BDI", "UHGP-BDI", "MGP-BC", "MGP-BDI", "MHGP-BDI"):
        params = get_method("disturbance", name).resolve()
        assert params["engine"] == "svi" and params["num_inducing"] == 256
        engine = split_gp_params(params)[0]["engine"]
        assert isinstance(engine, SVIEngine) and engine.num_inducing == 256
        assert split_gp_params({**params, "engine": "collapsed"})[0]["engine"] is None
        assert split_gp_params({k: v for k, v in params.items() if k != "engine"})[0]["engine"] is None
    assert ADDED_LATER["engine"] == "collapsed"
    assert gp_engine("svi", 256, num_points=40).num_inducing == 40
    with pytest.raises(ValueError, match="engine"):
        get_method("disturbance", "MHGP-BDI").build({"engine": "exact"})
    with pytest.raises(ValueError, match="num_inducing"):
        get_method("disturbance", "MHGP-BDI").build({"num_inducing": 0})
    S, A, E = two_routes_demos(2, seed=0, episodes=True)
    demos = Demonstrations.from_arrays(S, A, next_states=S + A, episode=E, success=[True] * (int(E.max()) + 1))
    method = GPMethod(get_method("disturbance", "MGP-BC").resolve({"num_components": 2}))
    method.fit(demos, np.random.default_rng(0))  # fewer points than the budget: they are all inducing inputs
    assert method.model.engine.num_inducing == len(S) < 256
    assert method.model.state_.sparse is not None
