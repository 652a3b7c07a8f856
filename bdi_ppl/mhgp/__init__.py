r"""``bdi_ppl.mhgp``: MHGP, a truncated stick-breaking mixture of GPs with a log-GP heteroscedastic disturbance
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
:mod:`~bdi_ppl.mhgp.starts`). ``MHGP.thesis_defaults()`` is the thesis's configuration
(C.2.1: unit-variance RBF, one cold start, selection (4.34)); in the method registry ``thesis_config=True``.

A different GPyTorch kernel per component: ``MHGP(2, kernel=[MaternKernel(), RBFKernel()])``.

Computation: from 256 points on, every kernel's Gram is split by a Nyström factor on pivoted training
inputs placed where that factor's precisions are (:mod:`bdi_ppl.mhgp.collapsed.lowrank`; Titsias's variational
family, so the bound is a lower bound of the exact one, within 1e-6 to 1e-5 nats on the benchmark data;
``max_rank`` sets a rank budget, ``rank_tol=0`` the exact dense path), and the M-step is L-BFGS on
:class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO` (``optimizer="adam"`` for Pyro SVI with Adam). ``m.ranks`` reports the
ranks in use.

The house (composition, no mixins): this class holds the priors, the kernels, the settings and the generative program
(:mod:`~bdi_ppl.mhgp.program`); :meth:`fit` hands the data to :func:`~bdi_ppl.mhgp.initialise.setup` (C.2.1), which
makes the fitted state ``state_`` (:class:`~bdi_ppl.mhgp.state.MHGPState`), and to the collapsed engine
:func:`~bdi_ppl.mhgp.collapsed.em.run_em` with the starts of :mod:`~bdi_ppl.mhgp.starts`; prediction is
:class:`~bdi_ppl.mhgp.predict.MHGPPredictor` and :class:`~bdi_ppl.mhgp.policy.MHGPPolicy`; diagnostics are in
:mod:`bdi_ppl.mhgp.diagnostics`.

Files: :mod:`~bdi_ppl.mhgp.model` (the class), :mod:`~bdi_ppl.mhgp.kernels`, :mod:`~bdi_ppl.mhgp.settings` (checks),
:mod:`~bdi_ppl.mhgp.state`, :mod:`~bdi_ppl.mhgp.initialise` (C.2.1), :mod:`~bdi_ppl.mhgp.hyper` (priors' MAP values),
:mod:`~bdi_ppl.mhgp.program` (``model`` / ``guide``), :mod:`~bdi_ppl.mhgp.starts`, :mod:`~bdi_ppl.mhgp.posterior`,
:mod:`~bdi_ppl.mhgp.predict`, :mod:`~bdi_ppl.mhgp.policy`; the engine in :mod:`bdi_ppl.mhgp.collapsed` (``linalg``,
``terms``, ``lowrank``, ``grams``, ``cavi``, ``bound``, ``em``); :mod:`bdi_ppl.mhgp.diagnostics` (``arviz``,
``prior``, ``nuts``, ``nuts_problem``, ``compare``, ``sbc``, ``reloo``).
"""

from __future__ import annotations

from bdi_ppl.mhgp.collapsed.bound import ThesisELBO
from bdi_ppl.mhgp.model import MHGP
from bdi_ppl.mhgp.policy import MHGPPolicy
from bdi_ppl.mhgp.posterior import MHGPPosterior
from bdi_ppl.mhgp.predict import MHGPPrediction, MHGPPredictor
from bdi_ppl.mhgp.state import MHGPState

__all__ = ["MHGP", "ThesisELBO", "MHGPState", "MHGPPosterior", "MHGPPrediction", "MHGPPredictor", "MHGPPolicy"]
