"""The generative program and the guide of :class:`~bdi_ppl.models.MHGP` as Pyro callables.

:class:`MHGPProgram` is a mixin of :class:`~bdi_ppl.models.MHGP`: ``model`` is (4.14)–(4.19) with its sample
sites named as ArviZ shows them, ``guide`` the variational family at the current closed-form factors. They read
the model's data (``_A``, ``_S``), Grams (``_gram_f``, ``_gram_g``), hyperparameters (``beta``, ``mu0``,
``noise``), factors (``r``, ``beta_a``, ``beta_b``) and its posterior (``_posterior_tensors``).
"""

from __future__ import annotations

import pyro
import pyro.distributions as dist
import torch

from bdi_ppl.inference.mhgp_terms import stick_weights
from bdi_ppl.models.mixture_gp_algebra import _DT, _local
from bdi_ppl.models.mixture_gp_init import first_rows

__all__ = ["MHGPProgram"]


class MHGPProgram:
    """``model`` and ``guide`` of an MHGP (a mixin; see the module docstring)."""

    @_local
    def model(self) -> None:
        """The generative program (4.14)–(4.19). Sample sites (ArviZ variable names):

        * ``v`` ``[M-1]`` sticks (absent when ``M = 1``; ``v_M = 1`` is fixed);
        * ``g`` ``[D, N]`` log noise variances (absent when homoscedastic);
        * ``f`` ``[M, D, N]`` latent policy functions;
        * ``z`` ``[N]`` component assignments (in ``plate("data")``; enumerable), or ``[G]`` with one
          assignment per group (``fit(..., groups=)``; in ``plate("groups")``);
        * ``a`` ``[N, D]`` observed actions.
        """
        self._check_fitted()
        A = self._A
        N, D = A.shape
        M = self.num_components
        Kf = self._gram_f()
        v = pyro.sample("v", dist.Beta(torch.ones(M - 1, dtype=_DT), self.beta).to_event(1)) if M > 1 else None
        pi = stick_weights(v)
        if self.heteroscedastic:
            Lg = torch.linalg.cholesky(self._gram_g())
            g = pyro.sample("g", dist.MultivariateNormal(self.mu0[:, None].expand(D, N), scale_tril=Lg).to_event(1))
            var = torch.exp(g).T
        else:
            var = self.noise.expand(N, D)
        Lf = torch.linalg.cholesky(Kf)[:, None].expand(M, D, N, N)
        f = pyro.sample("f", dist.MultivariateNormal(torch.zeros(M, D, N, dtype=_DT), scale_tril=Lf).to_event(2))
        fz = f.transpose(-1, -2)  # [M, N, D]
        z = None
        if self._groups is not None:  # one assignment per group, shared by its points
            with pyro.plate("groups", self.num_groups):
                z = pyro.sample("z", dist.Categorical(pi))[..., self._groups]
        with pyro.plate("data", N):
            if z is None:
                z = pyro.sample("z", dist.Categorical(pi))
            mean = fz[z, torch.arange(N)]
            pyro.sample("a", dist.Normal(mean, var.sqrt()).to_event(1), obs=A)

    @_local
    def guide(self) -> None:
        """The variational family (4.22)–(4.25), (B.2)–(B.14): ``q(v) q(g) q(f) q(Z)`` at the current
        factors, with ``q(f)`` the optimum for the current ``r`` and ``q(g)`` (so a Monte-Carlo
        ``Trace_ELBO`` of ``model``/``guide`` estimates :meth:`elbo`)."""
        self._check_fitted()
        hg = self.hyper_guide()
        if hg is not None:
            hg()
        post = self._posterior_tensors(full_cov=True)
        M = self.num_components
        if M > 1:
            pyro.sample("v", dist.Beta(self.beta_a, self.beta_b).to_event(1))
        eye = 1e-9 * torch.eye(self._S.shape[0], dtype=_DT)
        if self.heteroscedastic:
            pyro.sample("g", dist.MultivariateNormal(post["g_mean"].T, post["g_cov"] + eye).to_event(1))
        f_mean = post["f_mean"].transpose(-1, -2)  # [M, D, N]
        pyro.sample("f", dist.MultivariateNormal(f_mean, post["f_cov"] + eye).to_event(2))
        if self._groups is None:
            with pyro.plate("data", self._S.shape[0]):
                pyro.sample("z", dist.Categorical(self.r))
        else:
            first = self._group_rows()
            with pyro.plate("groups", first.numel()):
                pyro.sample("z", dist.Categorical(self.r[first]))

    @property
    def num_groups(self) -> int | None:
        """The number of assignment groups of the fitted data (``None``: one assignment per point, (4.16));
        :meth:`MHGP.setup` labels the groups ``0 … G − 1``."""
        return None if self._groups is None else int(self._groups.max()) + 1

    def _group_rows(self) -> torch.Tensor:
        """``[G]`` the first row of each group (its responsibilities are the group's)."""
        return torch.as_tensor(first_rows(self._groups.numpy()))
