"""The generative program and the guide of :class:`~bdi_ppl.mhgp.MHGP` as Pyro programs of the model:
:func:`generative_program` is (4.14)–(4.19) with its sample sites named as ArviZ shows them, :func:`guide_program`
the variational family at the current closed-form factors. ``MHGP.model`` and ``MHGP.guide`` run them (Pyro's
``model()`` / ``guide()`` pair on one module), so ``pyro.infer.SVI(m.model, m.guide, ...)``, ``Trace_ELBO`` and
NUTS take them as any Pyro program.
"""

from __future__ import annotations

import pyro
import pyro.distributions as dist
import torch

from bdi_ppl.mhgp.collapsed.grams import gram_f, gram_g
from bdi_ppl.mhgp.collapsed.terms import stick_weights
from bdi_ppl.mhgp.hyper import DT, hyper_guide, local
from bdi_ppl.mhgp.posterior import posterior_tensors
from bdi_ppl.mhgp.settings import first_rows

__all__ = ["generative_program", "guide_program", "group_rows"]


@local
def generative_program(model) -> None:
    """The generative program (4.14)–(4.19). Sample sites (ArviZ variable names):

    * ``v`` ``[M-1]`` sticks (absent when ``M = 1``; ``v_M = 1`` is fixed);
    * ``g`` ``[D, N]`` log noise variances (absent when homoscedastic);
    * ``f`` ``[M, D, N]`` latent policy functions;
    * ``z`` ``[N]`` component assignments (in ``plate("data")``; enumerable), or ``[G]`` with one
      assignment per group (``fit(..., groups=)``; in ``plate("groups")``);
    * ``a`` ``[N, D]`` observed actions.
    """
    model._check_fitted()
    st = model.state_
    A = st.A
    N, D = A.shape
    M = model.num_components
    Kf = gram_f(model)
    v = pyro.sample("v", dist.Beta(torch.ones(M - 1, dtype=DT), model.beta).to_event(1)) if M > 1 else None
    pi = stick_weights(v)
    if model.heteroscedastic:
        Lg = torch.linalg.cholesky(gram_g(model))
        g = pyro.sample("g", dist.MultivariateNormal(model.mu0[:, None].expand(D, N), scale_tril=Lg).to_event(1))
        var = torch.exp(g).T
    else:
        var = model.noise.expand(N, D)
    Lf = torch.linalg.cholesky(Kf)[:, None].expand(M, D, N, N)
    f = pyro.sample("f", dist.MultivariateNormal(torch.zeros(M, D, N, dtype=DT), scale_tril=Lf).to_event(2))
    fz = f.transpose(-1, -2)  # [M, N, D]
    z = None
    if st.groups is not None:  # one assignment per group, shared by its points
        with pyro.plate("groups", st.num_groups):
            z = pyro.sample("z", dist.Categorical(pi))[..., st.groups]
    with pyro.plate("data", N):
        if z is None:
            z = pyro.sample("z", dist.Categorical(pi))
        mean = fz[z, torch.arange(N)]
        pyro.sample("a", dist.Normal(mean, var.sqrt()).to_event(1), obs=A)


@local
def guide_program(model) -> None:
    """The variational family (4.22)–(4.25), (B.2)–(B.14): ``q(v) q(g) q(f) q(Z)`` at the current
    factors, with ``q(f)`` the optimum for the current ``r`` and ``q(g)`` (so a Monte-Carlo
    ``Trace_ELBO`` of ``model``/``guide`` estimates ``MHGP.elbo``)."""
    model._check_fitted()
    st = model.state_
    hg = hyper_guide(model)
    if hg is not None:
        hg()
    post = posterior_tensors(model, full_cov=True)
    M = model.num_components
    if M > 1:
        pyro.sample("v", dist.Beta(st.beta_a, st.beta_b).to_event(1))
    eye = 1e-9 * torch.eye(st.S.shape[0], dtype=DT)
    if model.heteroscedastic:
        pyro.sample("g", dist.MultivariateNormal(post["g_mean"].T, post["g_cov"] + eye).to_event(1))
    f_mean = post["f_mean"].transpose(-1, -2)  # [M, D, N]
    pyro.sample("f", dist.MultivariateNormal(f_mean, post["f_cov"] + eye).to_event(2))
    if st.groups is None:
        with pyro.plate("data", st.S.shape[0]):
            pyro.sample("z", dist.Categorical(st.r))
    else:
        first = group_rows(st)
        with pyro.plate("groups", first.numel()):
            pyro.sample("z", dist.Categorical(st.r[first]))


def group_rows(state) -> torch.Tensor:
    """``[G]`` the first row of each group of a fitted state (its responsibilities are the group's)."""
    return torch.as_tensor(first_rows(state.groups.numpy()))
