"""The data and the initialisation (C.2.1) of :class:`~bdi_ppl.models.MHGP`: :meth:`MHGPSetup.setup` validates and
stores ``S``, ``A`` and the optional groups, then sets the hyperparameters (:meth:`MHGPSetup._init_hyperparameters`)
and the initial variational factors q(Z), q(v) (:meth:`MHGPSetup._init_factors`) as C.2.1 says.

:class:`MHGPSetup` is a mixin of :class:`~bdi_ppl.models.MHGP`. It reads the model's settings (``max_points``,
``episode_gate``, ``lengthscale_init``, ``init_lengthscales``, ``mu0_init``, ``init``, ``seed``), kernels
(``kernel_f``, ``kernel_g``) and its algebra (``_hyper_values``, ``refresh_pivots``, :mod:`mixture_gp_algebra`).
"""

from __future__ import annotations

from typing import Self

import gpytorch
import numpy as np
import torch
from pyro.nn.module import PyroParam
from torch.distributions import constraints

from bdi_ppl.inference.mhgp_em import mark_parameters
from bdi_ppl.models.mixture_gp_algebra import _DT
from bdi_ppl.models.mixture_gp_init import as_2d as _as_2d
from bdi_ppl.models.mixture_gp_init import as_groups as _as_groups
from bdi_ppl.models.mixture_gp_init import evenly_spaced as _evenly_spaced
from bdi_ppl.models.mixture_gp_init import init_resp as _init_resp

__all__ = ["MHGPSetup"]


class MHGPSetup:
    """The data and C.2.1's initialisation of an MHGP (a mixin; see the module docstring)."""

    def _check_fitted(self) -> None:
        if self._S is None:
            raise RuntimeError("MHGP has no data: call fit(S, A) (or setup(S, A)) first")

    def _set_param(self, name: str, value: torch.Tensor, constraint=constraints.real) -> None:
        if name in self._pyro_samples:  # a user prior: leave it alone
            return
        setattr(self, name, PyroParam(value, constraint))

    def setup(self, S: np.ndarray, A: np.ndarray, groups: np.ndarray | None = None) -> Self:
        """Validate and store the data and initialise all factors and hyperparameters (C.2.1),
        without optimising. :meth:`fit` calls this.

        :param S: ``[N, Q]`` states (``[N]`` is read as ``Q = 1``).
        :param A: ``[N, D]`` expert actions (``[N]`` is read as ``D = 1``).
        :param groups: ``None`` or ``[N]`` integer labels (see :meth:`fit`).
        """
        S = _as_2d("S", S)
        A = _as_2d("A", A, n_expected=S.shape[0])
        if S.shape[0] < 2:
            raise ValueError(f"S must hold at least 2 points; got N = {S.shape[0]}")
        groups = None if groups is None else _as_groups(groups, S.shape[0])
        if self.episode_gate and groups is None:
            raise ValueError("episode_gate needs one assignment per demonstration: pass groups (the demonstration "
                             "ids) to fit, or set episode_gate=False")
        if self.max_points is not None and S.shape[0] > self.max_points:
            keep = _evenly_spaced(S.shape[0], self.max_points)
            S, A = S[keep], A[keep]
            groups = None if groups is None else _as_groups(groups[keep], len(keep))
        self._uni_cache = None
        self._S = torch.tensor(S, dtype=_DT)  # a copy: callers may pass read-only arrays (Demonstrations)
        self._A = torch.tensor(A, dtype=_DT)
        self._groups = None if groups is None else torch.as_tensor(groups)
        self._z_weights = None if groups is None else torch.as_tensor(
            1.0 / np.bincount(groups)[groups], dtype=_DT)
        self._init_hyperparameters(self.lengthscale_init)
        self._init_factors(self.seed)
        mark_parameters(self)  # so a user's own pyro.infer.SVI(m.model, m.guide, ...) works too
        return self

    def _init_hyperparameters(self, lengthscale_factor: float) -> None:
        """C.2.1's initialisation on the stored data: lengthscales at ``lengthscale_factor · |max S − min S|``
        (the kernels :meth:`setup` initialises), output scales at ``mean var(a*)`` (f) and 1 (g),
        ``μ0 = log(mu0_init · var(a*))``, ``λ_n = ½``, the constant noise at ``0.01 var(a*)``."""
        S, A = self._S.numpy(), self._A.numpy()
        N, D = A.shape
        var_a = torch.as_tensor(np.maximum(A.var(0), 1e-12), dtype=_DT)
        ls0 = lengthscale_factor * float(max(abs(S.max() - S.min()), 1e-6))
        free = lambda mod, raw: raw not in mod._pyro_samples  # noqa: E731 (a prior wins over the init)
        init_f = self._default_f or self.init_lengthscales
        init_g = self._default_g or self.init_lengthscales
        with torch.no_grad():
            for k, os0 in [(k, float(var_a.mean())) for k in self.kernel_f] * init_f + [
                (self.kernel_g, 1.0)
            ] * init_g:
                scaled = isinstance(k, gpytorch.kernels.ScaleKernel)
                base = k.base_kernel if scaled else k
                if hasattr(base, "raw_lengthscale") and free(base, "raw_lengthscale"):
                    base.lengthscale = ls0
                if scaled and free(k, "raw_outputscale"):
                    k.outputscale = os0
        self._set_param("mu0", torch.log(self.mu0_init * var_a))
        self._set_param("Lambda", torch.full((N, D), 0.5, dtype=_DT), constraints.positive)
        self._set_param("noise", 0.01 * var_a, constraints.positive)

    def _init_factors(self, seed: int | None) -> None:
        """Initial q(Z) (seeded, ``init``), the matching q(v), an empty history and fresh pivots."""
        from bdi_ppl.inference.mhgp_cavi import update_sticks

        S, A = self._S.numpy(), self._A.numpy()
        groups = None if self._groups is None else self._groups.numpy()
        self.r = torch.as_tensor(_init_resp(S, A, self.num_components, self.init, seed, groups), dtype=_DT)
        with torch.no_grad(), self._hyper_values():
            self.beta_a, self.beta_b = update_sticks(self.r, self.beta.detach(), self._z_weights)
        self._predictor = None
        self.history = []
        self.refresh_pivots()
