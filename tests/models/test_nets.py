"""BatchedMLP: one batched computation equal to a per-head loop; numpy / raw paths agree."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bdi_ppl.models.nets import BatchedMLP, Scaler, local_params, numpy_mlp, snapshot, std_floor, train_elbo


@pytest.mark.parametrize("activation", ["hardswish", "tanh", "relu"])
def test_batched_heads_equal_a_per_head_loop(activation):
    g = torch.Generator().manual_seed(0)
    with local_params():
        net = BatchedMLP(4, 3, 2, (16, 8), activation, g)
        x = torch.randn(10, 3, generator=g)
        out = net(x)
    phi = {"hardswish": torch.nn.functional.hardswish, "tanh": torch.tanh, "relu": torch.relu}[activation]
    for h in range(4):
        z = x
        for i, layer in enumerate(net.layers):
            z = z @ layer.weight[h] + layer.bias[h, 0]
            if i < 2:
                z = phi(z)
        torch.testing.assert_close(out[h], z, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(net.raw_forward(x), out)
    np.testing.assert_allclose(numpy_mlp(snapshot(net, None), activation, x.double().numpy()),
                               out.detach().double().numpy(), rtol=1e-5, atol=1e-6)


def test_per_head_inputs_and_shapes():
    with local_params():
        net = BatchedMLP(3, 2, 1, (8,), "tanh", torch.Generator().manual_seed(1))
        assert net(torch.zeros(3, 5, 2)).shape == (3, 5, 1)


def test_same_generator_seed_same_weights():
    mk = lambda: BatchedMLP(2, 2, 1, (8,), "relu", torch.Generator().manual_seed(7))  # noqa: E731
    with local_params():
        a, b = mk(), mk()
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(p, q)


def test_bad_arguments():
    with pytest.raises(ValueError, match="activation"):
        BatchedMLP(1, 2, 1, activation="sigmoidish")
    with pytest.raises(ValueError, match="heads"):
        BatchedMLP(0, 2, 1)
    with pytest.raises(TypeError, match="activation"):
        BatchedMLP(1, 2, 1, activation=torch.nn.ReLU)


def test_scaler_round_trip_and_constant_columns():
    x = np.array([[1.0, 5.0], [3.0, 5.0]])
    sc = Scaler.fit(x)
    np.testing.assert_allclose(sc.transform(x), [[-1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(sc.inverse(sc.transform(x)), x)


def test_scaler_floor_bounds_the_scale_of_varying_columns_only():
    x = np.array([[1.0, 5.0, 0.0], [3.0, 5.0, 1e-4]])  # spreads 1, 0 (constant), 5e-5
    sc = Scaler.fit(x, min_std=0.01)
    np.testing.assert_allclose(sc.std, [1.0, 1.0, 0.01])  # the constant column keeps scale 1, the tiny one 0.01
    np.testing.assert_allclose(Scaler.fit(x).std, [1.0, 1.0, 5e-5])  # no floor: plain standardisation
    np.testing.assert_allclose(Scaler.fit(x, min_std=[0.0, 0.0, 2.0]).std, [1.0, 1.0, 2.0])  # one per column
    # a drift of 2e-3 in the tiny column: 40 spreads out plainly, 0.2 with the floor
    assert abs(Scaler.fit(x).transform(x[:1] + [0, 0, 2e-3])[0, 2]) > 30
    assert abs(sc.transform(x[:1] + [0, 0, 2e-3])[0, 2]) < 0.3
    for bad in (-1.0, float("nan"), [0.1, 0.1]):
        with pytest.raises(ValueError, match="min_std"):
            Scaler.fit(x, min_std=bad)


def test_std_floor_names_the_argument():
    assert std_floor(0.01) == 0.01 and std_floor(0) == 0.0
    for bad in (-0.1, float("inf"), True, "0.01", None):
        with pytest.raises(ValueError, match="input_std_floor"):
            std_floor(bad)


def test_train_elbo_early_stopping_respects_patience():
    with local_params():
        net = BatchedMLP(1, 1, 1, (4,), "tanh", torch.Generator().manual_seed(0))
    x = torch.zeros(4, 1)
    rep = train_elbo(net, lambda *a: None, lambda: iter([()]), n_total=1, lr=1e-3, weight_decay=0.0,
                     max_epochs=100, patience=3, fast_loss=lambda: (net.raw_forward(x) * 0).sum())
    assert rep.epochs == 4  # first epoch sets the best; three non-improving epochs stop it


class _Pull(torch.nn.Module):
    """Two groups of one weight each, trained towards 1 from 0; held out, group g is best at ``target[g]``."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(2, 1))


def test_train_elbo_held_out_stopping_restores_each_groups_best_weights():
    """With ``validation`` the fit stops ``patience`` epochs after the last epoch at which some group's held-out loss
    improved, and each group ends with the weights of its own lowest held-out epoch, not its last ones (the training
    loss pulls both weights on towards 1, past their held-out optima 0.3 and 0.6)."""
    m = _Pull()
    target = torch.tensor([[0.3], [0.6]])
    rep = train_elbo(m, lambda *a: None, lambda: iter([()]), n_total=1, lr=0.02, weight_decay=0.0, max_epochs=500,
                     patience=10, fast_loss=lambda: ((m.w - 1.0) ** 2).sum(),
                     validation=lambda: ((m.w - target) ** 2).sum(1))
    assert rep.epochs < 500
    hist = np.array(rep.validation_losses)  # [epochs, 2]
    assert hist.shape == (rep.epochs, 2)
    best = hist.argmin(axis=0)
    assert rep.best_epochs == best.tolist() and best[0] < best[1]  # the nearer optimum is reached first
    # stopped once neither group had improved by rel_tol (1e-3 absolute here) for 10 epochs: at most 10 past the best
    assert best[1] < rep.epochs <= best[1] + 1 + 10
    tail = hist[-10:].min(axis=0)
    assert (tail > hist[:-10].min(axis=0) - 1e-3).all()
    w = m.w.detach().numpy()[:, 0]
    assert np.allclose(w, [0.3, 0.6], atol=0.03)  # each group at its own held-out optimum ...
    assert np.allclose(((w - [0.3, 0.6]) ** 2), hist.min(axis=0), rtol=1e-4, atol=1e-9)  # ... the best epoch's weights
    assert rep.losses[-1] < ((w - 1.0) ** 2).sum()  # the last epoch's weights were further on, and were replaced


def test_train_elbo_validation_must_be_one_loss_per_leading_group():
    m = _Pull()
    with pytest.raises(ValueError, match="validation"):
        train_elbo(m, lambda *a: None, lambda: iter([()]), n_total=1, lr=0.01, weight_decay=0.0, max_epochs=5,
                   fast_loss=lambda: (m.w ** 2).sum(), validation=lambda: (m.w ** 2).sum())  # a scalar, not [2]
    with pytest.raises(ValueError, match="validation"):
        train_elbo(m, lambda *a: None, lambda: iter([()]), n_total=1, lr=0.01, weight_decay=0.0, max_epochs=5,
                   fast_loss=lambda: (m.w ** 2).sum(), validation=lambda: torch.zeros(3))  # 3 losses, 2 groups
