"""How :class:`~bdi_ppl.models.MHGP` evaluates its quantities at the current hyperparameters: the
hyperparameter values themselves (MAP values for ``PyroSample`` priors, through an AutoDelta
hyper-guide), the Gram matrices the bound uses (dense, or the Nyström split of
:mod:`~bdi_ppl.inference.mhgp_lowrank` on pivots chosen per E-step) and :math:`q(\\mathbf g)`.

:class:`MHGPAlgebra` is a mixin of :class:`~bdi_ppl.models.MHGP`; it reads the model's data (``_S``),
kernels (``kernel_f``, ``kernel_g``), variational parameters (``Lambda``, ``mu0``, ``noise``) and
settings (``rank_tol``, ``max_rank``, ``lowrank_min_points``, ``heteroscedastic``).
"""

from __future__ import annotations

import functools
from contextlib import contextmanager

import pyro
import pyro.poutine as poutine
import torch
from pyro.infer.autoguide import AutoDelta
from pyro.infer.autoguide.initialization import init_to_mean
from pyro.nn.module import PyroModule

from bdi_ppl.inference.mhgp_em import torch_threads
from bdi_ppl.inference.mhgp_lowrank import DENSE_PIVOT_MAX_N, lowrank_qg, nystrom, select_pivots
from bdi_ppl.inference.mhgp_terms import JITTER, QG, qg_homoscedastic, qg_moments

__all__ = ["MHGPAlgebra"]

_DT = torch.float64


def _local(fn):
    """Run a method with Pyro effects in the module's context and module-local parameters."""

    @functools.wraps(fn)
    def wrapped(self, *args, **kwargs):
        with pyro.settings.context(module_local_params=True), self._pyro_context, torch_threads(self._threads()):
            return fn(self, *args, **kwargs)

    return wrapped


def _init_to_mean_copy(site) -> torch.Tensor:
    """``init_to_mean`` returns ``prior.mean.detach()``, which for a Normal *is* the prior's ``loc``
    tensor: the AutoDelta parameter would share its storage and the in-place optimiser steps would
    drag the prior along (the log prior then never penalises anything). Copy it."""
    return init_to_mean(site).clone()


class MHGPAlgebra:
    """Hyperparameter values, Gram matrices and q(g) of an MHGP (a mixin; see the module docstring)."""

    # ------------------------------------------------------------------ hyperparameter values
    def _sample_sites(self) -> list[tuple[PyroModule, str]]:
        return [(mod, name) for mod in self.modules() if isinstance(mod, PyroModule) for name in mod._pyro_samples]

    @_local
    def _hyper_model(self) -> None:
        """The prior over latent (``PyroSample``) hyperparameters only; what the hyper-guide fits."""
        for mod, name in self._sample_sites():
            getattr(mod, name)

    def hyper_guide(self) -> AutoDelta | None:
        """Point-estimate (MAP) guide for the ``PyroSample`` hyperparameters, or ``None``."""
        names = tuple(sorted(f"{id(m)}.{n}" for m, n in self._sample_sites()))
        if not names:
            return None
        cached = self.__dict__.get("_hyper_guide_cache")
        if cached is None or cached[0] != names:
            with pyro.settings.context(module_local_params=True):
                guide = AutoDelta(self._hyper_model, init_loc_fn=_init_to_mean_copy)
                guide()  # build its parameters now
            self.__dict__["_hyper_guide_cache"] = (names, guide)
        return self.__dict__["_hyper_guide_cache"][1]

    @contextmanager
    def _hyper_values(self):
        """Hyperparameters read inside this block are the fitted ones (MAP values for priors)."""
        guide = self.hyper_guide()
        with pyro.settings.context(module_local_params=True), self._pyro_context, torch_threads(self._threads()):
            if guide is None:
                yield
            else:
                with poutine.replay(trace=poutine.trace(guide).get_trace()):
                    yield

    # ------------------------------------------------------------------ Gram matrices and q(g)
    def refresh_pivots(self) -> None:
        """Choose the Nyström pivots (inducing inputs) of every kernel at the current hyperparameters and
        factors (``mhgp_lowrank.select_pivots``, weighted by each factor's precisions: ``Σ_d λ_nd`` for
        ``q(g)``, then ``Σ_d r_nm E[e^{-g_nd}]`` for component ``m``, each until its Titsias trace term is
        at most ``rank_tol`` nats); ``None`` entries use the exact dense path. Called by :meth:`setup` and
        at the start of every E-step; the M-step keeps them fixed."""
        self._check_fitted()
        N, M = self._S.shape[0], self.num_components
        self._piv_f, self._piv_g = [None] * M, None
        if self.rank_tol <= 0 or N < self.lowrank_min_points:
            return
        budget = self.max_rank is not None
        cap = max(1, min(N // 3, self.max_rank) if budget else N // 3)
        pivots = functools.partial(select_pivots, S=self._S, tol=self.rank_tol, max_rank=cap,
                                   dense_fallback=not budget)
        with torch.no_grad(), self._hyper_values():
            if self.heteroscedastic:
                self._piv_g = pivots(self.kernel_g, weights=self.Lambda.sum(1))
            b = self.r[:, :, None] * self._qg().e_inv[:, None, :]  # [N, M, D] precisions b_nmd
            self._piv_f = [pivots(k, weights=b[:, m].sum(-1)) for m, k in enumerate(self.kernel_f)]

    @contextmanager
    def exact(self):
        """Inside this block the bound, the posterior and predictions use the exact dense algebra at the
        current factors and hyperparameters (no Nyström split); the pivots are restored afterwards.

        >>> import numpy as np
        >>> from bdi_ppl.models import MHGP
        >>> S = np.linspace(0, 6, 300)[:, None]
        >>> m = MHGP(num_components=1, max_iter=2).fit(S, np.sin(S))
        >>> with m.exact():
        ...     exact = m.elbo()
        >>> 0.0 <= exact - m.elbo() < 1e-3
        True
        """
        saved = self._piv_f, self._piv_g, self._predictor
        self._piv_f, self._piv_g, self._predictor = None, None, None
        try:
            yield self
        finally:
            self._piv_f, self._piv_g, self._predictor = saved

    @property
    def ranks(self) -> dict:
        """Nyström ranks in use: ``{"f": [r_m or None (dense)], "g": r or None}``."""
        f = [None if p is None else int(p.numel()) for p in (self._piv_f or [None] * self.num_components)]
        return {"f": f, "g": None if self._piv_g is None else int(self._piv_g.numel())}

    def _grams_f(self, support_only: bool = False) -> list:
        """Per-component Grams as the bound uses them: a low-rank :class:`Nystrom` split where pivots
        exist, else the dense ``[N, N]`` Gram (jitter included). ``support_only``: each split on its
        component's support (``r_nm > 0``) only; the bound term is the same, but the factors then
        have no marginals at the other points (the M-step's bound needs none)."""
        piv = self._piv_f or [None] * self.num_components
        out = []
        for m, (k, p) in enumerate(zip(self.kernel_f, piv, strict=True)):
            rows = None
            if p is not None and support_only:
                support = torch.nonzero(self.r[:, m] > 0).squeeze(-1)
                rows = support if support.numel() < self._S.shape[0] else None
            ny = None if p is None else self._nystrom(k, p, rows)
            out.append(ny if ny is not None else k(self._S).to_dense() + self._jitter_eye())
        return out

    def _nystrom(self, kernel, piv: torch.Tensor, rows: torch.Tensor | None = None):
        """The Nyström split on ``piv``, or ``None`` (use the dense path) if ``K_PP`` is not positive
        definite at the current hyperparameters; above ``DENSE_PIVOT_MAX_N`` points a dense Gram would
        not fit, so that raises ``LinAlgError`` instead (an M-step trial point is then undone)."""
        ny = nystrom(kernel, self._S, piv, JITTER, rows)
        if ny is None and self._S.shape[0] > DENSE_PIVOT_MAX_N:
            raise torch.linalg.LinAlgError("Nyström pivot block not positive definite (and N too large to go dense)")
        return ny

    def _jitter_eye(self, n: int | None = None) -> torch.Tensor:
        n = self._S.shape[0] if n is None else n
        return JITTER * torch.eye(n, dtype=_DT)

    def _gram_f(self, S: torch.Tensor | None = None) -> torch.Tensor:
        S = self._S if S is None else S
        eye = self._jitter_eye(S.shape[0])
        return torch.stack([k(S).to_dense() + eye for k in self.kernel_f])

    def _gram_g(self) -> torch.Tensor:
        return self.kernel_g(self._S).to_dense() + self._jitter_eye()

    def _qg(self, fast: bool = True, Lambda: torch.Tensor | None = None) -> QG:
        lam = self.Lambda if Lambda is None else Lambda
        if self.heteroscedastic:
            ny = None if self._piv_g is None else self._nystrom(self.kernel_g, self._piv_g)
            if ny is not None:
                return lowrank_qg(ny, lam, self.mu0)
            return qg_moments(self._gram_g(), lam, self.mu0, fast=fast)
        return qg_homoscedastic(self.noise, self._S.shape[0])
