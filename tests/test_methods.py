"""The method registry: names exactly as the thesis, hyperparameters as its tables, overrides checked."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.data import Demonstrations
from bdi_ppl.loops.gates import HoldGate
from bdi_ppl.methods import build_method, get_method, list_methods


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


@pytest.mark.parametrize("loop, name, value", [("onpolicy", n, "exact") for n in list_methods("onpolicy")]
                         + [("disturbance", "BC", "fit"), ("disturbance", "DART", "fit")])
def test_constant_and_two_valued_action_dimensions_in_chapter_3_reach_the_policy(loop, name, value):
    """Chapter 3 pins an action dimension its demonstrations hold constant (the ring sim's rotation rates) and
    thresholds a two-valued one (a gripper); chapter 4 keeps "fit", the behaviour its finished folders ran with
    (``ADDED_LATER``)."""
    from bdi_ppl.methods import ADDED_LATER, _ensemble, _mlp

    p = get_method(loop, name).defaults
    binary = "threshold" if value == "exact" else "fit"
    assert p["constant_actions"] == value and ADDED_LATER["constant_actions"] == "fit"
    assert p["binary_actions"] == binary and ADDED_LATER["binary_actions"] == "fit"
    rng = np.random.default_rng(0)
    built = _ensemble(p, rng) if "num_heads" in p else _mlp(p, rng)
    assert (built.constant_actions, built.binary_actions) == (value, binary)


@pytest.mark.parametrize("loop, name", [("onpolicy", n) for n in list_methods("onpolicy")]
                         + [("disturbance", "BC"), ("disturbance", "DART")])
def test_input_std_floor_reaches_every_chapter_3_network(loop, name):
    """Chapter 3 floors the policy's state standardisation scale at 0.01; chapter 4 keeps plain standardisation, the
    behaviour its finished folders ran with (``ADDED_LATER``). That the recipe also hands the floor to the precision
    net and Thrifty's Q-function is checked on the fitted method in ``test_every_chapter3_method_fits_and_gates``."""
    from bdi_ppl.methods import ADDED_LATER, _ensemble, _mlp

    p = get_method(loop, name).defaults
    value = 0.01 if loop == "onpolicy" else 0.0
    assert p["input_std_floor"] == value and ADDED_LATER["input_std_floor"] == 0.0
    rng = np.random.default_rng(0)
    built = _ensemble(p, rng) if "num_heads" in p else _mlp(p, rng)
    assert built.input_std_floor == value


@pytest.mark.parametrize("loop, name", [("onpolicy", n) for n in list_methods("onpolicy")]
                         + [("disturbance", "BC"), ("disturbance", "DART")])
def test_patience_reaches_the_policy_and_stops_its_fit(loop, name):
    """Every neural row's ``patience`` (epochs without improvement before the fit stops) is the policy's; a folder
    that did not record it ran with 30 (``ADDED_LATER``); a fit with patience ``k`` on a loss that has stopped
    falling ends ``k`` epochs after its best epoch, and one with a longer patience runs at least as long."""
    from bdi_ppl.methods import ADDED_LATER, _ensemble, _mlp

    p = get_method(loop, name).defaults
    assert p["patience"] == 30 and ADDED_LATER["patience"] == 30
    rng = np.random.default_rng(0)
    built = (_ensemble if "num_heads" in p else _mlp)({**p, "patience": 7}, rng)
    assert built.patience == 7
    with pytest.raises(ValueError, match="patience"):
        (_ensemble if "num_heads" in p else _mlp)({**p, "patience": 0}, rng)
    if name not in ("BC", "EnsembleDAgger"):
        return  # one single-network row and one ensemble row fit below
    s = np.random.default_rng(1).uniform(-1, 1, (64, 2))
    a = np.sin(3 * s)
    epochs = []
    for patience in (2, 40):
        pol = (_ensemble if "num_heads" in p else _mlp)({**p, "patience": patience, "max_epochs": 400}, 0)
        rep = pol.fit(s, a).fit_report
        assert rep.epochs < 400 or patience == 40  # patience 2 stops early; 40 may use the whole budget
        if rep.epochs < 400:  # stopped: its last `patience` epochs did not improve by rel_tol (1e-3)
            before, idle = min(rep.losses[:-patience]), min(rep.losses[-patience:])
            assert idle > before - 1e-3 * max(abs(before), 1.0)
        epochs.append(rep.epochs)
    assert epochs[1] > epochs[0]


def test_precision_and_q_function_get_the_floor():
    from bdi_ppl.models.precision import PrecisionEstimator
    from bdi_ppl.models.qfunction import QFunction

    assert PrecisionEstimator(input_std_floor=0.01).input_std_floor == 0.01
    assert QFunction(input_std_floor=0.01).input_std_floor == 0.01
    for cls in (PrecisionEstimator, QFunction):
        with pytest.raises(ValueError, match="input_std_floor"):
            cls(input_std_floor=float("nan"))


@pytest.mark.parametrize("name", ["EnsembleDAgger", "DP-OnIL_UCB", "HG-DAgger"])
def test_gate_hold_wraps_the_recipes_gate(name):
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.methods import ADDED_LATER, build_method

    assert get_method("onpolicy", name).defaults["gate_hold"] == 0 and ADDED_LATER["gate_hold"] == 0
    env = make_task("aperture")
    expert = make_expert(env, np.random.default_rng(0))
    demos = collect(env, expert, 2, np.random.default_rng(1))
    method = build_method("onpolicy", name, {**FAST, "precision_max_epochs": 5, "gate_hold": 4}
                          if "DP-OnIL" in name else {**FAST, "gate_hold": 4})
    rng = np.random.default_rng(2)
    policy = method.fit(demos, None, rng)
    gate = method.gate(1, policy, demos, expert, rng)
    assert isinstance(gate, HoldGate) and gate.hold == 4
    gate.reset()
    decisions = [gate(s) for s in demos.states[:60]]
    starts = [t for t in range(len(decisions)) if decisions[t] and (t == 0 or not decisions[t - 1])]
    assert all(all(decisions[t:t + 4]) for t in starts if t + 4 <= len(decisions))
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="gate_hold"):
            build_method("onpolicy", name, {**FAST, "gate_hold": bad}).gate(1, policy, demos, expert, rng)


def test_unknown_names_and_keys_are_named():
    with pytest.raises(ValueError, match="unknown onpolicy method 'DAGGER'"):
        get_method("onpolicy", "DAGGER")
    with pytest.raises(ValueError, match="loop must be one of"):
        list_methods("offline")
    with pytest.raises(ValueError, match="has no hyperparameter 'M'"):
        get_method("disturbance", "MHGP-BDI").resolve({"M": 3})
    assert get_method("disturbance", "MHGP-BDI").resolve({"num_components": 3})["num_components"] == 3


@pytest.fixture(scope="module")
def wide_demos():

    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect

    env = make_task("wall_wide")
    return collect(env, make_expert(env, np.random.default_rng(0)), 2, np.random.default_rng(1))


FAST = {"max_epochs": 5}
FAST_GP = {"max_iter": 2, "max_points": 120}


@pytest.mark.parametrize("name", list_methods("disturbance"))
def test_every_chapter4_method_fits_acts_and_sets_a_disturbance(name, wide_demos):

    from bdi_ppl.methods import build_method

    spec = get_method("disturbance", name)
    method = build_method("disturbance", name, FAST_GP if "num_components" in spec.defaults else FAST)
    policy = method.fit(wide_demos, np.random.default_rng(0))
    policy.reset(np.random.default_rng(1))
    s = wide_demos.states[0]
    a = policy.act(s)
    mean, var = policy.predict(wide_demos.states[:4])
    assert a.shape == (2,) and np.all(np.isfinite(a)) and mean.shape == var.shape == (4, 2)
    var_fn = method.next_disturbance(policy, None, wide_demos)
    injects = name == "DART" or name.endswith("-BDI")
    assert (var_fn is not None) == injects
    if injects:
        v = np.asarray(var_fn(s))
        assert v.shape == (2,) and np.all(v >= 0) and np.all(np.isfinite(v))


@pytest.mark.parametrize("assignments", ["demonstration", "transition"])
def test_gp_methods_assign_whole_demonstrations_by_default(assignments, wide_demos):
    """The registry fits the mixtures with one assignment per demonstration (``groups=demos.episode``);
    ``assignments="transition"`` and ``thesis_config`` keep the thesis's one per point (4.16)."""

    from bdi_ppl.methods import build_method

    assert get_method("disturbance", "MHGP-BDI").defaults["assignments"] == "demonstration"
    method = build_method("disturbance", "MGP-BC", {**FAST_GP, "assignments": assignments})
    model = method.fit(wide_demos, np.random.default_rng(0))._p.model
    assert (model._groups is not None) == (assignments == "demonstration")
    if model._groups is not None:
        assert int(model._groups.max()) + 1 == wide_demos.num_episodes  # (thinned to 120 points)
        r = model.r.numpy()
        assert np.allclose(r[model._groups.numpy() == 0], r[0])
    thesis = build_method("disturbance", "MGP-BC", {**FAST_GP, "thesis_config": True})
    assert thesis.fit(wide_demos, np.random.default_rng(0))._p.model._groups is None
    with pytest.raises(ValueError, match="assignments"):
        build_method("disturbance", "MGP-BC", {"assignments": "episode"}).fit(wide_demos, np.random.default_rng(0))


def test_continue_fits_starts_each_fit_from_the_previous_one(wide_demos, monkeypatch):
    """``continue_fits`` (the default), with either engine: the second iteration's fit is
    ``MHGP.fit(init_from=<first fit>)``; a fit on data that do not extend the last fit's starts afresh."""

    from bdi_ppl.methods import build_method
    from bdi_ppl.mhgp.model import MHGP

    assert get_method("disturbance", "MHGP-BDI").defaults["continue_fits"] is True
    calls, fit = [], MHGP.fit  # (model, init_from) of every fit, the SVI engine's fits of its start among them
    monkeypatch.setattr(MHGP, "fit", lambda self, *a, **k: (calls.append((self, k.get("init_from"))),
                                                            fit(self, *a, **k))[1])

    def init_of(model):
        return next(init for m, init in calls if m is model)

    first = wide_demos.select(wide_demos.episode == wide_demos.episode[0])
    for engine, fresh in (("collapsed", "warm0"), ("svi", "warm")):
        for cont in (False, True):
            method = build_method("disturbance", "MHGP-BDI", {"max_iter": 1, "max_points": None, "engine": engine,
                                                              "continue_fits": cont})
            method.fit(first, np.random.default_rng(0))
            earlier = method.model
            method.fit(wide_demos, np.random.default_rng(1))
            assert init_of(earlier) is None and init_of(method.model) is (earlier if cont else None)
            assert method.model.start_names == (["continued"] if cont else [fresh])
        method.fit(first, np.random.default_rng(2))  # not an extension of the last fit's data: a fresh fit
        assert init_of(method.model) is None and method.model.start_names == [fresh]


@pytest.mark.parametrize("name", list_methods("onpolicy"))
def test_every_chapter3_method_fits_and_gates(name):

    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.methods import build_method

    env = make_task("aperture")
    expert = make_expert(env, np.random.default_rng(0))
    demos = collect(env, expert, 2, np.random.default_rng(1))
    overrides = {**FAST, **({"precision_max_epochs": 5} if "DP-OnIL" in name else {})}
    method = build_method("onpolicy", name, overrides)
    rng = np.random.default_rng(2)
    policy = method.fit(demos, None, rng)
    if name == "ThriftyDAgger":  # the Q-function is refit on the robot's own episodes
        policy = method.fit(demos, demos, rng)
    # the chapter-3 input-scale floor reaches every network the recipe builds
    nets = [policy] + [m for m in (method.precision, method.qfunction) if m is not None]
    assert len(nets) == 1 + ("DP-OnIL" in name) + (name == "ThriftyDAgger")
    assert all(m.input_std_floor == 0.01 for m in nets)
    assert not isinstance(method.gate(1, policy, demos, expert, rng), HoldGate)  # the thesis's gate by default
    gate = method.gate(1, policy, demos, expert, rng)
    gate.reset()
    decisions = [bool(gate(s)) for s in demos.states[:20]]
    assert all(isinstance(d, bool) for d in decisions)
    if name == "BC":
        assert all(decisions)
    if name in ("EnsembleDAgger", "DP-OnIL_mu", "DP-OnIL_UCB"):
        chi = gate.chi
        risk = gate.risk_model.risk(demos.states)
        assert np.mean(risk > chi) == pytest.approx(0.2, abs=0.02)  # χ = 80th percentile over training states


@pytest.mark.parametrize("name", list_methods("onpolicy"))
def test_validation_reaches_the_chapter_3_policy_and_the_recipe_holds_out_whole_episodes(name):
    """Every chapter-3 row has ``validation`` (0.0: no held-out data, the registry's behaviour before it was added,
    ``ADDED_LATER``); a bad value is rejected when the method is built, naming it; the recipe fits its policy with the
    demonstrations' episode ids, so a held-out fraction holds out whole episodes."""
    from bdi_ppl.methods import ADDED_LATER, _ensemble, _mlp

    p = get_method("onpolicy", name).defaults
    assert p["validation"] == 0.0 and ADDED_LATER["validation"] == 0.0
    make = _ensemble if "num_heads" in p else _mlp
    assert make({**p, "validation": 0.2}, 0).validation == 0.2
    with pytest.raises(ValueError, match="validation"):
        build_method("onpolicy", name, {"validation": 1.0})
    if name not in ("BC", "EnsembleDAgger"):
        return
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (120, 2))
    demos = Demonstrations.from_arrays(s, np.sin(3 * s), next_states=s + 0.01, episode=np.repeat(np.arange(4), 30),
                                       success=[True] * 4)
    recipe = build_method("onpolicy", name, {"validation": 0.25, "max_epochs": 40, "patience": 5})
    policy = recipe.fit(demos, None, np.random.default_rng(1))
    assert policy.validation == 0.25 and len(policy.fit_report.best_epochs) == (p.get("num_heads", 1))


def test_the_chapter_4_rows_have_no_validation():
    assert "validation" not in get_method("disturbance", "BC").defaults
    with pytest.raises(ValueError, match="validation"):
        build_method("disturbance", "BC", {"validation": 0.2})


def test_risk_heads_fit_more_heads_for_the_variance_than_act():
    """``risk_heads`` > ``num_heads``: the ensemble has ``risk_heads`` heads and acts with the first ``num_heads``
    (``EnsemblePolicy.act_heads``); at most ``num_heads`` (the registry's 0) leaves Table A.1's ensemble."""
    from bdi_ppl.methods import _ensemble

    spec = get_method("onpolicy", "DP-OnIL_UCB")
    pi = _ensemble(spec.resolve({"risk_heads": 25}), 0)
    assert (pi.heads, pi.act_heads) == (25, 5)
    pi = _ensemble(spec.resolve({"risk_heads": 3}), 0)
    assert (pi.heads, pi.act_heads) == (5, None)
    with pytest.raises(ValueError, match="risk_heads"):
        _ensemble(spec.resolve({"risk_heads": -1}), 0)


@pytest.mark.parametrize("name", ["BC", "EnsembleDAgger"])
def test_chapter3_continue_fits_starts_each_fit_from_the_last_policy(name, monkeypatch):
    """``continue_fits`` (off by default, as the thesis refits): the next iteration's policy is fitted from the last
    one's weights (and scalers: tests/models/test_ensemble.py), a copy, so the last policy is left as it was; without
    it every fit starts from a fresh initialisation."""
    import torch

    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.methods import build_method
    from bdi_ppl.models.ensemble import BatchedPolicy

    assert get_method("onpolicy", name).defaults["continue_fits"] is False
    env = make_task("aperture")
    demos = collect(env, make_expert(env, np.random.default_rng(0)), 2, np.random.default_rng(1))
    more = demos.concat(collect(env, make_expert(env, np.random.default_rng(3)), 1, np.random.default_rng(4)))
    starts, fit = [], BatchedPolicy.fit  # each fit's weights when it begins (None: a fresh policy's first fit)
    monkeypatch.setattr(BatchedPolicy, "fit", lambda self, *a, **k: (starts.append(
        [t.detach().clone() for t in self.net.parameters()] if hasattr(self, "net") else None), fit(self, *a, **k))[1])
    for cont in (False, True):
        starts.clear()
        method = build_method("onpolicy", name, {"max_epochs": 5, "continue_fits": cont})
        rng = np.random.default_rng(2)
        first = method.fit(demos, None, rng)
        fitted = [t.detach().clone() for t in first.net.parameters()]
        before = first.predict(more.states)[0]
        second = method.fit(more, demos, rng)
        assert second is not first and method.last is second
        np.testing.assert_array_equal(first.predict(more.states)[0], before)  # the last policy is untouched
        begun = starts[-1]
        assert (begun is not None and all(torch.equal(x, y) for x, y in zip(begun, fitted, strict=True))) is cont
    with pytest.raises(ValueError, match="continue_fits"):
        build_method("onpolicy", name, {"continue_fits": "yes"})
