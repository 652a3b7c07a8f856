r"""The analytic MHGP lower bound (B.15)–(B.17), generalised to ``D`` action dimensions: :func:`collapsed_bound` of
tensors, :func:`model_bound` of a model at its current factors, and :class:`ThesisELBO`, its Pyro SVI loss (also
``bdi_ppl.mhgp.ThesisELBO``).

.. math::

    \mathcal L(q, \Omega') = \sum_{m,d}\mathcal L_f^{(m,d)}
      + \sum_{n,d}\big(-\tfrac12\log 2\pi - \tfrac12\mu_{gnd}\big)
      + \mathbb E_q\log p(\mathbf Z|\mathbf v) + \mathrm H[q(\mathbf Z)]
      - \sum_{m<M}\mathrm{KL}(q(v_m)\|\mathrm{Beta}(1,\beta))
      - \sum_d\mathrm{KL}(q(\mathbf g_d)\|p(\mathbf g_d))

(see :mod:`bdi_ppl.mhgp.collapsed.terms` for each term). The Beta KL is *subtracted*, the last stick
is fixed to ``v_M = 1`` and the ``−½ log|B|`` term of the collapsed GP factor is kept (folded into the
stable Cholesky form) — three places where public implementations of this model go wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pyro
import pyro.poutine as poutine
import torch
from pyro.infer import ELBO

from bdi_ppl.mhgp.collapsed.grams import grams_f, qg
from bdi_ppl.mhgp.collapsed.lowrank import Nystrom, lowrank_f_factor
from bdi_ppl.mhgp.collapsed.terms import (
    LOG_2PI,
    QG,
    FFactor,
    expected_log_pi,
    f_factor,
    kl_beta,
    z_terms,
)
from bdi_ppl.mhgp.hyper import hyper_guide, local

__all__ = ["BoundValue", "collapsed_bound", "component_factor", "model_bound", "ThesisELBO"]


@dataclass
class BoundValue:
    """The bound and its parts (all scalar tensors) plus the component factors it used."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    factors: list[FFactor] = field(default_factory=list)


def component_factor(gram, A: torch.Tensor, b_m: torch.Tensor, fast: bool = True):
    """Component ``m``'s optimal q(f) and GP term: dense (``gram`` a ``[N, N]`` tensor,
    :func:`~bdi_ppl.mhgp.collapsed.terms.f_factor`) or low-rank (``gram`` a
    :class:`~bdi_ppl.mhgp.collapsed.lowrank.Nystrom`, :func:`~bdi_ppl.mhgp.collapsed.lowrank.lowrank_f_factor`)."""
    if isinstance(gram, Nystrom):
        return lowrank_f_factor(gram, A, b_m)
    return f_factor(gram, A, b_m, fast=fast)


def collapsed_bound(
    Kf,
    A: torch.Tensor,
    r: torch.Tensor,
    beta_a: torch.Tensor,
    beta_b: torch.Tensor,
    qg: QG,
    beta: torch.Tensor,
    fast: bool = True,
    z_weights: torch.Tensor | None = None,
) -> BoundValue:
    r"""The bound with :math:`q(\mathbf f)` at its optimum for the given ``r`` and :math:`q(\mathbf g)`.

    :param Kf: ``[M, N, N]`` prior Gram matrices :math:`\mathbf K_f^{(m)}` (jitter included), or a
        sequence of ``M`` per-component Grams, each a ``[N, N]`` tensor or a low-rank
        :class:`~bdi_ppl.mhgp.collapsed.lowrank.Nystrom` split (see :func:`component_factor`).
    :param A: ``[N, D]`` actions :math:`\mathbf a^*`.
    :param r: ``[N, M]`` responsibilities (rows sum to one; exact zeros are pruned exactly).
    :param beta_a: ``[M-1]`` :math:`a_m` of :math:`q(v_m)`.
    :param beta_b: ``[M-1]`` :math:`b_m` of :math:`q(v_m)`.
    :param qg: moments and KL of :math:`q(\mathbf g)` (or the homoscedastic constant).
    :param beta: scalar stick-breaking concentration :math:`\beta`.
    :param fast: hand-written backward passes for the factors (see ``collapsed.linalg``).
    :param z_weights: ``None`` (one assignment per point, (4.16)) or ``[N]`` ``1/|e(n)|`` for one
        assignment per group of points (``r`` then equal within a group; see ``collapsed.cavi.update_resp``).
    """
    M = len(Kf)
    factors = [component_factor(Kf[m], A, r[:, m : m + 1] * qg.e_inv, fast=fast) for m in range(M)]
    f_term = torch.stack([fac.term for fac in factors]).sum()
    lik_const = (-0.5 * LOG_2PI - 0.5 * qg.mean).sum()
    z_term = z_terms(r, expected_log_pi(beta_a, beta_b), z_weights)
    kl_v = kl_beta(beta_a, beta_b, 1.0, beta).sum() if M > 1 else A.new_zeros(())
    kl_g = qg.kl.sum()
    total = f_term + lik_const + z_term - kl_v - kl_g
    terms = {"f": f_term, "lik_const": lik_const, "z": z_term, "kl_v": kl_v, "kl_g": kl_g}
    return BoundValue(total=total, terms=terms, factors=factors)


@local
def model_bound(model) -> BoundValue:
    """The bound at the model's current factors (``state_``), differentiable in the hyperparameters; with gradients
    enabled (the M-step) each component's Nyström split covers its support only, ``O(support · r²)``."""
    model._check_fitted()
    st = model.state_
    grams = grams_f(model, support_only=torch.is_grad_enabled())
    return collapsed_bound(grams, st.A, st.r, st.beta_a, st.beta_b, qg(model), model.beta, z_weights=st.z_weights)


class ThesisELBO(ELBO):
    r"""The analytic bound (B.15)–(B.17) as a ``pyro.infer.SVI`` loss (``loss`` and ``loss_and_grads``).

    The loss is :math:`-\mathcal L(q, \Omega')` evaluated at the module's current closed-form factors
    (responsibilities and sticks), so gradient steps move only :math:`\Omega'` — kernel
    hyperparameters, :math:`\mu_0`, :math:`\boldsymbol\Lambda`, :math:`\beta` (or the homoscedastic
    noise): the M-step of Algorithm 4. Hyperparameters given a ``PyroSample`` prior are point
    estimates from the module's hyper-guide, and their log prior density is added (MAP).

    ``model`` must be the bound method :meth:`MHGP.model` (the module is taken from it); ``guide`` is
    ignored apart from that.

    >>> import numpy as np, pyro
    >>> from bdi_ppl.mhgp.model import MHGP
    >>> S = np.linspace(0, 1, 20)[:, None]; A = np.sin(6 * S)
    >>> m = MHGP(num_components=2, seed=0).setup(S, A)
    >>> svi = pyro.infer.SVI(m.model, m.guide, pyro.optim.Adam({"lr": 0.01}), loss=ThesisELBO())
    >>> loss = svi.step()                       # one M-step gradient step
    >>> abs(svi.evaluate_loss() + m.elbo()) < 1e-8
    True
    """

    def __init__(self, include_prior: bool = True) -> None:
        super().__init__(num_particles=1)
        self.include_prior = include_prior

    def _get_trace(self, model, guide, args, kwargs):  # pragma: no cover - analytic, no traces
        raise NotImplementedError("ThesisELBO is analytic; it draws no traces")

    @staticmethod
    def _module(model):
        mod = getattr(model, "__self__", None)
        if mod is None or not (hasattr(mod, "state_") and hasattr(mod, "kernel_f")):
            raise TypeError("ThesisELBO needs model=<MHGP instance>.model (a bound method of an MHGP)")
        return mod

    def differentiable_loss(self, model, guide, *args, **kwargs) -> torch.Tensor:
        """``−(bound + log prior of latent hyperparameters)``, differentiable."""
        mod = self._module(model)
        guide = hyper_guide(mod)
        # the hyper-guide is a PyroModule: outside this context its parameters would go to Pyro's global store
        with torch.enable_grad(), pyro.settings.context(module_local_params=True):
            if guide is None:
                return -model_bound(mod).total
            guide_tr = poutine.trace(guide).get_trace()
            with poutine.trace() as tr, poutine.replay(trace=guide_tr):
                value = model_bound(mod).total
            log_prior = sum(
                site["fn"].log_prob(site["value"]).sum()
                for site in tr.trace.nodes.values()
                if site["type"] == "sample" and not site["is_observed"]
            )
            log_q = sum(
                site["fn"].log_prob(site["value"]).sum()
                for site in guide_tr.nodes.values()
                if site["type"] == "sample" and not site["is_observed"]
                and not site["infer"].get("is_auxiliary", False)
            )
            if not self.include_prior:
                log_prior = 0.0
            return -(value + log_prior - log_q)

    def loss(self, model, guide, *args, **kwargs) -> float:
        with torch.no_grad():
            return float(self.differentiable_loss(model, guide, *args, **kwargs))

    def loss_and_grads(self, model, guide, *args, **kwargs) -> float:
        loss = self.differentiable_loss(model, guide, *args, **kwargs)
        loss.backward()
        return float(loss.detach())
