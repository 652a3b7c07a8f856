"""EnsemblePolicy: contract, batched heads, σ²_θ grows away from the data, ELBO consistency."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pyro.infer import Trace_ELBO

from bdi_ppl.models.ensemble import EnsemblePolicy
from bdi_ppl.models.nets import empty_guide, local_params
from tests.models.contracts import PolicyContract, SaveLoadContract, toy_data


class TestEnsembleContract(PolicyContract, SaveLoadContract):
    def make(self, seed):
        return EnsemblePolicy(max_epochs=60, seed=seed)


def test_uncertainty_grows_away_from_the_data():
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (200, 1))
    pi = EnsemblePolicy(max_epochs=80, seed=0).fit(s, np.sin(3 * s))
    inside = pi.uncertainty(np.linspace(-0.8, 0.8, 9)[:, None]).mean()
    far = pi.uncertainty(np.array([[3.0], [4.0], [-3.0], [-4.0]]))
    assert np.all(far > 10 * inside)
    assert pi.uncertainty(np.array([[6.0]]))[0] > pi.uncertainty(np.array([[2.0]]))[0]


def test_predict_is_head_mean_and_variance_and_uncertainty_averages_dims():
    s, a = toy_data()
    pi = EnsemblePolicy(max_epochs=10, seed=0).fit(s, a)
    heads = pi.heads_predict(s[:4])
    assert heads.shape == (5, 4, 2)
    mean, var = pi.predict(s[:4])
    np.testing.assert_allclose(mean, heads.mean(0))
    np.testing.assert_allclose(var, heads.var(0))
    np.testing.assert_allclose(pi.uncertainty(s[:4]), var.mean(1))
    assert np.all(var > 0)  # bootstrap + separate inits ⇒ heads disagree


@pytest.mark.parametrize("weighted", [False, True])
def test_fast_loss_equals_pyro_elbo(weighted):
    s, a = toy_data(30)
    pi = EnsemblePolicy(max_epochs=2, seed=0).fit(s, a)
    x = torch.randn(5, 8, 2)
    y = torch.randn(5, 8, 2)
    w = (torch.rand(5, 8) + 0.5,) if weighted else ()  # each action's relative precision (action_noise="speed")
    with local_params():
        pyro_loss = Trace_ELBO().differentiable_loss(pi, empty_guide, x, y, 30, *w) / 30
        fast = pi._nll(x, y, 30, *w)
    torch.testing.assert_close(fast, pyro_loss, rtol=1e-5, atol=1e-5)


def test_defaults_follow_table_a1():
    pi = EnsemblePolicy()
    assert (pi.heads, pi.hidden, pi.activation, pi.lr, pi.weight_decay, pi.batch_size) == (
        5, (64, 64), "hardswish", 1e-3, 1e-5, 100)


def _with_constant_column():
    s, a = toy_data(60)
    return s, np.column_stack([a, np.full(len(a), 0.25)])  # a third action dimension the expert never varies


def test_a_constant_action_dimension_is_predicted_exactly():
    s, a = _with_constant_column()
    far = np.vstack([s[:5], s[:5] + 50.0])  # also far from the data, where the heads extrapolate
    pi = EnsemblePolicy(max_epochs=10, seed=0).fit(s, a)
    heads = pi.heads_predict(far)
    assert np.all(heads[..., 2] == 0.25)
    mean, var = pi.predict(far)
    assert np.all(mean[:, 2] == 0.25) and np.all(var[:, 2] == 0.0)
    assert np.all(var[:, :2] > 0)
    np.testing.assert_allclose(pi.uncertainty(far), var[:, :2].sum(1) / 3)
    for x, m, u in zip(far, mean, pi.uncertainty(far), strict=True):  # the one-state numpy path agrees
        assert pi.act(x)[2] == 0.25
        np.testing.assert_allclose(pi.act(x), m)
        np.testing.assert_allclose(pi.uncertainty_one(x), u)


def test_constant_actions_fit_keeps_the_fitted_value_and_bad_values_are_rejected():
    s, a = _with_constant_column()
    fitted = EnsemblePolicy(max_epochs=10, seed=0, constant_actions="fit").fit(s, a)
    exact = EnsemblePolicy(max_epochs=10, seed=0).fit(s, a)
    out = fitted.heads_predict(s[:5])
    assert not np.all(out[..., 2] == 0.25)  # a gradient fit only approaches the constant
    np.testing.assert_allclose(out[..., :2], exact.heads_predict(s[:5])[..., :2])  # the other dims are the same fit
    with pytest.raises(ValueError, match="constant_actions"):
        EnsemblePolicy(constant_actions="pin")


def test_input_std_floor_keeps_a_near_constant_state_column_from_dominating():
    """A state column that barely varies in training (the UR5e's wrist joint) drifts a little at test time: with the
    floor the policy's output moves far less than with plain standardisation; the other columns are fitted alike."""
    s, a = toy_data(120)
    rng = np.random.default_rng(3)
    s3 = np.column_stack([s, -1.5708 + 1e-4 * rng.standard_normal(len(s))])  # spread 1e-4, uninformative
    plain = EnsemblePolicy(max_epochs=30, seed=0).fit(s3, a)
    floored = EnsemblePolicy(max_epochs=30, seed=0, input_std_floor=0.01).fit(s3, a)
    np.testing.assert_allclose(floored.x_scaler.std[:-1], plain.x_scaler.std[:-1])
    assert plain.x_scaler.std[-1] < 2e-4 and floored.x_scaler.std[-1] == 0.01
    drift = s3[:20].copy()
    drift[:, -1] += 3e-3  # 3 mrad: 30 training spreads
    moved = lambda pi: np.abs(pi.predict(drift)[0] - pi.predict(s3[:20])[0]).max()  # noqa: E731
    assert moved(floored) < 0.2 * moved(plain)
    with pytest.raises(ValueError, match="input_std_floor"):
        EnsemblePolicy(input_std_floor=-0.01)


def test_a_two_valued_action_dimension_acts_as_the_nearer_value():
    """A gripper commanded open (-1) or closed (+1): the regressed head mean is thresholded at 0 in act() and in
    predict()'s mean; the variance and heads_predict keep the regressed values."""
    s, a = toy_data(80)
    g = np.where(s[:, 0] > 0, 1.0, -1.0)
    a = np.column_stack([a, g])
    pi = EnsemblePolicy(max_epochs=20, seed=0).fit(s, a)
    heads = pi.heads_predict(s)
    assert not np.all(np.isin(heads[..., 2], (-1.0, 1.0)))  # regressed
    mean, var = pi.predict(s)
    np.testing.assert_array_equal(mean[:, 2], np.where(heads[..., 2].mean(0) > 0, 1.0, -1.0))
    np.testing.assert_allclose(mean[:, :2], heads[..., :2].mean(0))
    np.testing.assert_allclose(var, heads.var(0))
    for x, m in zip(s[:10], mean[:10], strict=True):
        np.testing.assert_allclose(pi.act(x), m)
    fitted = EnsemblePolicy(max_epochs=20, seed=0, binary_actions="fit").fit(s, a)
    np.testing.assert_allclose(fitted.predict(s)[0], heads.mean(0))
    with pytest.raises(ValueError, match="binary_actions"):
        EnsemblePolicy(binary_actions="round")


def test_two_valued_finds_exactly_the_two_valued_dimensions():
    from bdi_ppl.models.ensemble import two_valued

    a = np.array([[0.0, 2.0, 5.0, 1.0], [1.0, 2.0, -5.0, 2.0], [0.5, 2.0, 5.0, 1.0]])
    dims, lo, hi = two_valued(a)
    assert dims.tolist() == [2, 3] and lo.tolist() == [-5.0, 1.0] and hi.tolist() == [5.0, 2.0]


def _grouped_data(n_groups: int = 10, rows: int = 30):
    rng = np.random.default_rng(0)
    s = rng.normal(size=(n_groups * rows, 3))
    a = np.sin(s[:, :2]) + 0.1 * rng.normal(size=(n_groups * rows, 2))
    return s, a, np.repeat(np.arange(n_groups), rows)


def test_held_out_rows_are_whole_demonstrations_per_head_and_never_all():
    s, a, groups = _grouped_data()
    pi = EnsemblePolicy(heads=4, validation=0.25, max_epochs=3, seed=1)
    held = pi._held_out(groups, torch.Generator().manual_seed(0)).numpy()  # [H, N]
    assert held.shape == (4, s.shape[0])
    for h in held:
        for e in np.unique(groups):  # a demonstration is held out whole or not at all
            assert h[groups == e].all() or not h[groups == e].any()
        assert 0.25 <= h.mean() < 0.25 + 30 / 300 + 1e-9  # drawn until the fraction is met, one demo past at most
    assert len({h.tobytes() for h in held}) > 1  # each head holds out its own demonstrations
    two = np.repeat([0, 1], 5)
    held = EnsemblePolicy(validation=0.9, seed=0)._held_out(two, torch.Generator().manual_seed(0)).numpy()
    assert (held.sum(axis=1) == 5).all()  # 0.9 of two demos: one held out, never both


def test_held_out_stopping_keeps_each_heads_best_epoch_and_is_seeded():
    """The fitted heads are the weights of their lowest held-out epoch: recomputed on the held-out rows, each head's
    squared error is the minimum of its held-out curve (it is not where its fit stopped)."""
    s, a, groups = _grouped_data()
    pi = EnsemblePolicy(heads=3, validation=0.2, max_epochs=150, patience=15, seed=2).fit(s, a, groups=groups)
    rep = pi.fit_report
    hist = np.array(rep.validation_losses)
    assert rep.best_epochs == hist.argmin(axis=0).tolist()
    assert any(b < rep.epochs - 1 for b in rep.best_epochs)  # some head's best is not its last epoch
    g = pi._generator(1)
    pi._reinit(pi.net, g)  # the fit's own draws, replayed: its held-out rows
    held = pi._held_out(groups, g).numpy()
    x, y = pi.x_scaler.transform(s), pi.y_scaler.transform(a)
    out = (pi.heads_predict(s) - pi.y_scaler.mean) / pi.y_scaler.std
    sq = ((out - y) ** 2).sum(-1)  # [H, N]
    err = np.array([sq[h][held[h]].mean() for h in range(3)])
    assert np.allclose(err, hist.min(axis=0), rtol=1e-4)
    again = EnsemblePolicy(heads=3, validation=0.2, max_epochs=150, patience=15, seed=2).fit(s, a, groups=groups)
    assert np.array_equal(again.heads_predict(s), pi.heads_predict(s))
    assert x.shape == s.shape


def test_validation_zero_ignores_groups_and_bad_values_name_the_argument():
    s, a, groups = _grouped_data(4, 10)
    plain = EnsemblePolicy(max_epochs=5, seed=0).fit(s, a)
    with_groups = EnsemblePolicy(max_epochs=5, seed=0).fit(s, a, groups=groups)
    assert np.array_equal(plain.heads_predict(s), with_groups.heads_predict(s))
    for bad in (-0.1, 1.0, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="validation"):
            EnsemblePolicy(validation=bad)
    with pytest.raises(ValueError, match="groups"):
        EnsemblePolicy(validation=0.2, max_epochs=5).fit(s, a)  # whole demonstrations need their ids
    with pytest.raises(ValueError, match="groups"):
        EnsemblePolicy(validation=0.2, max_epochs=5).fit(s, a, groups=groups[:-1])
    with pytest.raises(ValueError, match="validation=0.2 .* 1 demonstration"):
        EnsemblePolicy(validation=0.2, max_epochs=5).fit(s, a, groups=np.zeros(len(s), int))


def test_speed_noise_weights_the_slow_actions_and_ignores_constant_and_two_valued_dimensions():
    """``action_noise="speed"``: each action's relative precision falls with its speed (mean 1), floored at
    ``noise_floor`` × the median speed; a constant or a two-valued (gripper) dimension is not a speed."""
    rng = np.random.default_rng(0)
    speed = rng.uniform(0.05, 1.0, 200)
    a = np.c_[speed, np.full(200, 0.3), rng.choice([-1.0, 1.0], 200)]  # moving, constant, two-valued
    pi = EnsemblePolicy(action_noise="speed", noise_floor=0.25)
    w = pi._precision(a).numpy()
    assert w.shape == (200,) and abs(w.mean() - 1.0) < 1e-5
    assert np.all(np.diff(w[np.argsort(speed)]) <= 1e-6)  # slower, more precise
    s = speed / speed.std()
    want = 1.0 / (s**2 + (0.25 * np.median(s)) ** 2)
    np.testing.assert_allclose(w, want / want.mean(), rtol=1e-5)
    assert EnsemblePolicy()._precision(a) is None  # the constant model weights nothing
    with pytest.raises(ValueError, match="action_noise"):
        EnsemblePolicy(action_noise="fast")
    with pytest.raises(ValueError, match="noise_floor"):
        EnsemblePolicy(action_noise="speed", noise_floor=0.0)


def test_speed_noise_fits_and_keeps_its_setting_through_save(tmp_path):
    s, a = toy_data(60)
    pi = EnsemblePolicy(max_epochs=5, seed=0, action_noise="speed").fit(s, a)
    back = EnsemblePolicy.load(pi.save(tmp_path / "pi.pt"))
    assert back.action_noise == "speed" and back.noise_floor == 0.25
    np.testing.assert_allclose(back.predict(s)[0], pi.predict(s)[0])


def test_act_heads_act_with_the_first_heads_and_the_variance_uses_all():
    s, a = toy_data(60)
    pi = EnsemblePolicy(heads=6, act_heads=2, max_epochs=5, seed=0).fit(s, a)
    heads = pi.heads_predict(s)
    mean, var = pi.predict(s)
    np.testing.assert_allclose(mean, heads[:2].mean(axis=0))
    np.testing.assert_allclose(var, heads.var(axis=0))
    np.testing.assert_allclose(pi.act(s[3]), heads[:2, 3].mean(axis=0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(pi.uncertainty_one(s[3]), heads[:, 3].var(axis=0).mean(), rtol=1e-6)
    for bad in (0, 7):
        with pytest.raises(ValueError, match="act_heads"):
            EnsemblePolicy(heads=6, act_heads=bad)


def test_lbfgs_reaches_a_lower_loss_of_the_same_objective_and_is_seeded(tmp_path):
    """``optimizer="lbfgs"``: full-batch L-BFGS on each head's own rows reaches a lower loss of the same objective than
    minibatch Adam's plateau rule, within its iteration budget, is seeded and kept by ``save``; bad values name the
    argument."""
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (300, 2))
    a = np.c_[np.sin(3 * s[:, 0]) * s[:, 1], np.cos(2 * s[:, 1])]
    adam = EnsemblePolicy(seed=0).fit(s, a)
    lbfgs = EnsemblePolicy(seed=0, optimizer="lbfgs").fit(s, a)
    assert lbfgs.fit_report.epochs <= 300 * 5 // 4 and lbfgs.fit_report.loss < adam.fit_report.loss
    with local_params(), torch.no_grad():  # the report's loss: the model's objective at its weights (decay aside)
        x = torch.as_tensor(lbfgs.x_scaler.transform(s), dtype=torch.float32).expand(5, -1, -1)
        y = torch.as_tensor(lbfgs.y_scaler.transform(a), dtype=torch.float32).expand(5, -1, -1)
        full = float(lbfgs._nll(x, y, 300))
    assert full == pytest.approx(lbfgs.fit_report.loss, rel=0.05)  # bootstrap rows against all rows
    again = EnsemblePolicy(seed=0, optimizer="lbfgs").fit(s, a)
    np.testing.assert_array_equal(again.heads_predict(s), lbfgs.heads_predict(s))
    loaded = EnsemblePolicy.load(lbfgs.save(tmp_path / "lbfgs.pt"))
    assert loaded.optimizer == "lbfgs"
    np.testing.assert_array_equal(loaded.heads_predict(s), lbfgs.heads_predict(s))
    with pytest.raises(ValueError, match="optimizer"):
        EnsemblePolicy(optimizer="sgd")
    with pytest.raises(ValueError, match="optimizer='lbfgs'.*validation=0"):
        EnsemblePolicy(optimizer="lbfgs", validation=0.2).fit(s, a, groups=np.arange(300) // 30)


def test_a_warm_start_continues_from_the_last_fit_s_function():
    """``warm_start``: a refit begins at the fitted weights *and* scalers, so one more epoch on the same data barely
    moves the policy (measured 0.014 against the actions' mean deviation of 0.66), where a fresh one-epoch fit is far
    from it (0.51)."""
    import copy

    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (300, 4))
    a = np.sin(3 * s[:, :2])
    first = EnsemblePolicy(max_epochs=100, seed=0).fit(s, a)
    warm = copy.deepcopy(first)
    warm.warm_start, warm.max_epochs, warm.seed = True, 1, 5
    warm.fit(s[::2] + 0.5, a[::2])  # other data (another mean and scale): the scalers stay the first fit's
    np.testing.assert_array_equal(warm.x_scaler.mean, first.x_scaler.mean)
    fresh = EnsemblePolicy(max_epochs=1, seed=5).fit(s, a)
    moved = {k: np.abs(p.predict(s)[0] - first.predict(s)[0]).mean() for k, p in (("warm", warm), ("fresh", fresh))}
    assert moved["warm"] < 0.1 * moved["fresh"]
