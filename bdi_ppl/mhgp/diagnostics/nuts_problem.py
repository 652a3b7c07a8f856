"""The generative model NUTS samples, for :mod:`~bdi_ppl.mhgp.diagnostics.nuts`: the fitted MHGP's data, fixed (or
prior-given) hyperparameters and Cholesky factors (:class:`_Problem`), its whitened latent parametrisation and its Pyro
program, the mixture log-likelihood with z marginalised, and the size check (``MAX_LATENT_DIM``)."""

from __future__ import annotations

import math

import numpy as np
import pyro
import pyro.distributions as dist
import torch

from bdi_ppl.mhgp.collapsed.terms import JITTER, stick_weights
from bdi_ppl.mhgp.hyper import hyper_values
from bdi_ppl.mhgp.posterior import posterior_tensors

__all__ = ["MAX_LATENT_DIM", "INFERENCE_LIBRARY", "nuts_latent_dim", "mixture_loglik", "component_loglik"]

INFERENCE_LIBRARY = "pyro NUTS (bdi_ppl.mhgp.diagnostics.nuts)"
MAX_LATENT_DIM = 800
_DT = torch.float64


# ---------------------------------------------------------------------------------------------- pieces
def mixture_loglik(A: torch.Tensor, log_pi: torch.Tensor, f: torch.Tensor, g: torch.Tensor,
                   groups: torch.Tensor | None = None) -> torch.Tensor:
    r"""``[N]`` :math:`\log\sum_m\pi_m\prod_d\mathcal N(a_{nd}\mid f_{mnd}, e^{g_{nd}})` (4.18, :math:`z_n`
    summed out) for ``A [N, D]``, ``log_pi [M]``, ``f [M, N, D]``, ``g [N, D]``; with ``groups [N]`` (labels
    ``0 … G − 1``, one assignment per group) ``[G]``
    :math:`\log\sum_m\pi_m\prod_{n\in e}\prod_d\mathcal N(a_{nd}\mid f_{mnd}, e^{g_{nd}})` (:math:`z_e`
    summed out)."""
    comp = component_loglik(A, f, g)  # [M, N]
    if groups is not None:
        comp = comp.new_zeros(comp.shape[0], int(groups.max()) + 1).index_add(1, groups, comp)  # [M, G]
    return torch.logsumexp(log_pi[:, None] + comp, 0)


def component_loglik(A: torch.Tensor, f: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    r"""``[M, N]`` :math:`\sum_d\log\mathcal N(a_{nd}\mid f_{mnd}, e^{g_{nd}})`."""
    return -0.5 * (math.log(2 * math.pi) + g + (A - f) ** 2 * torch.exp(-g)).sum(-1)


def _sticks_of(pi: np.ndarray) -> np.ndarray:
    """``[..., M-1]`` sticks of ``pi [..., M]``: :math:`v_m = \\pi_m / (1 - \\sum_{j<m}\\pi_j)`."""
    left = 1.0 - np.concatenate([np.zeros(pi.shape[:-1] + (1,)), np.cumsum(pi, -1)[..., :-1]], -1)
    return np.clip(pi[..., :-1] / np.maximum(left[..., :-1], 1e-300), 0.0, 1.0)


def _chol(K: torch.Tensor) -> tuple[torch.Tensor, float]:
    """Lower Cholesky factor of ``K + δI`` (``K`` already holds the model's jitter) with the smallest
    ``δ ∈ {0, JITTER, 10·JITTER, …}`` that factorises."""
    eye = torch.eye(K.shape[-1], dtype=K.dtype)
    delta = 0.0
    while True:
        L, info = torch.linalg.cholesky_ex(K + delta * eye)
        if int(info.max()) == 0:
            return L, delta
        if delta > 1e-2 * float(K.diagonal(dim1=-2, dim2=-1).mean()):
            raise np.linalg.LinAlgError(f"Gram not positive definite even with extra jitter {delta:g}")
        delta = JITTER if delta == 0.0 else 10 * delta


def _rbf_spec(kernel, what: str) -> tuple[np.ndarray, float | None]:
    """``(lengthscale [L], outputscale or None)`` of an ``RBFKernel`` / ``ScaleKernel(RBFKernel)``."""
    import gpytorch

    scale = None
    k = kernel
    if isinstance(k, gpytorch.kernels.ScaleKernel):
        scale = float(k.outputscale.detach())
        k = k.base_kernel
    if not isinstance(k, gpytorch.kernels.RBFKernel) or k.active_dims is not None or getattr(
            kernel, "active_dims", None) is not None:
        raise ValueError(f"hyper_priors=True needs RBFKernel or ScaleKernel(RBFKernel) kernels; {what} is "
                         f"{type(kernel).__name__}")
    return k.lengthscale.detach().numpy().reshape(-1).copy(), scale


def _rbf(X: torch.Tensor, Y: torch.Tensor, ls: torch.Tensor, os: torch.Tensor | float) -> torch.Tensor:
    Xs, Ys = X / ls, Y / ls
    d2 = (Xs[:, None, :] - Ys[None, :, :]).pow(2).sum(-1)
    return os * torch.exp(-0.5 * d2)


def nuts_latent_dim(model, hyper_priors: bool = False) -> int:
    """Unconstrained dimensions NUTS would sample for ``model``: ``N·D·M`` whitened ``f``, ``N·D`` whitened
    ``g`` (heteroscedastic), ``M − 1`` sticks and, with ``hyper_priors``, the kernel hyperparameters."""
    model._check_fitted()
    N, D = model.state_.A.shape
    Q, M = model.state_.S.shape[1], model.num_components
    dim = N * D * M + (N * D if model.heteroscedastic else 0) + (M - 1)
    if hyper_priors:
        kernels = list(model.kernel_f) + ([model.kernel_g] if model.heteroscedastic else [])
        for k in kernels:
            ls, os = _rbf_spec(k, type(k).__name__)
            dim += ls.size + (os is not None)
        dim += 0 if model.heteroscedastic else D
    del Q
    return int(dim)


def _check_size(model, hyper_priors: bool) -> int:
    dim = nuts_latent_dim(model, hyper_priors)
    if dim > MAX_LATENT_DIM:
        N, D = model.state_.A.shape
        raise ValueError(
            f"NUTS supports at most {MAX_LATENT_DIM} latent dimensions (N·D·(M+1) + M−1 heteroscedastic, e.g. "
            f"N = 100 points with M = 3, D = 2); this model has {dim} (N = {N}, M = {model.num_components}, "
            f"D = {D}). Fit a subsample (MHGP(max_points=...)) or fewer components for the NUTS check.")
    return dim


# ---------------------------------------------------------------------------------------------- set-up
class _Problem:
    """Data, fixed hyperparameters and Cholesky factors NUTS needs (torch float64, no autograd)."""

    def __init__(self, model, X: np.ndarray | None, hyper_priors: bool, hyper_prior_scale: float,
                 precondition: bool = True):
        self.S, self.A = model.state_.S.clone(), model.state_.A.clone()
        self.N, self.D = self.A.shape
        groups = model.state_.groups
        self.groups = None if groups is None else groups.clone()  # one z per group, summed out
        self.M, self.het = model.num_components, model.heteroscedastic
        self.X = None if X is None else torch.as_tensor(X, dtype=_DT)
        self.hyper_priors, self.scale = hyper_priors, float(hyper_prior_scale)
        self.jitter = 0.0
        with torch.no_grad(), hyper_values(model):
            self.beta = model.beta.detach().clone()
            self.mu0 = model.mu0.detach().clone().reshape(-1).expand(self.D).clone()
            self.noise = model.noise.detach().clone().reshape(-1).expand(self.D).clone()
            SX = self.S if self.X is None else torch.cat([self.S, self.X])
            eye = JITTER * torch.eye(SX.shape[0], dtype=_DT)
            self.Kf_all = torch.stack([k(SX).to_dense() + eye for k in model.kernel_f])  # [M, N+P, N+P]
            self.Kg_all = model.kernel_g(SX).to_dense() + eye if self.het else None
            if hyper_priors:
                self.f_spec = [_rbf_spec(k, f"kernel_f[{m}]") for m, k in enumerate(model.kernel_f)]
                self.g_spec = _rbf_spec(model.kernel_g, "kernel_g") if self.het else None
        N = self.N
        self.Lf, d1 = _chol(self.Kf_all[:, :N, :N])
        self.Lg, d2 = (None, 0.0) if not self.het else _chol(self.Kg_all[:N, :N])
        self.jitter = JITTER + max(d1, d2)
        self.pre_f = self.pre_g = None
        if precondition:
            with torch.no_grad(), hyper_values(model):
                t = posterior_tensors(model, full_cov=True)
            self.pre_f = [self._whitened_q(self.Lf[m], t["f_mean"][m].T, t["f_cov"][m]) for m in range(self.M)]
            if self.het:
                self.pre_g = self._whitened_q(self.Lg, (t["g_mean"] - self.mu0[None, :]).T, t["g_cov"])

    @staticmethod
    def _whitened_q(L: torch.Tensor, mean: torch.Tensor, cov: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``q`` in whitened coordinates: ``(L⁻¹ mean [D, N], chol(L⁻¹ Σ L⁻ᵀ) [D, N, N])``."""
        m_u = torch.linalg.solve_triangular(L, mean.T, upper=False).T
        W = torch.linalg.solve_triangular(L, cov, upper=False)  # [D, N, N]: L⁻¹ Σ
        cov_u = torch.linalg.solve_triangular(L, W.transpose(-1, -2), upper=False)  # L⁻¹ Σ L⁻ᵀ (symmetric)
        cov_u = 0.5 * (cov_u + cov_u.transpose(-1, -2)) + 1e-10 * torch.eye(L.shape[0], dtype=_DT)
        return m_u, _chol(cov_u)[0]

    def whitened(self, name: str, eps: torch.Tensor, pre) -> torch.Tensor:
        """``u = m_u + C_u ε`` (preconditioned) or ``u = ε`` (not), with the ``N(0, I)`` prior of ``u``
        (the Jacobian ``|C_u|`` is constant and dropped)."""
        if pre is None:
            return eps
        m_u, C_u = pre
        u = m_u + (C_u @ eps[..., None])[..., 0]
        pyro.factor(name + "_prior", -0.5 * (u.pow(2).sum() - eps.pow(2).sum()))
        return u

    # the Gram pieces at one draw's hyperparameters: (L [N,N], K_*n [P,N], k_** [P]) per kernel
    def factors(self, hyp: dict | None) -> tuple[list, tuple | None]:
        N = self.N
        if hyp is None or not self.hyper_priors:
            fs = [(self.Lf[m], self.Kf_all[m, N:, :N], self.Kf_all[m].diagonal()[N:]) for m in range(self.M)]
            gs = None if not self.het else (self.Lg, self.Kg_all[N:, :N], self.Kg_all.diagonal()[N:])
            return fs, gs
        SX = self.S if self.X is None else torch.cat([self.S, self.X])
        eye = self.jitter * torch.eye(SX.shape[0], dtype=_DT)
        fs = []
        for m in range(self.M):
            K = _rbf(SX, SX, hyp["f_ls"][m], hyp["f_os"][m] if "f_os" in hyp else 1.0) + eye
            fs.append((_chol(K[:N, :N])[0], K[N:, :N], K.diagonal()[N:]))
        gs = None
        if self.het:
            K = _rbf(SX, SX, hyp["g_ls"], hyp["g_os"] if "g_os" in hyp else 1.0) + eye
            gs = (_chol(K[:N, :N])[0], K[N:, :N], K.diagonal()[N:])
        return fs, gs

    def u_of(self, eps: np.ndarray, pre) -> np.ndarray:
        """Whitened latents ``u [K, D, N]`` of NUTS's coordinates ``ε [K, D, N]``."""
        if pre is None:
            return eps
        m_u, C_u = (x.numpy() for x in pre)
        return m_u[None] + np.einsum("dij,kdj->kdi", C_u, eps)

    def _lognormal(self, name: str, value: np.ndarray) -> torch.Tensor:
        loc = torch.log(torch.as_tensor(value, dtype=_DT))
        return pyro.sample(name, dist.LogNormal(loc, self.scale).to_event(loc.dim()))

    def hyper_sample(self) -> dict:
        hyp: dict[str, torch.Tensor] = {}
        hyp["f_ls"] = self._lognormal("f_lengthscale", np.stack([ls for ls, _ in self.f_spec]))
        if all(os is not None for _, os in self.f_spec):
            hyp["f_os"] = self._lognormal("f_outputscale", np.array([os for _, os in self.f_spec]))
        if self.het:
            hyp["g_ls"] = self._lognormal("g_lengthscale", self.g_spec[0])
            if self.g_spec[1] is not None:
                hyp["g_os"] = self._lognormal("g_outputscale", np.array(self.g_spec[1]))
        else:
            hyp["noise"] = self._lognormal("noise", self.noise.numpy())
        return hyp

    def program(self) -> None:
        """The Pyro program NUTS samples (module docstring)."""
        M, N, D = self.M, self.N, self.D
        hyp = self.hyper_sample() if self.hyper_priors else None
        if hyp is not None and not all(os is not None for _, os in self.f_spec) and any(
                os is not None for _, os in self.f_spec):
            raise ValueError("hyper_priors=True needs all action kernels scaled or all unscaled")
        fs, gs = self.factors(hyp)
        v = pyro.sample("v", dist.Beta(torch.ones(M - 1, dtype=_DT), self.beta).to_event(1)) if M > 1 else None
        log_pi = torch.log(stick_weights(v).clamp_min(1e-300))
        eps_f = pyro.sample("eps_f", dist.Normal(torch.zeros(M, D, N, dtype=_DT), 1.0).to_event(3))
        u_f = eps_f if self.pre_f is None else torch.stack(
            [self.whitened(f"u_f{m}", eps_f[m], self.pre_f[m]) for m in range(M)])
        f = torch.stack([(fs[m][0] @ u_f[m].T) for m in range(M)])  # [M, N, D]
        if self.het:
            eps_g = pyro.sample("eps_g", dist.Normal(torch.zeros(D, N, dtype=_DT), 1.0).to_event(2))
            u_g = self.whitened("u_g", eps_g, self.pre_g)
            g = self.mu0[None, :] + gs[0] @ u_g.T  # [N, D]
        else:
            noise = hyp["noise"] if hyp is not None else self.noise
            g = torch.log(noise)[None, :].expand(N, D)
        pyro.factor("a", mixture_loglik(self.A, log_pi, f, g, self.groups).sum())


# ---------------------------------------------------------------------------------------------- the run
