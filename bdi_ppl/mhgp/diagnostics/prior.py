r"""Prior and prior-predictive draws of :class:`~bdi_ppl.mhgp.MHGP` for its ArviZ export.

The generative model (4.14)–(4.18) at the training inputs, with the **fitted** hyperparameters (kernel
hyperparameters, :math:`\mu_0`, :math:`\beta`, the homoscedastic noise: their point/MAP values; a
``PyroSample`` prior on a hyperparameter is *not* sampled here):

.. math::

    v_m \sim \mathrm{Beta}(1, \beta)\ (m < M),\ v_M = 1,\quad \pi_m = v_m\textstyle\prod_{j<m}(1 - v_j),
    \qquad (4.15, 4.16)

    \mathbf f^{(m,d)} = \mathbf L_f^{(m)}\boldsymbol\epsilon,\quad
    \mathbf L_f^{(m)}\mathbf L_f^{(m)\top} = \mathbf K_f^{(m)} + \delta\mathbf I,\qquad
    \mathbf g_d = \mu_{0d} + \mathbf L_g\boldsymbol\epsilon,\qquad (4.14, 4.17)

    z_n \sim \mathrm{Cat}(\boldsymbol\pi),\qquad a_{nd} \sim \mathcal N(f^{(z_n,d)}_n, e^{g_{nd}}).  \qquad (4.18)

Homoscedastic models have no GP on ``g``: there ``g_d = log noise_d`` in every draw.

**Cost cap.** The GP draws need a Cholesky factor of each Gram on the prior's points, ``O(P³)`` time and
``O(P²)`` memory per kernel. The prior is therefore drawn at ``P = min(N, max_points)`` training inputs
(evenly spaced in the training order, default ``max_points = 1000``: a ``1000 × 1000`` float64 Gram is
8 MB); its ``obs`` coordinate holds the indices of those inputs. The jitter :math:`\delta` starts at the
model's ``JITTER`` and grows ×10 until the Cholesky factorisation succeeds (``attrs["prior_jitter"]`` is
the largest one used).
"""

from __future__ import annotations

import numpy as np
import torch

from bdi_ppl.mhgp.collapsed.terms import JITTER
from bdi_ppl.mhgp.hyper import hyper_values
from bdi_ppl.mhgp.settings import first_rows

__all__ = ["DEFAULT_MAX_PRIOR_POINTS", "prior_indices", "prior_cholesky", "sample_categorical", "sample_assignments",
           "first_rows", "sample_prior"]

#: Default cap on the number of training inputs the GP priors are drawn at.
DEFAULT_MAX_PRIOR_POINTS = 1000


def prior_indices(N: int, max_points: int) -> np.ndarray:
    """``min(N, max_points)`` evenly spaced indices into ``range(N)`` (all of them if ``N ≤ max_points``)."""
    if N <= max_points:
        return np.arange(N)
    return np.unique(np.linspace(0, N - 1, max_points).round().astype(int))


def prior_cholesky(kernel, S: torch.Tensor) -> tuple[np.ndarray, float]:
    """``(L, δ)``: the lower Cholesky factor of ``k(S, S) + δ I`` (float64 numpy), with the smallest
    ``δ ∈ {JITTER, 10·JITTER, …, 1e-2·mean diag}`` that factorises."""
    K = kernel(S).to_dense().detach().to(torch.float64)
    eye = torch.eye(K.shape[0], dtype=K.dtype)
    top = 1e-2 * float(K.diagonal().mean().clamp_min(1e-12))
    delta = JITTER
    while True:
        L, info = torch.linalg.cholesky_ex(K + delta * eye)
        if int(info) == 0:
            return L.numpy(), delta
        if delta > top:
            raise np.linalg.LinAlgError(f"prior Gram not positive definite even with jitter {delta:g}")
        delta *= 10.0


def _sticks(rng: np.random.Generator, K: int, beta: float, M: int) -> tuple[np.ndarray | None, np.ndarray]:
    if M == 1:
        return None, np.ones((K, 1))
    v = rng.beta(1.0, beta, size=(K, M - 1))
    ones = np.ones((K, 1))
    return v, np.concatenate([v, ones], 1) * np.concatenate([ones, np.cumprod(1 - v, 1)], 1)


def sample_categorical(rng: np.random.Generator, probs: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Draws of ``Cat(probs[..., :])`` by inversion of the CDF; ``probs`` broadcasts against ``shape + (M,)``."""
    cum = np.cumsum(probs, -1)
    u = rng.uniform(size=shape + (1,))
    return np.minimum((u > cum).sum(-1), probs.shape[-1] - 1)


def sample_assignments(rng: np.random.Generator, probs: np.ndarray, shape: tuple[int, int],
                       groups: np.ndarray | None = None) -> np.ndarray:
    """``[K, N]`` assignments from ``probs [K or 1, N or 1, M]``: one per point, or, with ``groups [N]`` (one
    assignment per group, ``MHGP.fit(..., groups=)``, (4.16) per demonstration), one per group, drawn from the
    probabilities of the group's first point and shared by all its points."""
    if groups is None:
        return sample_categorical(rng, probs, shape)
    first = first_rows(groups)
    p = probs if probs.shape[1] == 1 else probs[:, first]
    return sample_categorical(rng, p, (shape[0], first.size))[:, groups]


def _gp_draws(rng: np.random.Generator, L: np.ndarray, K: int, D: int) -> np.ndarray:
    """``[K, P, D]`` draws ``L ε`` (one matrix product for all ``K·D`` draws, not ``K`` small ones)."""
    P = L.shape[0]
    eps = rng.standard_normal((K * D, P))
    return (eps @ L.T).reshape(K, D, P).transpose(0, 2, 1)


def sample_prior(model, rngs: list[np.random.Generator], num_samples: int, max_points: int) -> tuple[dict, dict]:
    """Prior and prior-predictive draws, ``([chain, draw, ...] arrays, info)``.

    :returns: ``prior`` ``{"v" [C,K,M-1] (M > 1), "pi" [C,K,M], "f" [C,K,M,P,D], "g" [C,K,P,D],
        "z" [C,K,P]}`` (with groups, ``fit(..., groups=)``: one ``z`` per group, shared by its points) and
        ``prior_predictive`` ``{"a" [C,K,P,D]}`` merged in one dict, and
        ``info = {"idx": [P] training indices, "jitter": largest δ used}``.
    """
    S, N = model.state_.S, model.state_.S.shape[0]
    D, M = model.state_.A.shape[1], model.num_components
    idx = prior_indices(N, max_points)
    S_p = S[torch.as_tensor(idx)]
    P = idx.shape[0]
    fitted_groups = model.state_.groups
    groups = None if fitted_groups is None else np.unique(fitted_groups.numpy()[idx], return_inverse=True)[1]
    with torch.no_grad(), hyper_values(model):
        chol_f = [prior_cholesky(k, S_p) for k in model.kernel_f]
        chol_g = prior_cholesky(model.kernel_g, S_p) if model.heteroscedastic else None
        beta = float(model.beta)
        mu0 = model.mu0.detach().numpy().copy()
        noise = model.noise.detach().numpy().copy()
    jitter = max([d for _, d in chol_f] + ([chol_g[1]] if chol_g else []))
    out: dict[str, list[np.ndarray]] = {}
    for rng in rngs:
        K = num_samples
        v, pi = _sticks(rng, K, beta, M)
        f = np.stack([_gp_draws(rng, L, K, D) for L, _ in chol_f], 1)
        if chol_g is not None:
            g = mu0[None, None, :] + _gp_draws(rng, chol_g[0], K, D)
        else:
            g = np.broadcast_to(np.log(noise)[None, None, :], (K, P, D)).copy()
        z = sample_assignments(rng, pi[:, None, :], (K, P), groups)
        f_z = np.take_along_axis(f, z[:, None, :, None].repeat(D, -1), 1)[:, 0]
        a = f_z + np.exp(0.5 * g) * rng.standard_normal((K, P, D))
        draws = {"pi": pi, "f": f, "g": g, "z": z, "a": a}
        if v is not None:
            draws["v"] = v
        for name, val in draws.items():
            out.setdefault(name, []).append(val)
    return {k: np.stack(v) for k, v in out.items()}, {"idx": idx, "jitter": jitter}
