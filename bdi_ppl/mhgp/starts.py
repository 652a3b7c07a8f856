"""Where :class:`~bdi_ppl.mhgp.MHGP`'s EM starts, as functions of a model with data: :func:`starts` lists the starts a
fresh fit compares (the thesis's *cold* initialisation, C.2.1, with ``restarts`` initial q(Z), and/or the *warm* start
from a uni-modal fit, :func:`warm_init`); :func:`continue_from` is the *continued* start from an earlier fit on the
first rows of the data (:func:`prefix_mismatch`, the check of whether a fit can continue another).

When each start helps (``benchmarks/mhgp_fit_seeds.py``; README, "MHGP as a policy"): on ``wall_complex``
the cold start locks into over-smooth components that partition the points by action value and fail as
policies on most fit seeds, and the warm start succeeds on all six; but on branches that overlap in state
space (``tests/mhgp/test_model.py``) the warm start inherits the uni-modal fit's large noise and
keeps one component, where the cold start separates them; likewise on the two-route check
(:mod:`bdi_ppl.envs.two_routes`, ``benchmarks/mhgp_two_routes.py``) the warm start with the gate succeeds on 8 of
12 fits and the cold start with the gate on 12. The bound does not tell good from bad fits on ``wall_complex``
(cold and warm bounds within ≈ 20 nats; ``"best"`` succeeds on 4 of 6 clean 500-point fits there, 12 of 12 on the
two-route check), so ``"best"`` is no cure there.
"""


from __future__ import annotations

import copy
from collections.abc import Callable
from functools import partial

import numpy as np
import torch
from pyro.nn.module import PyroParam
from torch.distributions import constraints

from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.collapsed.em import run_em
from bdi_ppl.mhgp.collapsed.grams import refresh_pivots
from bdi_ppl.mhgp.collapsed.terms import expected_log_pi
from bdi_ppl.mhgp.hyper import DT, hyper_guide, hyper_values, mark_parameters
from bdi_ppl.mhgp.initialise import init_factors, init_hyperparameters
from bdi_ppl.mhgp.predict import predictive_loglik
from bdi_ppl.mhgp.settings import as_groups, evenly_spaced

__all__ = ["starts", "restart_seed", "unimodal_values", "warm_init", "prefix_mismatch", "continue_from"]

Start = tuple[str, Callable[[], None] | None]


def restart_seed(seed: int | None, k: int) -> int | None:
    """Restart ``k``'s initialisation seed (restart 0 uses ``seed`` itself)."""
    if k == 0 or seed is None:
        return seed
    return int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0])


def starts(model) -> list[Start]:
    """The fits a fresh :meth:`~bdi_ppl.mhgp.MHGP.fit` compares: ``(name, init)`` with ``init`` run from the state
    :func:`~bdi_ppl.mhgp.initialise.setup` left (``None``: that state itself). ``cold<k>``: the thesis's
    initialisation with restart ``k``'s initial q(Z); ``warm<k>``: :func:`warm_init` with the same q(Z). Which are
    included follows ``model.warm_start`` (``False``: cold, ``True``: warm, ``"best"``: both). A single-component
    model's warm start is the best of its own fits from each ``warm_lengthscales`` factor (:func:`unimodal_values`),
    from which EM goes on."""
    seeds = [restart_seed(model.seed, k) for k in range(model.restarts)]
    warm = getattr(model, "warm_start", False)
    out: list[Start] = []
    if warm is not True:
        out += [(f"cold{k}", None if k == 0 else partial(init_factors, model, s)) for k, s in enumerate(seeds)]
    if warm:
        out += [(f"warm{k}", partial(warm_init, model, s)) for k, s in enumerate(seeds)]
    return out


def unimodal_values(model) -> dict:
    """The uni-modal model (``M = 1``) fitted on this model's data: its kernel states and its
    ``μ0``, ``Λ``, ``noise`` (computed once per ``setup``, then cached in ``state_.unimodal``).

    It is fitted from each initial lengthscale factor in ``warm_lengthscales`` (× ``lengthscale_init ·
    |max S − min S|``, C.2.1) and the fit with the highest bound is kept (``state_.warm_bounds`` records each).
    Why: from C.2.1's lengthscale the log-noise GP g can stay flat (lengthscale ≫ the data) in a
    local optimum whose bound is far below a fit that tracks the demonstrator's signal-dependent
    noise (README, "The noise GP stays flat"; measured on ``wall_complex`` demonstrations with motor
    noise κ = 0.4: bound 5262 from ×1 against 7542 from ×0.1).

    With ``warm_max_points`` the uni-modal fits see only that many evenly spaced rows (they only start
    the mixture's EM, which then fits every point); each row's λ is its nearest subset row's, with its
    deviation from ½ scaled by ``|subset| / N`` so that the start's ``μ_g`` is kept."""
    st = model.state_
    if st.unimodal is not None:
        return st.unimodal
    N = st.S.shape[0]
    sub = None
    if model.warm_max_points is not None and N > model.warm_max_points:
        sub = torch.as_tensor(evenly_spaced(N, model.warm_max_points))
    best, st.warm_bounds = None, {}
    for factor in model.warm_lengthscales:
        uni = copy.deepcopy(model)
        ust = uni.state_
        if sub is not None:  # the start's hyperparameters from evenly spaced rows (trajectories: nearby states)
            ust.S, ust.A = st.S[sub], st.A[sub]
        ust.groups = ust.z_weights = None
        uni.num_components = 1
        uni.kernel_f = torch.nn.ModuleList([copy.deepcopy(model.kernel_f[0])])
        uni.warm_start = False
        uni.restarts = 1
        uni.max_points = None
        init_hyperparameters(uni, model.lengthscale_init * factor)
        ust.r = torch.ones(ust.S.shape[0], 1, dtype=DT)
        ust.beta_a = ust.beta_b = torch.zeros(0, dtype=DT)
        uni.__dict__.pop("_hyper_guide_cache", None)
        ust.history = []
        refresh_pivots(uni)
        run_em(uni)
        bound = float(uni.elbo())
        st.warm_bounds[float(factor)] = bound
        if best is None or bound > best[0]:
            best = (bound, uni)
    bound, uni = best
    values = {name: getattr(uni, name).detach().clone() for name in ("mu0", "Lambda", "noise")}
    if sub is not None:
        # every row takes the Λ of its nearest subset row, its deviation from ½ shrunk by the density ratio so
        # that μ_g = K_g(λ − ½) + μ0 (4.24) keeps its values: each subset row stands for N/|sub| rows
        nearest = torch.bucketize(torch.arange(N, dtype=DT), (sub[1:] + sub[:-1]).to(DT) / 2)
        values["Lambda"] = 0.5 + (values["Lambda"][nearest] - 0.5) * (sub.numel() / N)
    st.unimodal = {"kernel_f": copy.deepcopy(uni.kernel_f[0].state_dict()),
                   "kernel_g": copy.deepcopy(uni.kernel_g.state_dict()), **values, "bound": bound}
    return st.unimodal


def _set_values(model, values: dict) -> None:
    """``μ0``, ``Λ``, ``noise`` as ``PyroParam`` s at ``values`` (those without a user prior)."""
    for name, value in values.items():
        if name not in model._pyro_samples:
            setattr(model, name, PyroParam(value, constraints.real if name == "mu0" else constraints.positive))


def warm_init(model, seed: int | None = None) -> None:
    """A *warm* start (``warm_start``): every component's kernel, and ``k_g``, ``μ0``, ``Λ`` (or the
    constant noise), at the fitted values of the uni-modal model on the same data
    (:func:`unimodal_values`), then initial q(Z) from ``seed``. EM from here begins with one good
    regressor per component instead of ``|max S − min S|`` lengthscales."""
    values = unimodal_values(model)
    with torch.no_grad():
        for k in model.kernel_f:
            k.load_state_dict(values["kernel_f"], strict=False)  # PyroSample sites stay priors
        model.kernel_g.load_state_dict(values["kernel_g"], strict=False)
        _set_values(model, {name: values[name].clone() for name in ("mu0", "Lambda", "noise")})
    init_factors(model, model.seed if seed is None else seed)
    mark_parameters(model)


def prefix_mismatch(model, S, A, groups=None) -> str | None:
    """Why this fit cannot start a fit on ``(S, A, groups)`` (``fit(..., init_from=model)``, Algorithm 4's next
    iteration), or ``None`` when it can: its training rows (and groups, relabelled as ``setup`` does) are
    the first rows of ``S`` and ``A``. The one check :class:`~bdi_ppl.methods.GPMethod` (before fitting) and
    :func:`continue_from` (after ``setup``) both use."""
    model._check_fitted()
    st = model.state_
    S, A = np.asarray(S, dtype=np.float64), np.asarray(A, dtype=np.float64)
    S, A = S.reshape(S.shape[0], -1), A.reshape(A.shape[0], -1)
    N0, N = st.S.shape[0], S.shape[0]
    same = N0 <= N and S.shape[1] == st.S.shape[1] and A.shape[1] == st.A.shape[1]
    if not (same and np.array_equal(st.S.numpy(), S[:N0]) and np.array_equal(st.A.numpy(), A[:N0])):
        return (f"init_from's {N0} training rows must be the first rows of S and A (and neither fit may thin "
                "them: max_points)")
    g = None if groups is None else as_groups(np.asarray(groups), N)[:N0]
    if (st.groups is None) != (g is None) or (g is not None and not np.array_equal(st.groups.numpy(), g)):
        return "init_from's groups must be the groups of the first rows (both None, or the same labels)"
    return None


def _predictive_resp(model, prev, N0: int) -> torch.Tensor:
    """``[N − N₀, M]``: the new rows' q(Z) under ``prev``'s predictive (see :func:`continue_from`)."""
    st = model.state_
    pred = prev.predict(st.S.numpy()[N0:])  # mean, var [M, n, D] (4.31), (4.32)
    ll = torch.as_tensor(predictive_loglik(pred.mean, pred.var, st.A.numpy()[N0:]).T, dtype=DT)  # [n, M]
    if st.groups is not None:
        ids, inv = torch.unique(st.groups[N0:], return_inverse=True)
        ll = ll.new_zeros(len(ids), ll.shape[1]).index_add_(0, inv, ll)[inv]  # each row: its group's sum
    with torch.no_grad():
        return torch.softmax(expected_log_pi(prev.state_.beta_a, prev.state_.beta_b) + ll, dim=1)


def continue_from(model, prev) -> None:
    """The *continued* start (``MHGP.fit(init_from=prev)``): ``prev`` is a fitted MHGP whose data are the first
    ``N₀`` rows of this model's (Algorithm 4 adds demonstrations to ``D`` each iteration). Every kernel, ``μ0``,
    the noise and the hyper-guide take ``prev``'s values, the first ``N₀`` rows its ``Λ`` and q(Z); the new rows
    start at ``λ = ½`` (so ``μ_g`` there is ``prev``'s prediction, (4.24)) and, with ``continue_resp=
    "predictive"``, each new group (each new row without groups) at its posterior under ``prev``,
    ``r_em ∝ exp(E_q log π_m + Σ_{n∈e} log N(a_n; μ*_m(s_n), σ²*_m(s_n)))`` ((4.31), (4.32); the update
    (B.8)–(B.10) with ``prev``'s predictive in place of q(f) there), or (``"uniform"``) uniformly; the first
    E-step then updates them. From a uniform start an empty component's q(f) is fitted to every new
    demonstration at once, so two new demonstrations of opposite ways went into the same empty component
    and stayed there (measured on the table sweep: README, "Table 4.4, table sweep"). The objective is
    unchanged; only EM's start is.

    :raises ValueError: ``prev`` is not a fitted MHGP of the same shape, or its data (and groups) are not
        the first rows of this model's.
    """
    if not isinstance(prev, type(model)) or prev.state_ is None:
        raise ValueError(f"init_from must be a fitted MHGP; got {type(prev).__name__}")
    same = (prev.num_components, prev.heteroscedastic) == (model.num_components, model.heteroscedastic)
    if not same or len(prev.kernel_f) != len(model.kernel_f):
        raise ValueError("init_from must have the same num_components and heteroscedastic as this model; got "
                         f"{prev.num_components} and {prev.heteroscedastic}")
    st, pst = model.state_, prev.state_
    reason = prefix_mismatch(prev, st.S.numpy(), st.A.numpy(), None if st.groups is None else st.groups.numpy())
    if reason is not None:
        raise ValueError(reason)
    N0, N = pst.S.shape[0], st.S.shape[0]
    with torch.no_grad():
        for mine, theirs in zip(model.kernel_f, prev.kernel_f, strict=True):
            mine.load_state_dict(copy.deepcopy(theirs.state_dict()), strict=False)
        model.kernel_g.load_state_dict(copy.deepcopy(prev.kernel_g.state_dict()), strict=False)
        lam = torch.full_like(model.Lambda.detach(), 0.5)
        lam[:N0] = prev.Lambda.detach()
        _set_values(model, {"mu0": prev.mu0.detach().clone(), "Lambda": lam, "noise": prev.noise.detach().clone()})
    guide, prev_guide = hyper_guide(model), hyper_guide(prev)
    if guide is not None and prev_guide is not None:
        guide.load_state_dict(copy.deepcopy(prev_guide.state_dict()))
    M = model.num_components
    st.r = torch.full((N, M), 1.0 / M, dtype=DT)
    st.r[:N0] = pst.r
    if model.continue_resp == "predictive" and N > N0:
        st.r[N0:] = _predictive_resp(model, prev, N0)
    with torch.no_grad(), hyper_values(model):
        st.beta_a, st.beta_b = update_sticks(st.r, model.beta.detach(), st.z_weights)
    model._predictor = None
    st.history = []
    refresh_pivots(model)
    mark_parameters(model)
