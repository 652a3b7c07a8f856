"""The method registry: names exactly as the thesis, hyperparameters as its tables, overrides checked."""

from __future__ import annotations

import pytest

from bdi_ppl.methods import get_method, list_methods


def test_names_are_the_thesis_names():
    assert list_methods("disturbance") == ["BC", "DART", "CVAE-BC", "UGP-BC", "UGP-BDI", "UHGP-BDI", "MGP-BC",
                                           "MGP-BDI", "MHGP-BDI"]
    assert set(list_methods("onpolicy")) == {"BC", "DAgger", "EnsembleDAgger", "ThriftyDAgger", "HG-DAgger",
                                             "DP-OnIL_mu", "DP-OnIL_UCB"}


@pytest.mark.parametrize(
    "name, m, hetero, inject",
    [("UGP-BC", 1, False, False), ("UGP-BDI", 1, False, True), ("UHGP-BDI", 1, True, True),
     ("MGP-BC", 5, False, False), ("MGP-BDI", 5, False, True), ("MHGP-BDI", 5, True, True)],
)
def test_gp_ablations_are_configurations_of_one_model(name, m, hetero, inject):
    d = get_method("disturbance", name).defaults
    assert (d["num_components"], d["heteroscedastic"], d["inject"], d["beta"]) == (m, hetero, inject, 100.0)


def test_neural_hyperparameters_follow_the_tables():
    c4 = get_method("disturbance", "BC").defaults  # Table C.4
    assert (c4["lr"], c4["weight_decay"], c4["batch_size"], c4["activation"], c4["hidden"]) == (
        1e-2, 1e-5, 128, "tanh", (64, 64))
    cv = get_method("disturbance", "CVAE-BC").defaults  # Table C.5
    assert (cv["lr"], cv["batch_size"], cv["latent_dim"]) == (1e-3, 64, 5)
    dp = get_method("onpolicy", "DP-OnIL_UCB").defaults  # Table A.1
    assert (dp["lr"], dp["weight_decay"], dp["num_heads"], dp["precision_weight_decay"], dp["activation"]) == (
        1e-3, 1e-5, 5, 2.5e-3, "hardswish")
    assert dp["chi_quantile"] == 0.8 and dp["chi"] is None


def test_unknown_names_and_keys_are_named():
    with pytest.raises(ValueError, match="unknown onpolicy method 'DAGGER'"):
        get_method("onpolicy", "DAGGER")
    with pytest.raises(ValueError, match="loop must be one of"):
        list_methods("offline")
    with pytest.raises(ValueError, match="has no hyperparameter 'M'"):
        get_method("disturbance", "MHGP-BDI").resolve({"M": 3})
    assert get_method("disturbance", "MHGP-BDI").resolve({"num_components": 3})["num_components"] == 3
