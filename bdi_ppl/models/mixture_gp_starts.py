"""Where :class:`~bdi_ppl.models.MHGP`'s EM starts: the *warm* start from a uni-modal fit, and the *continued*
start from an earlier fit on the first rows of the data (:meth:`MHGPStarts.continue_from`, and
:meth:`MHGPStarts.prefix_mismatch`, the check of whether a fit can continue another).

:class:`MHGPStarts` is a mixin of :class:`~bdi_ppl.models.MHGP`. :meth:`MHGPStarts.warm_init` is the
``init`` of a ``warm<k>`` start in :func:`bdi_ppl.inference.mhgp_em.starts` (``warm_start=True`` or
``"best"``); the thesis's own initialisation (``cold<k>``) is :meth:`MHGP.setup` plus ``_init_factors``.
It reads and sets the model's kernels (``kernel_f``, ``kernel_g``), variational parameters (``mu0``,
``Lambda``, ``noise``) and data (``_S``).

When each start helps (``benchmarks/mhgp_fit_seeds.py``; README, "MHGP as a policy"): on ``wall_complex``
the cold start locks into over-smooth components that partition the points by action value and fail as
policies on most fit seeds, and the warm start succeeds on all six; but on branches that overlap in state
space (``tests/models/test_mixture_gp.py``) the warm start inherits the uni-modal fit's large noise and
keeps one component, where the cold start separates them; likewise on the two-route check
(:mod:`bdi_ppl.envs.two_routes`, ``benchmarks/mhgp_two_routes.py``) the warm start with the gate succeeds on 8 of
12 fits and the cold start with the gate on 12. The bound does not tell good from bad fits on ``wall_complex``
(cold and warm bounds within ≈ 20 nats; ``"best"`` succeeds on 4 of 6 clean 500-point fits there, 12 of 12 on the
two-route check), so ``"best"`` is no cure there.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from pyro.nn.module import PyroParam
from torch.distributions import constraints

from bdi_ppl.inference.mhgp_em import mark_parameters
from bdi_ppl.models.mixture_gp_algebra import _DT
from bdi_ppl.models.mixture_gp_init import as_groups, evenly_spaced

__all__ = ["MHGPStarts"]


class MHGPStarts:
    """The warm start of an MHGP (a mixin; see the module docstring)."""

    def _unimodal_values(self) -> dict:
        """The uni-modal model (``M = 1``) fitted on this model's data: its kernel states and its
        ``μ0``, ``Λ``, ``noise`` (computed once per :meth:`setup`, then cached).

        It is fitted from each initial lengthscale factor in ``warm_lengthscales`` (× ``lengthscale_init ·
        |max S − min S|``, C.2.1) and the fit with the highest bound is kept (``warm_bounds`` records each).
        Why: from C.2.1's lengthscale the log-noise GP g can stay flat (lengthscale ≫ the data) in a
        local optimum whose bound is far below a fit that tracks the demonstrator's signal-dependent
        noise (README, "The noise GP stays flat"; measured on ``wall_complex`` demonstrations with motor
        noise κ = 0.4: bound 5262 from ×1 against 7542 from ×0.1).

        With ``warm_max_points`` the uni-modal fits see only that many evenly spaced rows (they only start
        the mixture's EM, which then fits every point); each row's λ is its nearest subset row's, with its
        deviation from ½ scaled by ``|subset| / N`` so that the start's ``μ_g`` is kept."""
        from bdi_ppl.inference.mhgp_em import run_em

        if self._uni_cache is not None:
            return self._uni_cache
        N = self._S.shape[0]
        sub = None
        if self.warm_max_points is not None and N > self.warm_max_points:
            sub = torch.as_tensor(evenly_spaced(N, self.warm_max_points))
        best, self.warm_bounds = None, {}
        for factor in self.warm_lengthscales:
            uni = copy.deepcopy(self)
            if sub is not None:  # the start's hyperparameters from evenly spaced rows (trajectories: nearby states)
                uni._S, uni._A = self._S[sub], self._A[sub]
            uni._groups = uni._z_weights = None
            uni.num_components = 1
            uni.kernel_f = torch.nn.ModuleList([copy.deepcopy(self.kernel_f[0])])
            uni.warm_start = False
            uni.restarts = 1
            uni.max_points = None
            uni._init_hyperparameters(self.lengthscale_init * factor)
            uni.r = torch.ones(uni._S.shape[0], 1, dtype=_DT)
            uni.beta_a = uni.beta_b = torch.zeros(0, dtype=_DT)
            uni.__dict__.pop("_hyper_guide_cache", None)
            uni.history = []
            uni.refresh_pivots()
            run_em(uni)
            bound = float(uni.elbo())
            self.warm_bounds[float(factor)] = bound
            if best is None or bound > best[0]:
                best = (bound, uni)
        bound, uni = best
        values = {name: getattr(uni, name).detach().clone() for name in ("mu0", "Lambda", "noise")}
        if sub is not None:
            # every row takes the Λ of its nearest subset row, its deviation from ½ shrunk by the density ratio so
            # that μ_g = K_g(λ − ½) + μ0 (4.24) keeps its values: each subset row stands for N/|sub| rows
            nearest = torch.bucketize(torch.arange(N, dtype=_DT), (sub[1:] + sub[:-1]).to(_DT) / 2)
            values["Lambda"] = 0.5 + (values["Lambda"][nearest] - 0.5) * (sub.numel() / N)
        self._uni_cache = {"kernel_f": copy.deepcopy(uni.kernel_f[0].state_dict()),
                           "kernel_g": copy.deepcopy(uni.kernel_g.state_dict()), **values, "bound": bound}
        return self._uni_cache

    def warm_init(self, seed: int | None = None) -> None:
        """A *warm* start (``warm_start``): every component's kernel, and ``k_g``, ``μ0``, ``Λ`` (or the
        constant noise), at the fitted values of the uni-modal model on the same data
        (:meth:`_unimodal_values`), then initial q(Z) from ``seed``. EM from here begins with one good
        regressor per component instead of ``|max S − min S|`` lengthscales."""
        values = self._unimodal_values()
        with torch.no_grad():
            for k in self.kernel_f:
                k.load_state_dict(values["kernel_f"], strict=False)  # PyroSample sites stay priors
            self.kernel_g.load_state_dict(values["kernel_g"], strict=False)
            for name in ("mu0", "Lambda", "noise"):
                if name not in self._pyro_samples:
                    setattr(self, name, PyroParam(values[name].clone(),
                                                  constraints.real if name == "mu0" else constraints.positive))
        self._init_factors(self.seed if seed is None else seed)
        mark_parameters(self)

    def prefix_mismatch(self, S, A, groups=None) -> str | None:
        """Why this fit cannot start a fit on ``(S, A, groups)`` (``fit(..., init_from=self)``, Algorithm 4's next
        iteration), or ``None`` when it can: its training rows (and groups, relabelled as :meth:`setup` does) are
        the first rows of ``S`` and ``A``. The one check :class:`~bdi_ppl.methods.GPMethod` (before fitting) and
        :meth:`continue_from` (after ``setup``) both use."""
        self._check_fitted()
        S, A = np.asarray(S, dtype=np.float64), np.asarray(A, dtype=np.float64)
        S, A = S.reshape(S.shape[0], -1), A.reshape(A.shape[0], -1)
        N0, N = self._S.shape[0], S.shape[0]
        same = N0 <= N and S.shape[1] == self._S.shape[1] and A.shape[1] == self._A.shape[1]
        if not (same and np.array_equal(self._S.numpy(), S[:N0]) and np.array_equal(self._A.numpy(), A[:N0])):
            return (f"init_from's {N0} training rows must be the first rows of S and A (and neither fit may thin "
                    "them: max_points)")
        g = None if groups is None else as_groups(np.asarray(groups), N)[:N0]
        if (self._groups is None) != (g is None) or (g is not None and not np.array_equal(self._groups.numpy(), g)):
            return "init_from's groups must be the groups of the first rows (both None, or the same labels)"
        return None

    def _predictive_resp(self, prev, N0: int) -> torch.Tensor:
        """``[N − N₀, M]``: the new rows' q(Z) under ``prev``'s predictive (see :meth:`continue_from`)."""
        from bdi_ppl.inference.mhgp_terms import expected_log_pi
        from bdi_ppl.models.mixture_gp_predict import predictive_loglik

        pred = prev.predict(self._S.numpy()[N0:])  # mean, var [M, n, D] (4.31), (4.32)
        ll = torch.as_tensor(predictive_loglik(pred.mean, pred.var, self._A.numpy()[N0:]).T, dtype=_DT)  # [n, M]
        if self._groups is not None:
            ids, inv = torch.unique(self._groups[N0:], return_inverse=True)
            ll = ll.new_zeros(len(ids), ll.shape[1]).index_add_(0, inv, ll)[inv]  # each row: its group's sum
        with torch.no_grad():
            return torch.softmax(expected_log_pi(prev.beta_a, prev.beta_b) + ll, dim=1)

    def continue_from(self, prev) -> None:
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
        from bdi_ppl.inference.mhgp_cavi import update_sticks

        if not isinstance(prev, type(self)) or prev._S is None:
            raise ValueError(f"init_from must be a fitted MHGP; got {type(prev).__name__}")
        same = (prev.num_components, prev.heteroscedastic) == (self.num_components, self.heteroscedastic)
        if not same or len(prev.kernel_f) != len(self.kernel_f):
            raise ValueError("init_from must have the same num_components and heteroscedastic as this model; got "
                             f"{prev.num_components} and {prev.heteroscedastic}")
        reason = prev.prefix_mismatch(self._S.numpy(), self._A.numpy(),
                                      None if self._groups is None else self._groups.numpy())
        if reason is not None:
            raise ValueError(reason)
        N0, N = prev._S.shape[0], self._S.shape[0]
        with torch.no_grad():
            for mine, theirs in zip(self.kernel_f, prev.kernel_f, strict=True):
                mine.load_state_dict(copy.deepcopy(theirs.state_dict()), strict=False)
            self.kernel_g.load_state_dict(copy.deepcopy(prev.kernel_g.state_dict()), strict=False)
            lam = torch.full_like(self.Lambda.detach(), 0.5)
            lam[:N0] = prev.Lambda.detach()
            values = {"mu0": prev.mu0.detach().clone(), "Lambda": lam, "noise": prev.noise.detach().clone()}
            for name, value in values.items():
                if name not in self._pyro_samples:
                    setattr(self, name, PyroParam(value, constraints.real if name == "mu0" else constraints.positive))
        guide, prev_guide = self.hyper_guide(), prev.hyper_guide()
        if guide is not None and prev_guide is not None:
            guide.load_state_dict(copy.deepcopy(prev_guide.state_dict()))
        M = self.num_components
        self.r = torch.full((N, M), 1.0 / M, dtype=_DT)
        self.r[:N0] = prev.r
        if self.continue_resp == "predictive" and N > N0:
            self.r[N0:] = self._predictive_resp(prev, N0)
        with torch.no_grad(), self._hyper_values():
            self.beta_a, self.beta_b = update_sticks(self.r, self.beta.detach(), self._z_weights)
        self._predictor = None
        self.history = []
        self.refresh_pivots()
        mark_parameters(self)
