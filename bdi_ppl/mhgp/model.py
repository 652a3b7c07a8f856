"""The model class :class:`MHGP`: priors, kernels, settings and the generative program of the stick-breaking mixture
of GPs with a log-GP heteroscedastic disturbance (4.14)–(4.19); the package docstring (:mod:`bdi_ppl.mhgp`) has the
math and how the parts fit together."""

from __future__ import annotations

from collections.abc import Sequence

import gpytorch
import numpy as np
import pyro
import torch
from pyro.nn.module import PyroModule, PyroParam, to_pyro_module_
from torch.distributions import constraints

from bdi_ppl.checks import check_bool, check_int, check_number
from bdi_ppl.mhgp.collapsed.bound import model_bound
from bdi_ppl.mhgp.collapsed.cavi import DEFAULT_PRUNE_TOL
from bdi_ppl.mhgp.collapsed.em import run_em
from bdi_ppl.mhgp.collapsed.grams import exact, gram_f, gram_g, grams_f, qg, ranks, refresh_pivots
from bdi_ppl.mhgp.hyper import DT, hyper_guide, hyper_values
from bdi_ppl.mhgp.initialise import init_factors, init_hyperparameters, setup
from bdi_ppl.mhgp.kernels import component_kernels, default_kernel, unit_rbf
from bdi_ppl.mhgp.policy import MHGPPolicy
from bdi_ppl.mhgp.posterior import MHGPPosterior, posterior_tensors
from bdi_ppl.mhgp.predict import MHGPPrediction, MHGPPredictor
from bdi_ppl.mhgp.program import generative_program, guide_program
from bdi_ppl.mhgp.saving import load_mhgp, save_mhgp
from bdi_ppl.mhgp.settings import fit_settings
from bdi_ppl.mhgp.starts import continue_from, prefix_mismatch, starts, warm_init
from bdi_ppl.mhgp.state import MHGPState
from bdi_ppl.mhgp.svi.engine import full_bound
from bdi_ppl.mhgp.svi.predict import sparse_posterior_tensors, sparse_predictor
from bdi_ppl.mhgp.views import state_view

__all__ = ["MHGP"]


class MHGP(PyroModule):
    r"""Stick-breaking mixture of GPs with a log-GP heteroscedastic disturbance (MHGP-BDI's model).

    :param num_components: truncation level ``M`` of the stick-breaking prior (``≥ 1``).
    :param heteroscedastic: ``True``: noise ``exp(g_d(s))`` with a GP ``g_d``; ``False``: one learned
        constant noise variance per action dimension.
    :param kernel: ``None`` (default ``ScaleKernel(RBFKernel)``), one GPyTorch kernel (deep-copied
        per component) or a sequence of ``M`` kernels (one per component).
    :param noise_kernel: GPyTorch kernel ``k_g`` of the disturbance GP (default as ``kernel``).
    :param beta: initial stick-breaking concentration ``β`` (C.2.1: 100).
    :param seed: seed of the random initial responsibilities (no global RNG is touched).
    :param max_iter: max optimisation loops (E-step + M-step) in :meth:`fit`; the fit always ends on an
        E-step (the last loop has no M-step), so pivots and factors match the final hyperparameters.
    :param tol: :meth:`fit` stops when the bound's relative change between loops is below ``tol``.
    :param e_tol: relative tolerance of the E-step (closed-form sweeps).
    :param max_e_sweeps: max closed-form sweeps per E-step.
    :param m_steps: gradient iterations on :class:`~bdi_ppl.mhgp.ThesisELBO` per M-step (L-BFGS
        iterations, or Adam steps).
    :param optimizer: the M-step optimiser, ``"lbfgs"`` (default; ``collapsed.em.LBFGSEngine``, strong-Wolfe
        line search, memory reset each M-step) or ``"adam"`` (``pyro.infer.SVI`` + ``pyro.optim.Adam``,
        warm-started across loops). Either way an M-step that would lower the objective is undone.
    :param lr: learning rate (``None``: 1 for L-BFGS, 0.05 for Adam).
    :param prune_tol: responsibilities below this are set to 0 (exact pruning; ``0`` disables).
    :param max_points: if set and ``N > max_points``, :meth:`fit` keeps ``max_points`` evenly spaced
        rows (trajectory data is highly redundant). Default ``None``: all points (faithful).
    :param rank_tol: Nyström low-rank path (``collapsed.lowrank``): inducing inputs are pivoted training inputs,
        chosen per factor where its precisions are, until the factor's Titsias trace term
        ``½ Σ_n w_n Δ_nn`` is at most ``rank_tol`` nats; the bound is then a lower bound of the exact one
        (Titsias), equal when the residual is zero. ``0``: always the exact dense path. A kernel that
        would need more than ``N/3`` pivots uses the dense path up to 4,096 points and ``N/3`` pivots
        beyond (a looser bound).
    :param max_rank: a rank budget: at most this many pivots per factor (``None``: as many as
        ``rank_tol`` needs, up to ``N/3``). Every point still enters the bound (Titsias's, a valid lower
        bound of the exact one), but past the budget the trace term ``½ Σ_n w_n Δ_nn`` can be large,
        and the M-step then favours hyperparameters (longer lengthscales) the pivots can represent.
    :param lowrank_min_points: use the dense (exact) path below this many points.
    :param restarts: fit this many times from different initial responsibilities (restart 0 uses ``seed``)
        and keep the fit with the highest bound (``restart_bounds`` lists each). The fits are sensitive to
        the initial q(Z) (``benchmarks/mhgp_fit_seeds.py``); ``1`` is the thesis's single fit.
    :param init: initial responsibilities, ``"kmeans"`` (default) or ``"random"`` (see ``settings.init_resp``).
    :param num_threads: torch intra-op threads while the model computes (``None``: 1, see
        ``hyper.default_threads``; the caller's setting is restored afterwards).
    :param lambda_fixed_point: before each M-step, try a safeguarded fixed-point step on Λ
        (``collapsed.em.lambda_fixed_point``; accepted only if the bound increases).
    :param select: how a prediction picks its component: ``"variance"`` (4.34, the least predictive
        variance), ``"local"`` (the largest mean responsibility ``r_nm`` over the ``select_k`` training
        points nearest to the query state) or ``"gated"`` ((4.34) among the components that hold at least
        ``select_min_resp`` of that local responsibility: a component is not chosen where it explains no
        data; the default, measured: with the cold start it succeeds on 12 of 12 fits of the two-route
        task of ``tests/mhgp/test_policy.py`` where (4.34) succeeds on 3, and it is best or
        tied on ``wall_complex``; README, "MHGP as a policy"). ``MHGP.thesis_defaults()`` keeps (4.34).
    :param select_k: neighbours of ``select="local"`` / ``"gated"``.
    :param continue_resp: where a continued fit (``fit(init_from=prev)``) starts the new rows' q(Z):
        ``"predictive"`` (default) each new group (or row) at its posterior under ``prev``'s predictive,
        ``r ∝ exp(E log π_m + Σ_n log N(a_n; μ*_m(s_n), σ²*_m(s_n)))`` ((4.31), (4.32)): a new demonstration
        starts in the component that already explains its way; ``"uniform"`` (before 2026-12-22) uniform, from
        which the first E-step put two new demonstrations of opposite ways into the same empty component on the
        table sweep, where EM kept them (:func:`~bdi_ppl.mhgp.starts.continue_from`).
    :param episode_gate: with one assignment per demonstration (``fit(groups=...)``), a policy episode is a new
        group whose one ``z*`` holds for the whole episode: before each action the policy restricts its choice
        to the components whose posterior given the episode so far, ``p(z* = m | s_{<t}, a_{<t}) ∝
        Π_τ N(a_τ; μ*_m(s_τ), σ²*_m(s_τ))`` ((4.31), (4.32) at the visited states, the actions it took), is at
        least ``select_min_resp``, and applies ``select`` among them (where the ``"gated"`` neighbourhood
        allows none of them, (4.34) among them alone). So an episode keeps to the way it started where two
        ways' states nearly coincide (the table sweep's "first gear pushed, second on the table" and "second
        gear pushed, first fallen"; README, "Table 4.4, table sweep"). The prior weights ``E_q[π]`` are left
        out: under C.2.1's β = 100 with per-demonstration counts they put ≈ 0.9 on the last stick, which
        would decide the first steps. The first action of an episode is ``select``'s alone; :meth:`predict`
        is per state and never gated by an episode. ``False`` (default): every action is chosen per state.
    :param select_min_resp: the local-responsibility share a component needs under ``select="gated"``.
    :param min_component_mass: components with ``Σ_n r_nm`` below this are never selected.
    :param init_lengthscales: also initialise user kernels' lengthscales (RBF-like kernels, or their
        ``ScaleKernel``) at ``|max S − min S|`` (C.2.1); the default kernels always are.
    :param lengthscale_init: the initial lengthscales are ``lengthscale_init · |max S − min S|`` (C.2.1: 1;
        Table C.2 varies it ×0.1 / ×1 / ×10), for the kernels that are initialised (see ``init_lengthscales``).
    :param mu0_init: the initial mean log-disturbance is ``μ0 = log(mu0_init · var(a*))`` (C.2.1: 0.01;
        Table C.2 varies it 0.001 / 0.01 / 0.1; g is a log-variance, so the factor scales the variance).
    :param warm_start: where EM starts from: ``False`` (default) the thesis's initialisation (C.2.1;
        "cold"), ``True`` a *warm* start from a uni-modal fit (:func:`~bdi_ppl.mhgp.starts.warm_init`), ``"best"``
        both, keeping the higher bound (``start_names`` / ``restart_bounds`` record each). When each helps, measured:
        :mod:`~bdi_ppl.mhgp.starts`. The chapter-4 registry uses ``True``. With
        ``num_components=1`` the warm start is the best of the model's own fits from ``warm_lengthscales``.
    :param warm_lengthscales: the warm start's uni-modal fit is run from each of these initial lengthscale
        factors (× ``lengthscale_init · |max S − min S|``) and the one with the highest bound is kept
        (``warm_bounds``; :func:`~bdi_ppl.mhgp.starts.unimodal_values`). The default
        ``(1,)`` is C.2.1's start alone. ``(1, 0.1)`` adds a tenth of it, from which the noise GP finds a
        demonstrator's signal-dependent noise where C.2.1's start leaves it flat (bound +1,300 nats on
        ``wall_complex`` demonstrations with κ = 0.4), but the mixture started from that fit keeps one
        component on the two-route check more often (5 of 12 fits succeed, against 8 of 12); README,
        "The noise GP stays flat".
    :param warm_max_points: the warm start's uni-modal fits use at most this many evenly spaced rows
        (``None``: all). They only set where the mixture's EM starts; the mixture then fits every point.
    :param progress: show a tqdm progress bar in :meth:`fit`.
    :param engine: what fits the model: ``None`` the collapsed engine (the settings above), or an engine object with
        ``fit(model, S, A, groups, init_from)``, e.g. :class:`~bdi_ppl.mhgp.svi.SVIEngine` (minibatches, any N).
    """

    def __init__(
        self,
        num_components: int = 5,
        heteroscedastic: bool = True,
        kernel: gpytorch.kernels.Kernel | Sequence[gpytorch.kernels.Kernel] | None = None,
        noise_kernel: gpytorch.kernels.Kernel | None = None,
        *,
        beta: float = 100.0,
        seed: int | None = 0,
        max_iter: int = 15,
        tol: float = 1e-4,
        e_tol: float = 1e-5,
        max_e_sweeps: int = 5,
        m_steps: int = 10,
        optimizer: str = "lbfgs",
        lr: float | None = None,
        prune_tol: float = DEFAULT_PRUNE_TOL,
        max_points: int | None = None,
        rank_tol: float = 1e-6,
        max_rank: int | None = None,
        lowrank_min_points: int = 256,
        restarts: int = 1,
        init: str = "kmeans",
        num_threads: int | None = None,
        lambda_fixed_point: bool = False,
        select: str = "gated",
        select_k: int = 16,
        select_min_resp: float = 0.1,
        episode_gate: bool = False,
        continue_resp: str = "predictive",
        min_component_mass: float = 1.0,
        init_lengthscales: bool = False,
        lengthscale_init: float = 1.0,
        mu0_init: float = 0.01,
        warm_start: bool | str = False,
        warm_lengthscales: Sequence[float] = (1.0,),
        warm_max_points: int | None = None,
        progress: bool = False,
        engine=None,
    ) -> None:
        with pyro.settings.context(module_local_params=True):  # no global param store
            self._init(num_components, heteroscedastic, kernel, noise_kernel, beta)
        self.seed = seed
        settings = fit_settings(
            max_iter=max_iter, tol=tol, e_tol=e_tol, max_e_sweeps=max_e_sweeps, m_steps=m_steps, optimizer=optimizer,
            lr=lr, prune_tol=prune_tol, max_points=max_points, rank_tol=rank_tol, max_rank=max_rank,
            lowrank_min_points=lowrank_min_points, restarts=restarts, init=init, num_threads=num_threads,
            lambda_fixed_point=lambda_fixed_point, select=select, select_k=select_k, select_min_resp=select_min_resp,
            episode_gate=episode_gate, continue_resp=continue_resp,
            min_component_mass=min_component_mass, init_lengthscales=init_lengthscales,
            lengthscale_init=lengthscale_init, mu0_init=mu0_init, warm_start=warm_start,
            warm_lengthscales=warm_lengthscales, warm_max_points=warm_max_points, progress=progress)
        for name, value in settings.items():
            setattr(self, name, value)
        if engine is not None and not callable(getattr(engine, "fit", None)):
            raise TypeError(f"engine must be None or an object with a fit method (e.g. SVIEngine()); got {engine!r}")
        self.engine = engine
        self.state_: MHGPState | None = None  # the fitted state (data and factors), made by setup / fit
        self._predictor: MHGPPredictor | None = None  # cached predictive factors of the current state

    unit_rbf = staticmethod(unit_rbf)

    @classmethod
    def thesis_defaults(cls, **overrides) -> MHGP:
        """The thesis's configuration (C.2.1, section 4.3.2): a unit-variance RBF for every GP
        (lengthscales initialised at ``|max S − min S|``), ``β = 100``, ``λ_n = ½``,
        ``μ0 = log(0.01·var(a*))``, all points, one fit from the thesis's initialisation (no warm start),
        selection (4.34). ``overrides`` go to the constructor (e.g. ``num_components``, ``seed``).

        >>> m = MHGP.thesis_defaults(num_components=3)
        >>> m.select, m.max_points, type(m.kernel_f[0]).__name__
        ('variance', None, 'PyroRBFKernel')
        """
        kw = dict(kernel=cls.unit_rbf(), noise_kernel=cls.unit_rbf(), beta=100.0, max_points=None,
                  restarts=1, select="variance", init_lengthscales=True, warm_start=False)
        kw.update(overrides)
        return cls(**kw)

    def _init(self, num_components, heteroscedastic, kernel, noise_kernel, beta) -> None:
        super().__init__()
        M = check_int("num_components", num_components, 1)
        check_number("beta", beta, low=0.0, low_open=True)
        self.num_components = M
        self.heteroscedastic = check_bool("heteroscedastic", heteroscedastic)
        kernels = component_kernels(kernel, M)
        self._default_f = kernel is None
        self._default_g = noise_kernel is None
        kf = torch.nn.ModuleList([k.double() for k in kernels])
        kg = (default_kernel() if noise_kernel is None else noise_kernel).double()
        to_pyro_module_(kf)
        to_pyro_module_(kg)
        self.kernel_f = kf
        self.kernel_g = kg
        self.beta = PyroParam(torch.tensor(float(beta), dtype=DT), constraints.positive)
        self.mu0 = PyroParam(torch.zeros(1, dtype=DT))
        self.Lambda = PyroParam(torch.full((1, 1), 0.5, dtype=DT), constraints.positive)
        self.noise = PyroParam(torch.ones(1, dtype=DT), constraints.positive)


    # ------------------------------------------------------------------ the generative program (Pyro)
    def model(self) -> None:
        """The generative program (4.14)–(4.19) (:func:`~bdi_ppl.mhgp.program.generative_program`)."""
        generative_program(self)

    def guide(self) -> None:
        """The variational family at the current factors (:func:`~bdi_ppl.mhgp.program.guide_program`)."""
        guide_program(self)

    hyper_guide = hyper_guide  # the MAP (AutoDelta) guide of the PyroSample hyperparameters, or None

    # ------------------------------------------------------------------ fitting
    def setup(self, S: np.ndarray, A: np.ndarray, groups: np.ndarray | None = None) -> MHGP:
        """Validate and store the data (``state_``) and initialise all factors and hyperparameters (C.2.1), without
        optimising (:func:`~bdi_ppl.mhgp.initialise.setup`). :meth:`fit` calls this."""
        return setup(self, S, A, groups)

    def fit(self, S: np.ndarray, A: np.ndarray, seed: int | None = None,
            groups: np.ndarray | None = None, init_from: MHGP | None = None) -> MHGP:
        """Algorithm 4's inner loops (the collapsed engine, :func:`~bdi_ppl.mhgp.collapsed.em.run_em`): closed-form
        sweeps to convergence (E-step), then ``m_steps`` gradient iterations of
        :class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO` on Ω' (M-step, L-BFGS by default, or Adam via
        ``pyro.infer.SVI``), until the bound's relative change is below ``tol`` or ``max_iter`` loops.

        :param S: ``[N, Q]`` states.
        :param A: ``[N, D]`` expert actions.
        :param seed: overrides the constructor's ``seed``.
        :param groups: ``None`` (the thesis's (4.16): one assignment ``z_n`` per point) or ``[N]`` integer
            labels, e.g. ``Demonstrations.episode``: one assignment per group, so that every point of a
            demonstration belongs to the same component (the demonstrator chose one mode for the whole
            demonstration). The spread *within* a component is then the noise's to explain, not the
            assignments' (README, "One assignment per demonstration"). Each group's rows must be in their path order
            (they are, in ``Demonstrations``) for the k-means start to compare paths.
        :param init_from: ``None``, or a fitted MHGP whose data are the first rows of ``S`` (the previous
            iteration's fit in Algorithm 4): EM then starts from it (:func:`~bdi_ppl.mhgp.starts.continue_from`)
            instead of from ``warm_start`` / ``restarts``; the same objective, another start.
        :returns: ``self``, with its fitted state in ``state_``.

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 40)[:, None]
        >>> m = MHGP(num_components=2, max_iter=5).fit(S, np.sin(S))
        >>> m.predict(S[:3]).action.shape, m.state_.r.shape
        ((3, 1), torch.Size([40, 2]))
        """
        if seed is not None:
            self.seed = seed
        if self.engine is not None:
            return self.engine.fit(self, S, A, groups=groups, init_from=init_from)
        self.setup(S, A, groups)
        todo = starts(self) if init_from is None else [("continued", lambda: continue_from(self, init_from))]
        run_em(self, todo)
        self._predictor = None
        return self

    def elbo(self) -> float:
        """The analytic bound :math:`\\mathcal L(q, \\Omega')` (B.15, generalised to ``D``) at the current
        variational factors and hyperparameters (excluding hyperparameter log priors).

        >>> import numpy as np
        >>> S = np.linspace(0, 3, 15)[:, None]
        >>> m = MHGP(num_components=2, seed=0, max_iter=3).fit(S, np.cos(S))
        >>> isinstance(m.elbo(), float)
        True
        """
        if self.state_ is not None and self.state_.sparse is not None:
            return full_bound(self)
        with torch.no_grad(), hyper_values(self):
            return float(model_bound(self).total)

    exact = exact  # a context: the exact dense algebra inside (bdi_ppl.mhgp.collapsed.grams.exact)
    ranks = property(ranks, doc="Nyström ranks in use: ``{'f': [r_m or None (dense)], 'g': r or None}``.")

    # ------------------------------------------------------------------ posterior and prediction
    def posterior(self, full_cov: bool = False) -> MHGPPosterior:
        """The variational posterior as a record of numpy arrays (see :class:`~bdi_ppl.mhgp.posterior.MHGPPosterior`).

        >>> import numpy as np
        >>> S = np.linspace(0, 3, 12)[:, None]
        >>> post = MHGP(num_components=3, seed=0, max_iter=2).fit(S, np.sin(S)).posterior()
        >>> post.resp.shape, post.f_mean.shape, post.g_var.shape
        ((12, 3), (3, 12, 1), (12, 1))
        """
        self._check_fitted()
        sparse = self.state_.sparse is not None
        with torch.no_grad(), hyper_values(self):
            t = sparse_posterior_tensors(self, full_cov) if sparse else posterior_tensors(self, full_cov)
        return MHGPPosterior.from_tensors(t)

    def predictor(self) -> MHGPPredictor:
        """Cached factors for prediction (built once per fit)."""
        self._check_fitted()
        if self._predictor is None:
            with torch.no_grad(), hyper_values(self):
                sparse = self.state_.sparse is not None
                self._predictor = sparse_predictor(self) if sparse else MHGPPredictor.build(self)
        return self._predictor

    def predict(self, S_new: np.ndarray) -> MHGPPrediction:
        """Predictive distribution (4.27)–(4.34) at ``S_new [N*, Q]`` (:class:`~bdi_ppl.mhgp.predict.MHGPPrediction`).

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 30)[:, None]
        >>> p = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S)).predict(np.array([[0.5]]))
        >>> p.mean.shape, p.var.shape, p.selected.shape, p.disturbance.shape
        ((2, 1, 1), (2, 1, 1), (1,), (1, 1))
        """
        return self.predictor().predict(S_new)

    def as_policy(self) -> MHGPPolicy:
        """A :class:`~bdi_ppl.protocols.Policy` and :class:`~bdi_ppl.protocols.DisturbanceModel` view on
        the fitted model (numpy on cached factors).

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 30)[:, None]
        >>> pol = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S)).as_policy()
        >>> pol.act(np.array([0.5])).shape, pol.variance(S[:4]).shape
        ((1,), (4, 1))
        """
        return MHGPPolicy(self.predictor())

    def to_inference_data(self, num_samples: int = 100, chains: int = 4, seed: int | None = None,
                          points: np.ndarray | None = None, **kwargs):
        """An ``arviz.InferenceData`` of ``chains`` × ``num_samples`` draws from the variational posterior
        (posterior with ``pi``, ``v``, ``f``, ``g``, ``z``, hyperparameters and, at ``points [P, Q]``,
        ``f_new``, ``g_new``; sample_stats, log_likelihood, posterior_predictive, observed_data,
        constant_data, prior, prior_predictive); ``seed`` defaults to the model's. See
        :func:`bdi_ppl.mhgp.diagnostics.arviz.to_inference_data` (``kwargs``: ``store_f``,
        ``max_prior_points``)."""
        from bdi_ppl.mhgp.diagnostics.arviz import to_inference_data  # ArviZ is slow to import

        return to_inference_data(self, num_samples=num_samples, chains=chains,
                                 seed=self.seed if seed is None else seed, points=points, **kwargs)

    # ------------------------------------------------------------------ keeping a fitted model (versioned)
    save = save_mhgp  # save(path) -> path (bdi_ppl.mhgp.saving says what is stored)
    load = classmethod(load_mhgp)  # load(path, model=None): model built like the saved one for a custom kernel / prior

    # ------------------------------------------------------------------ the fitted state, attribute by attribute
    def _check_fitted(self) -> None:
        if self.state_ is None:
            raise RuntimeError("MHGP has no data: call fit(S, A) (or setup(S, A)) first")

    r = state_view("r", doc="``[N, M]`` responsibilities of q(Z) (B.6).")
    beta_a = state_view("beta_a", doc="``[M-1]`` first Beta parameters of q(v) (B.1).")
    beta_b = state_view("beta_b", doc="``[M-1]`` second Beta parameters of q(v) (B.1).")
    history = state_view("history", list, doc="The bound after each loop's E-step of the last fit.")
    n_iter = state_view("n_iter", int, doc="Loops of the last fit.")
    start_names = state_view("start_names", list, doc="The starts the last fit compared (``cold0``, ``warm0``, ...).")
    restart_bounds = state_view("restart_bounds", list, doc="Each start's final bound (with more than one start).")
    warm_bounds = state_view("warm_bounds", dict, doc="The warm start's uni-modal bounds per lengthscale factor.")
    num_groups = property(lambda self: None if self.state_ is None else self.state_.num_groups,
                          doc="Assignment groups of the fitted data (``None``: one assignment per point, (4.16)).")
    # the data and the pivots under their earlier private names, and the functions of the model that tests and
    # benchmarks call as methods (each is a function of the model elsewhere in this package)
    _S, _A = state_view("S"), state_view("A")
    _groups, _z_weights = state_view("groups"), state_view("z_weights")
    _piv_f, _piv_g, _uni_cache = state_view("piv_f"), state_view("piv_g"), state_view("unimodal")
    _hyper_values = hyper_values
    _bound = model_bound
    _grams_f, _gram_f, _gram_g, _qg = grams_f, gram_f, gram_g, qg
    _posterior_tensors = posterior_tensors
    _init_hyperparameters, _init_factors = init_hyperparameters, init_factors
    refresh_pivots = refresh_pivots
    warm_init, continue_from, prefix_mismatch = warm_init, continue_from, prefix_mismatch
    starts = starts  # the starts a fresh fit compares (bdi_ppl.mhgp.starts.starts)
