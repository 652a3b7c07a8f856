r"""MHGP: a truncated stick-breaking mixture of GPs with a log-GP heteroscedastic disturbance
(thesis section 4.3.2, Appendix B), as a Pyro/GPyTorch generative model.

.. math::

    v_m \sim \mathrm{Beta}(1, \beta)\ (m < M),\quad v_M = 1,\quad
    \pi_m = v_m\textstyle\prod_{j<m}(1 - v_j)                         \quad (4.15, 4.16)

    f^{(m,d)} \sim \mathcal{GP}(0, k_f^{(m)}),\qquad
    g_d \sim \mathcal{GP}(\mu_{0d}, k_g)                               \quad (4.14, 4.17)

    z_n \sim \mathrm{Cat}(\boldsymbol\pi),\qquad
    a_{nd} \sim \mathcal N\big(f^{(z_n,d)}(\mathbf s_n), e^{g_d(\mathbf s_n)}\big)  \quad (4.18)

One assignment ``z_n`` per point, shared across the ``D`` action dimensions (a component is a whole
way of acting). Ablations of Table 4.3 are configurations: ``num_components=1`` is the uni-modal GP,
``heteroscedastic=False`` replaces ``g`` by one learned constant noise per dimension (UGP = 1 + homo,
UHGP = 1 + hetero, MGP = M + homo, MHGP = M + hetero).

Initialisation (C.2.1): ``β = 100``, ``λ_n = ½``, RBF lengthscales ``|max(S) − min(S)|``, and
``μ0 = log(0.01 · var(a*))`` per dimension — the thesis says "μ0 = var(a*) × 0.01"; since ``g`` is a
*log*-variance, the log of that variance is what is meant. Default kernels are
``ScaleKernel(RBFKernel)`` (outputscale initialised to ``var(a*)`` for ``f`` and ``1`` for ``g``;
pass ``kernel=gpytorch.kernels.RBFKernel()`` for the thesis's unit-variance RBF). Raw kernel
parameters of the default kernels use an ``exp`` constraint, so ``raw_lengthscale`` is
``log lengthscale``.

Priors are attributes (Pyro style): after construction, e.g.

>>> import numpy as np, torch, pyro.distributions as dist, gpytorch
>>> from pyro.nn import PyroSample
>>> rng = np.random.default_rng(0)
>>> S = rng.uniform(0, 6, (60, 1)); A = np.sin(S) + 0.05 * rng.normal(size=S.shape)
>>> m = MHGP(num_components=2, seed=0, max_iter=5)
>>> m.beta = PyroSample(dist.Gamma(torch.tensor(2.0, dtype=torch.float64), 0.1))
>>> m.kernel_f[0].base_kernel.raw_lengthscale = PyroSample(       # LogNormal on the lengthscale
...     dist.Normal(torch.zeros(1, 1, dtype=torch.float64), 0.3).to_event(2))
>>> m = m.fit(S, A)
>>> pred = m.predict(np.array([[1.0], [2.0]]))
>>> pred.action.shape, pred.mean.shape
((2, 1), (2, 2, 1))

Starts: EM starts from the thesis's initialisation, or from a uni-modal fit (``warm_start``, see
:mod:`~bdi_ppl.models.mixture_gp_starts`). ``MHGP.thesis_defaults()`` is the thesis's configuration
(C.2.1: unit-variance RBF, one cold start, selection (4.34)); in the method registry ``thesis_config=True``.

A different GPyTorch kernel per component: ``MHGP(2, kernel=[MaternKernel(), RBFKernel()])``.

Computation: from 256 points on, every kernel's Gram is split by a Nyström factor on pivoted training
inputs placed where that factor's precisions are (``bdi_ppl.inference.mhgp_lowrank``; Titsias's variational
family, so the bound is a lower bound of the exact one, within 1e-6 to 1e-5 nats on the benchmark data;
``max_rank`` sets a rank budget, ``rank_tol=0`` the exact dense path), and the M-step is L-BFGS on
:class:`~bdi_ppl.inference.ThesisELBO` (``optimizer="adam"`` for Pyro SVI with Adam). ``m.ranks`` reports the
ranks in use.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import gpytorch
import numpy as np
import pyro
import torch
from pyro.nn.module import PyroModule, PyroParam, to_pyro_module_
from torch.distributions import constraints

from bdi_ppl.inference.mhgp_cavi import DEFAULT_PRUNE_TOL
from bdi_ppl.inference.mhgp_em import default_threads
from bdi_ppl.inference.thesis_elbo import BoundValue, collapsed_bound
from bdi_ppl.models.mixture_gp_algebra import _DT, MHGPAlgebra, _local
from bdi_ppl.models.mixture_gp_init import fit_settings
from bdi_ppl.models.mixture_gp_predict import MHGPPosterior, MHGPPrediction, MHGPPredictor
from bdi_ppl.models.mixture_gp_program import MHGPProgram
from bdi_ppl.models.mixture_gp_setup import MHGPSetup
from bdi_ppl.models.mixture_gp_starts import MHGPStarts

__all__ = ["MHGP"]


def _exp_positive() -> gpytorch.constraints.Positive:
    return gpytorch.constraints.Positive(transform=torch.exp, inv_transform=torch.log)


def _default_kernel() -> gpytorch.kernels.Kernel:
    return gpytorch.kernels.ScaleKernel(
        gpytorch.kernels.RBFKernel(lengthscale_constraint=_exp_positive()),
        outputscale_constraint=_exp_positive(),
    )


class MHGP(MHGPSetup, MHGPAlgebra, MHGPStarts, MHGPProgram, PyroModule):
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
    :param m_steps: gradient iterations on :class:`~bdi_ppl.inference.ThesisELBO` per M-step (L-BFGS
        iterations, or Adam steps).
    :param optimizer: the M-step optimiser, ``"lbfgs"`` (default; ``mhgp_em.LBFGSEngine``, strong-Wolfe
        line search, memory reset each M-step) or ``"adam"`` (``pyro.infer.SVI`` + ``pyro.optim.Adam``,
        warm-started across loops). Either way an M-step that would lower the objective is undone.
    :param lr: learning rate (``None``: 1 for L-BFGS, 0.05 for Adam).
    :param prune_tol: responsibilities below this are set to 0 (exact pruning; ``0`` disables).
    :param max_points: if set and ``N > max_points``, :meth:`fit` keeps ``max_points`` evenly spaced
        rows (trajectory data is highly redundant). Default ``None``: all points (faithful).
    :param rank_tol: Nyström low-rank path (``mhgp_lowrank``): inducing inputs are pivoted training inputs,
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
    :param init: initial responsibilities, ``"kmeans"`` (default) or ``"random"`` (see ``mixture_gp_init.init_resp``).
    :param num_threads: torch intra-op threads while the model computes (``None``: 1, see
        ``mhgp_em.default_threads``; the caller's setting is restored afterwards).
    :param lambda_fixed_point: before each M-step, try a safeguarded fixed-point step on Λ
        (``mhgp_em.lambda_fixed_point``; accepted only if the bound increases).
    :param select: how a prediction picks its component: ``"variance"`` (4.34, the least predictive
        variance), ``"local"`` (the largest mean responsibility ``r_nm`` over the ``select_k`` training
        points nearest to the query state) or ``"gated"`` ((4.34) among the components that hold at least
        ``select_min_resp`` of that local responsibility: a component is not chosen where it explains no
        data; the default, measured: with the cold start it succeeds on 12 of 12 fits of the two-route
        task of ``tests/models/test_mixture_gp_policy.py`` where (4.34) succeeds on 3, and it is best or
        tied on ``wall_complex``; README, "MHGP as a policy"). ``MHGP.thesis_defaults()`` keeps (4.34).
    :param select_k: neighbours of ``select="local"`` / ``"gated"``.
    :param continue_resp: where a continued fit (``fit(init_from=prev)``) starts the new rows' q(Z):
        ``"predictive"`` (default) each new group (or row) at its posterior under ``prev``'s predictive,
        ``r ∝ exp(E log π_m + Σ_n log N(a_n; μ*_m(s_n), σ²*_m(s_n)))`` ((4.31), (4.32)): a new demonstration
        starts in the component that already explains its way; ``"uniform"`` (before 2026-12-22) uniform, from
        which the first E-step put two new demonstrations of opposite ways into the same empty component on the
        table sweep, where EM kept them (:meth:`continue_from`).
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
        "cold"), ``True`` a *warm* start from a uni-modal fit (:meth:`warm_init`), ``"best"`` both, keeping
        the higher bound (``start_names`` / ``restart_bounds`` record each). When each helps, measured:
        :mod:`~bdi_ppl.models.mixture_gp_starts`. The chapter-4 registry uses ``True``. With
        ``num_components=1`` the warm start is the best of the model's own fits from ``warm_lengthscales``.
    :param warm_lengthscales: the warm start's uni-modal fit is run from each of these initial lengthscale
        factors (× ``lengthscale_init · |max S − min S|``) and the one with the highest bound is kept
        (``warm_bounds``; :meth:`~bdi_ppl.models.mixture_gp_starts.MHGPStarts._unimodal_values`). The default
        ``(1,)`` is C.2.1's start alone. ``(1, 0.1)`` adds a tenth of it, from which the noise GP finds a
        demonstrator's signal-dependent noise where C.2.1's start leaves it flat (bound +1,300 nats on
        ``wall_complex`` demonstrations with κ = 0.4), but the mixture started from that fit keeps one
        component on the two-route check more often (5 of 12 fits succeed, against 8 of 12); README,
        "The noise GP stays flat".
    :param warm_max_points: the warm start's uni-modal fits use at most this many evenly spaced rows
        (``None``: all). They only set where the mixture's EM starts; the mixture then fits every point.
    :param progress: show a tqdm progress bar in :meth:`fit`.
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
        self.restart_bounds: list[float] = []
        self.start_names: list[str] = []
        self.n_iter = 0
        self._piv_f: list[torch.Tensor | None] | None = None
        self._piv_g: torch.Tensor | None = None
        self.warm_bounds: dict[float, float] = {}
        self._uni_cache: dict | None = None
        self._S: torch.Tensor | None = None
        self._A: torch.Tensor | None = None
        self._groups: torch.Tensor | None = None  # [N] group labels (one assignment per group), or None
        self._z_weights: torch.Tensor | None = None  # [N] 1/|group|, or None
        self._predictor: MHGPPredictor | None = None
        self.history: list[float] = []

    @staticmethod
    def unit_rbf() -> gpytorch.kernels.Kernel:
        """The thesis's kernel (C.2.1): a unit-variance RBF, ``k(x, y) = exp(−‖x − y‖² / (2ω²))``
        (``raw_lengthscale`` is ``log ω``)."""
        return gpytorch.kernels.RBFKernel(lengthscale_constraint=_exp_positive())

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
        if not isinstance(num_components, (int, np.integer)) or num_components < 1:
            raise ValueError(f"num_components must be an integer >= 1; got {num_components!r}")
        if beta <= 0:
            raise ValueError(f"beta must be positive; got {beta}")
        M = int(num_components)
        self.num_components = M
        self.heteroscedastic = bool(heteroscedastic)
        if kernel is None:
            kernels = [_default_kernel() for _ in range(M)]
        elif isinstance(kernel, gpytorch.kernels.Kernel):
            kernels = [copy.deepcopy(kernel) for _ in range(M)]
        else:
            kernels = list(kernel)
            if len(kernels) != M or not all(isinstance(k, gpytorch.kernels.Kernel) for k in kernels):
                raise ValueError(f"kernel must be a GPyTorch kernel or a sequence of {M} of them")
        self._default_f = kernel is None
        self._default_g = noise_kernel is None
        kf = torch.nn.ModuleList([k.double() for k in kernels])
        kg = (_default_kernel() if noise_kernel is None else noise_kernel).double()
        to_pyro_module_(kf)
        to_pyro_module_(kg)
        self.kernel_f = kf
        self.kernel_g = kg
        self.beta = PyroParam(torch.tensor(float(beta), dtype=_DT), constraints.positive)
        self.mu0 = PyroParam(torch.zeros(1, dtype=_DT))
        self.Lambda = PyroParam(torch.full((1, 1), 0.5, dtype=_DT), constraints.positive)
        self.noise = PyroParam(torch.ones(1, dtype=_DT), constraints.positive)

    def _threads(self) -> int | None:
        if self.num_threads is not None:
            return self.num_threads
        return None if self._S is None else default_threads(self._S.shape[0])

    @_local
    def _bound(self) -> BoundValue:
        """The bound at the current factors, differentiable in the hyperparameters."""
        self._check_fitted()
        grams = self._grams_f(support_only=torch.is_grad_enabled())  # the M-step: O(support · r²) per component
        return collapsed_bound(grams, self._A, self.r, self.beta_a, self.beta_b, self._qg(), self.beta,
                               z_weights=self._z_weights)

    def elbo(self) -> float:
        """The analytic bound :math:`\\mathcal L(q, \\Omega')` (B.15, generalised to ``D``) at the current
        variational factors and hyperparameters (excluding hyperparameter log priors).

        >>> import numpy as np
        >>> S = np.linspace(0, 3, 15)[:, None]
        >>> m = MHGP(num_components=2, seed=0, max_iter=3).fit(S, np.cos(S))
        >>> isinstance(m.elbo(), float)
        True
        """
        with torch.no_grad(), self._hyper_values():
            return float(self._bound().total)

    # ------------------------------------------------------------------ posterior, fit, prediction
    def _posterior_tensors(self, full_cov: bool = False) -> dict:
        from bdi_ppl.models.mixture_gp_predict import posterior_tensors

        return posterior_tensors(self, full_cov)

    def posterior(self, full_cov: bool = False) -> MHGPPosterior:
        """The variational posterior as a record of numpy arrays (see :class:`MHGPPosterior`).

        >>> import numpy as np
        >>> S = np.linspace(0, 3, 12)[:, None]
        >>> post = MHGP(num_components=3, seed=0, max_iter=2).fit(S, np.sin(S)).posterior()
        >>> post.resp.shape, post.f_mean.shape, post.g_var.shape
        ((12, 3), (3, 12, 1), (12, 1))
        """
        with torch.no_grad(), self._hyper_values():
            t = self._posterior_tensors(full_cov)
        return MHGPPosterior.from_tensors(t)

    def fit(self, S: np.ndarray, A: np.ndarray, seed: int | None = None,
            groups: np.ndarray | None = None, init_from: MHGP | None = None) -> MHGP:
        """Algorithm 4's inner loops: closed-form sweeps to convergence (E-step), then ``m_steps``
        gradient iterations of :class:`~bdi_ppl.inference.ThesisELBO` on Ω' (M-step, L-BFGS by default,
        or Adam via ``pyro.infer.SVI``), until the bound's relative change is below ``tol`` or ``max_iter`` loops.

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
            iteration's fit in Algorithm 4): EM then starts from it (:meth:`continue_from`) instead of from
            ``warm_start`` / ``restarts``; the same objective, another start.

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 40)[:, None]
        >>> m = MHGP(num_components=2, max_iter=5).fit(S, np.sin(S))
        >>> m.predict(S[:3]).action.shape
        (3, 1)
        """
        from bdi_ppl.inference.mhgp_em import run_em

        if seed is not None:
            self.seed = seed
        self.setup(S, A, groups)
        run_em(self, None if init_from is None else [("continued", lambda: self.continue_from(init_from))])
        self._predictor = None
        return self

    def predictor(self) -> MHGPPredictor:
        """Cached factors for prediction (built once per fit)."""
        self._check_fitted()
        if self._predictor is None:
            with torch.no_grad(), self._hyper_values():
                self._predictor = MHGPPredictor.build(self)
        return self._predictor

    def predict(self, S_new: np.ndarray) -> MHGPPrediction:
        """Predictive distribution (4.27)–(4.34) at ``S_new [N*, Q]`` (see :class:`MHGPPrediction`).

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 30)[:, None]
        >>> p = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S)).predict(np.array([[0.5]]))
        >>> p.mean.shape, p.var.shape, p.selected.shape, p.disturbance.shape
        ((2, 1, 1), (2, 1, 1), (1,), (1, 1))
        """
        return self.predictor().predict(S_new)

    def as_policy(self):
        """A :class:`~bdi_ppl.protocols.Policy` and :class:`~bdi_ppl.protocols.DisturbanceModel` view on
        the fitted model (numpy on cached factors).

        >>> import numpy as np
        >>> S = np.linspace(0, 6, 30)[:, None]
        >>> pol = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S)).as_policy()
        >>> pol.act(np.array([0.5])).shape, pol.variance(S[:4]).shape
        ((1,), (4, 1))
        """
        from bdi_ppl.models.mixture_gp_predict import MHGPPolicy

        return MHGPPolicy(self.predictor())

    def to_inference_data(self, num_samples: int = 100, chains: int = 4, seed: int | None = None,
                          points: np.ndarray | None = None, **kwargs):
        """An ``arviz.InferenceData`` of ``chains`` × ``num_samples`` draws from the variational posterior
        (posterior with ``pi``, ``v``, ``f``, ``g``, ``z``, hyperparameters and, at ``points [P, Q]``,
        ``f_new``, ``g_new``; sample_stats, log_likelihood, posterior_predictive, observed_data,
        constant_data, prior, prior_predictive); ``seed`` defaults to the model's. See
        :func:`bdi_ppl.inference.mhgp_arviz.to_inference_data` (``kwargs``: ``store_f``,
        ``max_prior_points``)."""
        from bdi_ppl.inference.mhgp_arviz import to_inference_data

        return to_inference_data(self, num_samples=num_samples, chains=chains,
                                 seed=self.seed if seed is None else seed, points=points, **kwargs)
