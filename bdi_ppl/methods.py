"""One registry: thesis method name → model + loop + gate + hyperparameters.

Methods differ only in what they plug into a loop (DESIGN.md), so the ablation tables are rows here:

* chapter 4, disturbance-injection loop (Table 4.3, Appendix C.2): ``BC``, ``DART``, ``CVAE-BC``,
  ``UGP-BC``, ``UGP-BDI``, ``UHGP-BDI``, ``MGP-BC``, ``MGP-BDI``, ``MHGP-BDI``;
* chapter 3, on-policy loop (section 3.5, Appendix A): ``BC``, ``DAgger``, ``EnsembleDAgger``,
  ``ThriftyDAgger``, ``HG-DAgger``, ``DP-OnIL_mu``, ``DP-OnIL_UCB``.

Every hyperparameter in a spec's ``defaults`` can be overridden from a study config; an unknown key is
an error that names it.

>>> spec = get_method("disturbance", "MHGP-BDI")
>>> spec.defaults["num_components"], spec.defaults["heteroscedastic"]
(5, True)
>>> sorted(list_methods("onpolicy"))[:3]
['BC', 'DAgger', 'DP-OnIL_UCB']
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bdi_ppl.checks import check_bool, check_choice, check_int, check_number
from bdi_ppl.data import Demonstrations
from bdi_ppl.protocols import Expert, Gate, Policy

__all__ = ["MethodSpec", "get_method", "list_methods", "build_method", "split_gp_params", "gp_engine", "fit_groups",
           "LOOPS"]

LOOPS = ("disturbance", "onpolicy")


@dataclass(frozen=True)
class MethodSpec:
    """A registry row: the thesis name, its loop, default hyperparameters and a builder."""

    name: str
    loop: str
    builder: Callable[[dict[str, Any]], Any]
    defaults: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def resolve(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        params = dict(self.defaults)
        for key, value in (overrides or {}).items():
            if key not in params:
                raise ValueError(
                    f"method {self.name!r} has no hyperparameter {key!r}; known: {sorted(params)}")
            params[key] = value
        return params

    def build(self, overrides: Mapping[str, Any] | None = None) -> Any:
        return self.builder(self.resolve(overrides))


# ----------------------------------------------------------------------------- policies (lazy imports)
def _nn(p: dict[str, Any], seed: int | np.random.Generator) -> dict[str, Any]:
    """The network keywords of a row's hyperparameters; ``seed`` (or a seed drawn from a generator)."""
    return dict(hidden=p["hidden"], activation=p["activation"], lr=p["lr"], weight_decay=p["weight_decay"],
                batch_size=p["batch_size"], max_epochs=p["max_epochs"], patience=p["patience"],
                constant_actions=p["constant_actions"],
                binary_actions=p["binary_actions"], input_std_floor=p["input_std_floor"],
                # the chapter-3 rows' keys
                **{k: p[k] for k in ("validation", "action_noise", "noise_floor", "optimizer") if k in p},
                seed=_seed_of(seed) if isinstance(seed, np.random.Generator) else seed)


def _mlp(p: dict[str, Any], seed: int | np.random.Generator) -> Policy:
    from bdi_ppl.models.mlp import MLPPolicy

    return MLPPolicy(**_nn(p, seed))


def ensemble_heads(p: dict[str, Any]) -> dict[str, Any]:
    """The ``EnsemblePolicy`` head keywords of a chapter-3 row's hyperparameters: ``num_heads`` heads (one without
    it: a single-network row), or with ``risk_heads`` > ``num_heads`` that many heads, of which the first
    ``num_heads`` act (``act_heads``) and all estimate ``σ²_θ``."""
    heads, risk_heads = p.get("num_heads", 1), check_int("risk_heads", p.get("risk_heads", 0), 0)
    return {"heads": risk_heads, "act_heads": heads} if risk_heads > heads else {"heads": heads}


def _ensemble(p: dict[str, Any], seed: int | np.random.Generator) -> Policy:
    from bdi_ppl.models.ensemble import EnsemblePolicy

    return EnsemblePolicy(**ensemble_heads(p), **_nn(p, seed))


def _seed_of(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


#: The seed of the throw-away objects a method's constructor builds to check its hyperparameters (each fit builds
#: its own from its generator): building a method runs every check its fits will run, and fits nothing.
_CHECK_SEED = 0


# ----------------------------------------------------------------------------- chapter 4 methods
class NeuralBC:
    """A neural policy fitted by BC; optionally DART's disturbance (2.8) from its deviation."""

    def __init__(self, params: dict[str, Any], *, dart: bool, cvae: bool = False) -> None:
        self.params, self.dart, self.cvae = params, dart, cvae
        if "dart_scale" in params:
            check_number("dart_scale", params["dart_scale"], low=0.0)
        self._policy(_CHECK_SEED)  # the policy's own checks of its hyperparameters; nothing is fitted

    def _policy(self, seed: int) -> Policy:
        if self.cvae:
            from bdi_ppl.models.cvae import CVAEPolicy

            p = self.params
            return CVAEPolicy(latent_dim=p["latent_dim"], hidden=p["hidden"], lr=p["lr"],
                              weight_decay=p["weight_decay"], batch_size=p["batch_size"],
                              max_epochs=p["max_epochs"], seed=seed)
        return _mlp(self.params, seed)

    def fit(self, demos: Demonstrations, rng: np.random.Generator) -> Policy:
        return self._policy(_seed_of(rng)).fit(demos.states, demos.actions)

    def next_disturbance(self, policy: Policy, previous: Policy | None, new_demos: Demonstrations):
        if not self.dart:
            return None
        from bdi_ppl.inference.dart import dart_covariance

        # (2.8)–(2.9): σ²_{k+1} is the MLE of π_k's deviation from the labels on the data collected with
        # σ²_k, where π_k was trained before that data; at k = 1 only the fresh policy exists.
        reference = previous if previous is not None else policy
        cov = dart_covariance(reference, new_demos.states, new_demos.actions)
        var = np.clip(np.diag(cov) * self.params["dart_scale"], 0.0, None)
        return lambda s, _v=var: _v


def split_gp_params(params: dict[str, Any], num_points: int | None = None) -> tuple[dict[str, Any], bool, str]:
    """A chapter-4 GP row's hyperparameters as ``(MHGP keywords, thesis_config, assignments)``: without the
    loop's ``inject``; with ``thesis_config`` the keywords :meth:`MHGP.thesis_defaults` sets itself are dropped
    and the assignments are the thesis's, one per transition (4.16); with one assignment per transition the row's
    ``episode_gate`` is dropped (it needs one per demonstration); ``engine`` becomes MHGP's engine object
    (:func:`gp_engine`; ``num_points``: the points the fit will see, which cap the inducing budget). Benchmarks fit
    the registry's model with it.

    >>> kw, thesis, assignments = split_gp_params(get_method("disturbance", "MHGP-BDI").resolve())
    >>> thesis, assignments, "inject" in kw
    (False, 'demonstration', False)
    """
    p = {k: v for k, v in params.items() if k not in ("inject", "continue_fits")}  # the loop's, not the model's
    budget = p.pop("num_inducing", ADDED_LATER["num_inducing"])
    if num_points is not None and p.get("max_points") is not None:
        num_points = min(num_points, p["max_points"])  # max_points thins the data first
    epochs = p.pop("svi_max_epochs", ADDED_LATER["svi_max_epochs"])
    p["engine"] = gp_engine(p.pop("engine", ADDED_LATER["engine"]), budget, num_points, max_epochs=epochs)
    single_warm = check_bool("warm_unimodal", p.pop("warm_unimodal", False))
    if p.get("num_components") == 1 and not single_warm:
        p["warm_start"] = False  # before warm_unimodal a single GP had no warm start (the folders recorded then)
    assignments = p.pop("assignments", "transition")
    if assignments not in ("transition", "demonstration"):
        raise ValueError(f"assignments must be 'transition' or 'demonstration'; got {assignments!r}")
    thesis = check_bool("thesis_config", p.pop("thesis_config", False))
    if thesis:  # C.2.1's kernels, one cold start, (4.34), one z per transition (4.16)
        for key in ("warm_start", "select", "warm_lengthscales"):
            p.pop(key, None)
        assignments = "transition"
    if assignments == "transition":  # one z per point: a test episode has no z* of its own to keep to
        p.pop("episode_gate", None)
    return p, thesis, assignments


def gp_engine(name: str, num_inducing: int, num_points: int | None = None, max_epochs: int = 200) -> Any:
    """``MHGP``'s ``engine`` for a GP row's ``engine``: ``None`` (``"collapsed"``: variational EM, q(f) at its
    optimum) or an :class:`~bdi_ppl.mhgp.svi.SVIEngine` (``"svi"``) with ``num_inducing`` inducing inputs per GP,
    at most ``num_points`` (a fit on fewer points than the row's budget uses them all), and at most ``max_epochs``
    passes over the data (the row's ``svi_max_epochs``; the collapsed engine has its own ``max_iter``)."""
    name = check_choice("engine", name, ("collapsed", "svi"))
    budget = check_int("num_inducing", num_inducing, 1)
    epochs = check_int("svi_max_epochs", max_epochs, 1)
    if name == "collapsed":
        return None
    from bdi_ppl.mhgp.svi import SVIEngine

    return SVIEngine(num_inducing=budget if num_points is None else min(budget, num_points), max_epochs=epochs)


def fit_groups(assignments: str, demos: Demonstrations) -> np.ndarray | None:
    """``MHGP.fit``'s ``groups`` for a GP row's ``assignments``: the demonstration ids, or ``None`` (per transition)."""
    return demos.episode if assignments == "demonstration" else None


class GPMethod:
    """The MHGP model in one of its Table 4.3 configurations (M, heteroscedastic, injecting or not)."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.params = params
        self.model = None  # the last fit (``continue_fits``: the next fit on more of the same data starts from it)
        for key in ("inject", "continue_fits"):
            if key in params:
                check_bool(key, params[key])
        self._model(_CHECK_SEED)  # MHGP's own checks of its keywords (an unfitted model: a few kernels)

    def _model(self, seed: int, num_points: int | None = None) -> Any:
        from bdi_ppl.mhgp.model import MHGP

        p, thesis, assignments = split_gp_params(self.params, num_points)
        return (MHGP.thesis_defaults if thesis else MHGP)(seed=seed, **p), assignments

    def fit(self, demos: Demonstrations, rng: np.random.Generator) -> Policy:
        model, assignments = self._model(_seed_of(rng), len(demos.states))  # the inducing budget: at most N
        groups = fit_groups(assignments, demos)
        previous = self.model if self._continues(demos, groups) else None
        model.fit(demos.states, demos.actions, groups=groups, init_from=previous)
        self.model = model
        return model.as_policy()

    def _continues(self, demos: Demonstrations, groups: np.ndarray | None) -> bool:
        """``continue_fits``, and the last fit's data are the first rows of ``demos`` (Algorithm 4 adds to ``D``;
        :meth:`MHGP.prefix_mismatch`), unthinned; otherwise (other data, ``max_points``) the fit starts afresh."""
        p = self.params
        if not p.get("continue_fits", False) or self.model is None or p.get("max_points") is not None:
            return False
        return self.model.prefix_mismatch(demos.states, demos.actions, groups) is None

    def next_disturbance(self, policy: Policy, previous: Policy | None, new_demos: Demonstrations):
        if not self.params["inject"]:
            return None
        return lambda s, _p=policy: _p.variance(np.asarray(s, float)[None, :])[0]  # type: ignore[attr-defined]


# constant_actions="fit", binary_actions="fit" (chapter 4): no chapter-4 task has an action dimension the
# demonstrations hold constant, so "exact" would change nothing there; the metaworld insertion's gripper is two-valued,
# and "fit" keeps the finished chapter-4 folders' behaviour (and their resumability); input_std_floor=0.0: plain
# standardisation (the table sweep's gear-relative coordinates vary by ≈ 1 mm while a gear is pushed, and are meant)
_NN_C4 = dict(hidden=(64, 64), activation="tanh", lr=1e-2, weight_decay=1e-5, batch_size=128, max_epochs=300,
              patience=30, dart_scale=1.0, constant_actions="fit", binary_actions="fit", input_std_floor=0.0)
_CVAE = dict(hidden=(64, 64), latent_dim=5, lr=1e-3, weight_decay=1e-5, batch_size=64, max_epochs=200)
# max_points=None: every demonstrated point enters the fit, as in the thesis; max_rank=256: a rank budget for each
# factor of the low-rank path (a valid, looser bound), which keeps a fit on ≈ 10,000 wall_complex points at ≈ 3 min
# (README, "Fits on all the points"; on 500 thinned points, as measured before, one seed's refits failed 2 of 6).
# warm_start: EM of the mixtures starts from a uni-modal fit's hyperparameters; select="gated": (4.34) among the
# components that explain the nearby data (MHGP docstring; both measured in the README's MHGP policy section);
# thesis_config=True: MHGP.thesis_defaults() (C.2.1: one cold start, selection 4.34, one assignment per transition)
# with these settings;
# warm_lengthscales: [1.0, 0.1] starts the warm start's uni-modal fit from C.2.1's lengthscale and from a tenth of it
# and keeps the better bound (from C.2.1's alone the noise GP can stay flat; README, "The noise GP stays flat");
# assignments="demonstration": one mixture assignment per demonstration (MHGP.fit(groups=demos.episode)): a
# demonstrator follows one route throughout, so the spread within a component is the noise's to explain; "transition"
# is the thesis's (4.16), one per point (README, "One assignment per demonstration").
# warm_unimodal (the uni-modal rows): the single GP also starts from the best of its fits from warm_lengthscales,
# as the mixtures' warm start does; from C.2.1's lengthscale alone UHGP's noise GP stayed flat (a 71 cm
# lengthscale) on wall_complex at kappa = 0.4 while its residuals differed 20x near/away, and its demonstrations
# failed (README, the kappa* wall_complex table); False: the single GP's one cold start (before 2026-12-17).
# continue_fits: each iteration's fit starts from the previous iteration's (MHGP.fit(init_from=...)) instead of the
# warm start: the same objective, 4-5x less fit time per pair; MHGP-BDI at kappa = 0.4, 3 seeds, in the loop: the same
# demonstration success, task performance and near-aperture disturbance as fresh fits (README, "Continuing each
# iteration's fit").
# continue_resp="predictive" (the mixtures' rows): a continued fit starts each new demonstration's q(Z) at its
# posterior under the previous fit's predictive; "uniform" (before 2026-12-22) put the table sweep's two new
# demonstrations of opposite orders into one empty component, where EM kept them (MHGP docstring; README,
# "Table 4.4, table sweep").
# episode_gate (the mixtures' rows): a test episode keeps to the components its own steps so far support (one
# assignment per demonstration: an episode is a new demonstration, one z* throughout; MHGP docstring); per state
# the table sweep's two orders alias after the first gear falls, and MHGP-BDI swept both gears in 2.2 % of its tests
# (README, "Table 4.4, table sweep"); False: every action chosen per state (before 2026-12-22).
# engine="svi": the GP rows are fit by stochastic variational inference on minibatches of whole demonstrations
# (bdi_ppl.mhgp.svi.SVIEngine, its defaults; num_inducing inducing inputs per GP, at most the points fitted), whose cost
# per epoch is linear in N: on one kappa* seed's final demonstrations (10,863 points, M = 5) a fresh fit takes 44-57 s
# against the collapsed engine's 786-2,311 s, with the same policy success on six fit seeds (docs/guide/svi.md);
# "collapsed" (before 2026-12-25): variational EM with q(f) at its optimum (the max_iter, tol, max_rank settings are
# its own; the SVI engine uses them only for its collapsed start on a subsample). svi_max_epochs: the SVI engine's
# epoch budget (SVIEngine.max_epochs, 200; the quick studies set less).
_GP = dict(num_components=5, heteroscedastic=True, inject=True, beta=100.0, max_iter=15, tol=1e-4,
           max_points=None, max_rank=256, restarts=1, thesis_config=False, warm_start=True, select="gated",
           lengthscale_init=1.0, mu0_init=0.01, warm_lengthscales=(1.0, 0.1), assignments="demonstration",
           continue_fits=True, engine="svi", num_inducing=256, svi_max_epochs=200)

#: Hyperparameters added to the registry after studies had recorded theirs, with the value that keeps the old
#: behaviour: a finished pair that did not record one of them ran with this value (``study`` checks, on resume,
#: that a folder's methods still resolve to what its pairs recorded).
ADDED_LATER = {"continue_fits": False, "warm_unimodal": False, "episode_gate": False, "continue_resp": "uniform",
               "constant_actions": "fit", "binary_actions": "fit", "input_std_floor": 0.0, "gate_hold": 0,
               "patience": 30, "validation": 0.0, "engine": "collapsed", "num_inducing": 256,
               "action_noise": "constant", "noise_floor": 0.25, "risk_heads": 0, "svi_max_epochs": 200,
               "optimizer": "adam"}


def _gp(m: int, hetero: bool, inject: bool) -> dict[str, Any]:
    # the uni-modal rows only warm-start their single GP; only the mixtures gate an episode and start a continued
    # fit's new demonstrations from the predictive (one component: no choice, no assignment)
    own = {"warm_unimodal": True} if m == 1 else {"episode_gate": True, "continue_resp": "predictive"}
    return {**_GP, "num_components": m, "heteroscedastic": hetero, "inject": inject, **own}


# ----------------------------------------------------------------------------- chapter 3 methods
class OnPolicyRecipe:
    """A chapter-3 method: which policy, which extra learners, which gate."""

    def __init__(self, params: dict[str, Any], *, policy: str, gate: str, precision: str | None = None):
        self.params, self.policy_kind, self.gate_kind, self.precision_kind = params, policy, gate, precision
        self.precision = None
        self.qfunction = None
        self.offline: Demonstrations | None = None
        self.hold = check_int("gate_hold", params["gate_hold"], minimum=0)  # steps; 0: no hold
        self.continues = check_bool("continue_fits", params["continue_fits"])
        self.last: Policy | None = None  # the last fit (continue_fits: the next one starts from its weights)
        # every learner and the gate built once, unfitted, so that their checks of the hyperparameters run now
        policy_ = self._policy(_CHECK_SEED)
        precision_ = self._precision(_CHECK_SEED) if precision is not None else None
        qfunction_ = self._qfunction(_CHECK_SEED) if gate == "thrifty" else None
        self._make_gate(1, policy_, precision_, qfunction_, None, np.random.default_rng(_CHECK_SEED))

    def _policy(self, seed: int) -> Policy:
        return _ensemble(self.params, seed) if self.policy_kind == "ensemble" else _mlp(self.params, seed)

    def _precision(self, seed: int) -> Any:
        from bdi_ppl.models.precision import PrecisionEstimator

        p = self.params
        return PrecisionEstimator(lr=p["precision_lr"], weight_decay=p["precision_weight_decay"],
                                  max_epochs=p["precision_max_epochs"], seed=seed, input_dims=p["precision_dims"],
                                  input_std_floor=p["input_std_floor"])

    def _qfunction(self, seed: int) -> Any:
        from bdi_ppl.models.qfunction import QFunction

        p = self.params
        return QFunction(gamma=p["q_gamma"], batch_size=p["q_batch_size"], seed=seed,
                         input_std_floor=p["input_std_floor"])

    def fit(self, demos: Demonstrations, robot_rollouts: Demonstrations | None,
            rng: np.random.Generator) -> Policy:
        seed = _seed_of(rng)
        if self.continues and self.last is not None:  # from the previous fit's weights and scalers, with this seed
            policy = copy.deepcopy(self.last)
            policy.warm_start, policy.seed = True, seed
        else:
            policy = self._policy(seed)
        policy.fit(demos.states, demos.actions, groups=demos.episode)  # validation holds out whole episodes
        self.last = policy
        if self.precision_kind is not None:
            self.precision = self._precision(_seed_of(rng))
            self.precision.fit(demos.states, demos.speeds)
        if self.gate_kind == "thrifty":
            # ThriftyDAgger's Q-function learns from every transition so far, in episode order: the
            # offline expert episodes plus the robot's own on-policy episodes (auto and expert mode).
            if robot_rollouts is None:
                self.offline = demos
            data = self.offline if robot_rollouts is None else self.offline.concat(robot_rollouts)
            self.qfunction = self._qfunction(_seed_of(rng))
            self.qfunction.fit_demos(data, policy)
        return policy

    def gate(self, iteration: int, policy: Policy, demos: Demonstrations, expert: Expert,
             rng: np.random.Generator) -> Gate:
        """The iteration's meta-policy gate; with ``gate_hold`` > 0 wrapped in a
        :class:`~bdi_ppl.loops.gates.HoldGate` (a minimum expert stretch of that many steps)."""
        from bdi_ppl.loops import gates

        gate = self._make_gate(iteration, policy, self.precision, self.qfunction, expert, rng)
        if self.gate_kind == "thrifty":
            gate.calibrate(demos.states, demos.actions)
        elif self.gate_kind in ("uncertainty", "risk"):
            gate.calibrate(demos.states)
        return gates.HoldGate(gate, self.hold) if self.hold > 0 else gate

    def _make_gate(self, iteration: int, policy: Policy, precision: Any, qfunction: Any, expert: Expert | None,
                   rng: np.random.Generator) -> Gate:
        """The gate of iteration ``iteration``, not yet calibrated (``expert=None``: the constructor's check,
        where HG-DAgger's gate, which has no hyperparameters, is not built)."""
        from bdi_ppl.loops import gates
        from bdi_ppl.models.risk import CollisionRisk, UncertaintyRisk

        p = self.params
        if self.gate_kind == "always":
            return gates.AlwaysExpert()
        if self.gate_kind == "random":
            return gates.RandomGate(p["delta0"], iteration, rng)
        if self.gate_kind == "oracle":
            return gates.OracleGate(expert) if expert is not None else gates.AlwaysExpert()
        if self.gate_kind == "uncertainty":
            return gates.ThresholdGate(UncertaintyRisk(policy), chi=p["chi"], quantile=p["chi_quantile"])
        if self.gate_kind == "risk":
            return gates.ThresholdGate(CollisionRisk(precision, policy, kind=self.precision_kind),
                                       chi=p["chi"], quantile=p["chi_quantile"])
        if self.gate_kind == "thrifty":
            return gates.ThriftyGate(policy, qfunction, novelty_quantile=p["novelty_quantile"],
                                     risk_quantile=p["risk_quantile"],
                                     expert_action_fn=getattr(expert, "nominal_action", None))
        raise ValueError(f"unknown gate kind {self.gate_kind!r}")  # pragma: no cover - guarded by the registry


# constant_actions="exact": an action dimension every demonstration holds constant is predicted as that constant
# (BatchedPolicy docstring); "fit" (before 2026-12-22) let the ring sim's never-used rotation rates drift the tool off
# the demonstrations' joint-angle manifold, where the heads extrapolate: DP-OnIL_UCB seed 1's iteration-3 refits
# succeeded 53 / 0 / 100 % for fit seeds 0 / 1 / 2 (README, "Figure 3.7 ... constant action dimensions");
# binary_actions="threshold": a two-valued action dimension (a gripper open or closed: the ring sim, metaworld
# assembly) acts as the more probable of its two values; "fit" (before 2026-12-22) executed the regressed value,
# which half-shut the ring sim's gripper short of the tab: DP-OnIL_UCB seed 1's iteration-5 refits succeeded
# 17 / 97 / 100 / 100 % regressed, 100 % each thresholded (README, "Figure 3.7 ... two-valued gripper");
# input_std_floor=0.01 (state units: 1 cm, 0.57°): every chapter-3 network (policy, precision, Thrifty's Q) standardises
# a varying state column by at least this scale (BatchedPolicy docstring); 0.0 (before 2026-12-24) stretched the
# UR5e's wrist joint, held at −π/2 with a 10⁻⁴ rad spread, to unit spread: on ur5e_ring_threading_v1 DP-OnIL_UCB's
# robot-autonomous success was 51.2 ± 29.7 % over four subjects × three seeds, with the floor 81.2 ± 18.3 % (README,
# "Chapter 3 on the simulated robot tasks", "With an input-scale floor")
# gate_hold=0: the thesis's per-state gate (3.5); k > 0 keeps expert mode for at least k steps once the gate hands
# over (loops.gates.HoldGate; an ablation of Table 3.2's intervention counts, README "A hold on the gate")
# patience: epochs without improvement of the epoch loss before a fit stops (BatchedPolicy). 30 epochs stop most
# chapter-3 fits on the loss's first plateau; 2,000 epochs with patience 300 raise the refits' mean success but change
# which fits fail more than whether some do, at 7-10x the epochs (docs/changelog.md, 2026-12-24): not the default.
# validation: the fraction of the rows each policy head holds out as whole demonstrations (episodes) to stop its fit
# on the held-out loss, with each head's best held-out weights restored (BatchedPolicy docstring); 0.0: no held-out
# data, the training loss's plateau rule (as before; docs/changelog.md, 2026-12-25, measures it on the refits).
# action_noise: "constant" is BC's N(f(s), ½ I) (2.2)-(2.3); "speed" gives each demonstrated action a noise that grows
# with its speed (noise_floor: the floor, a fraction of the median speed; BatchedPolicy docstring). On the refits of
# aperture_v1 and shaft reach v2 it lowers most pairs' success and leaves the stalls (timeouts) that end most failing
# fits (docs/changelog.md, 2026-12-25, "signal-dependent action noise"): not the default.
# optimizer: "adam" is Table A.1's minibatch Adam with the plateau rule; "lbfgs" fits each head by full-batch L-BFGS
# to a stationary point of the same objective in at most max_epochs iterations (BatchedPolicy docstring). At 2,000
# iterations it raised the 18 refit pairs' mean success (87 % against 67 %), leaves 10 spread by more than 20 points,
# and end to end lifts BC and EnsembleDAgger to DP-OnIL_UCB's level or above (docs/changelog.md, 2026-12-25,
# "full-batch L-BFGS"): not the default.
# continue_fits (chapter 3): each iteration's policy is fitted from the last one's weights and scalers (a warm start),
# not from a fresh initialisation. On shaft reach v2 it leaves DP-OnIL_UCB where it was, whose outcome still flips
# between iterations, and lifts EnsembleDAgger (docs/changelog.md, 2026-12-25, "Continued fits"): not the default.
_NN_C3 = dict(hidden=(64, 64), activation="hardswish", lr=1e-3, weight_decay=1e-5, batch_size=100,
              max_epochs=300, patience=30, constant_actions="exact", binary_actions="threshold",
              input_std_floor=0.01, gate_hold=0, validation=0.0, action_noise="constant", noise_floor=0.25,
              optimizer="adam", continue_fits=False)
# risk_heads: 0 (or at most num_heads) fits num_heads heads, as Table A.1; k > num_heads fits k heads, acts with the
# mean of the first num_heads and computes σ²_θ (the gate's risk, 3.4) over all k (EnsemblePolicy's act_heads): five
# heads' variance estimate decides the gate's timing on some fit seeds (benchmarks/gate_timing.py; docs/changelog.md,
# 2026-12-25)
_ENS_C3 = {**_NN_C3, "num_heads": 5, "risk_heads": 0}
_RISK = dict(chi=None, chi_quantile=0.8)
# precision_dims: the state coordinates V_λ(v | s) conditions on (None: the whole state, as in the thesis, whose
# tasks' states are positions); a state that holds the agent's velocity needs its position dims here (aperture-v1)
_PREC = dict(precision_lr=1e-3, precision_weight_decay=2.5e-3, precision_max_epochs=400, precision_dims=None)


def _registry() -> dict[str, dict[str, MethodSpec]]:
    d = "disturbance"
    o = "onpolicy"
    c4 = [
        MethodSpec("BC", d, lambda p: NeuralBC(p, dart=False), _NN_C4, "MLP policy, no disturbance (Table C.4)"),
        MethodSpec("DART", d, lambda p: NeuralBC(p, dart=True), _NN_C4,
                   "MLP policy, state-independent disturbance by (2.8)"),
        MethodSpec("CVAE-BC", d, lambda p: NeuralBC(p, dart=False, cvae=True), _CVAE,
                   "conditional VAE policy (Table C.5)"),
        MethodSpec("UGP-BC", d, GPMethod, _gp(1, False, False), "uni-modal GP, no disturbance"),
        MethodSpec("UGP-BDI", d, GPMethod, _gp(1, False, True), "uni-modal GP, constant learned disturbance"),
        MethodSpec("UHGP-BDI", d, GPMethod, _gp(1, True, True), "uni-modal GP, heteroscedastic disturbance"),
        MethodSpec("MGP-BC", d, GPMethod, _gp(5, False, False), "mixture of GPs, no disturbance"),
        MethodSpec("MGP-BDI", d, GPMethod, _gp(5, False, True), "mixture of GPs, constant learned disturbance"),
        MethodSpec("MHGP-BDI", d, GPMethod, _gp(5, True, True),
                   "mixture of GPs, heteroscedastic disturbance exp(μ_g*(s)) (proposed)"),
    ]
    c3 = [
        MethodSpec("BC", o, lambda p: OnPolicyRecipe(p, policy="mlp", gate="always"), _NN_C3,
                   "expert-only data topped up to the same number of expert actions (Table A.3)"),
        MethodSpec("DAgger", o, lambda p: OnPolicyRecipe(p, policy="mlp", gate="random"),
                   {**_NN_C3, "delta0": 0.5}, "random gate δ_k = δ0^k (Algorithm 1, Table A.4)"),
        MethodSpec("EnsembleDAgger", o, lambda p: OnPolicyRecipe(p, policy="ensemble", gate="uncertainty"),
                   {**_ENS_C3, **_RISK}, "Risk = σ²_θ alone (Table A.2)"),
        MethodSpec("ThriftyDAgger", o, lambda p: OnPolicyRecipe(p, policy="ensemble", gate="thrifty"),
                   {**_ENS_C3, "novelty_quantile": 0.8, "risk_quantile": 0.8, "q_gamma": 0.9999,
                    "q_batch_size": 50}, "novelty + Q-function risk gate (Table A.5)"),
        MethodSpec("HG-DAgger", o, lambda p: OnPolicyRecipe(p, policy="mlp", gate="oracle"), _NN_C3,
                   "the algorithmic expert decides when to intervene (Table A.6)"),
        MethodSpec("DP-OnIL_mu", o, lambda p: OnPolicyRecipe(p, policy="ensemble", gate="risk", precision="mu"),
                   {**_ENS_C3, **_RISK, **_PREC}, "Risk = Pre^μ · σ²_θ (3.4), Table A.1"),
        MethodSpec("DP-OnIL_UCB", o,
                   lambda p: OnPolicyRecipe(p, policy="ensemble", gate="risk", precision="ucb"),
                   {**_ENS_C3, **_RISK, **_PREC}, "Risk = Pre^UCB · σ²_θ (3.4), Table A.1"),
    ]
    return {d: {m.name: m for m in c4}, o: {m.name: m for m in c3}}


_REGISTRY = _registry()


def list_methods(loop: str) -> list[str]:
    """The method names of ``loop`` ("disturbance" or "onpolicy")."""
    if loop not in _REGISTRY:
        raise ValueError(f"loop must be one of {LOOPS}; got {loop!r}")
    return list(_REGISTRY[loop])


def get_method(loop: str, name: str) -> MethodSpec:
    """The registry row for ``name`` in ``loop``; an unknown name lists the known ones."""
    names = list_methods(loop)
    if name not in _REGISTRY[loop]:
        raise ValueError(f"unknown {loop} method {name!r}; known: {names}")
    return _REGISTRY[loop][name]


def build_method(loop: str, name: str, overrides: Mapping[str, Any] | None = None) -> Any:
    """Build the method object the loop takes, with hyperparameter ``overrides``."""
    return get_method(loop, name).build(overrides)
