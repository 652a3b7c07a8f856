"""The data and the initialisation (C.2.1) of an :class:`~bdi_ppl.mhgp.MHGP`: :func:`setup` validates the data and
makes the model's fitted state (:class:`~bdi_ppl.mhgp.state.MHGPState`), then sets the hyperparameters
(:func:`init_hyperparameters`) and the initial factors q(Z), q(v) (:func:`init_factors`, :func:`init_resp`) as C.2.1
says: ``β = 100`` (the constructor's), ``λ_n = ½``, lengthscales ``|max S − min S|``, ``μ0 = log(0.01 · var(a*))``.
"""

from __future__ import annotations

import gpytorch
import numpy as np
import torch
from torch.distributions import constraints

from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.collapsed.grams import refresh_pivots
from bdi_ppl.mhgp.hyper import DT, hyper_values, mark_parameters, set_param
from bdi_ppl.mhgp.settings import as_2d, as_groups, evenly_spaced
from bdi_ppl.mhgp.state import MHGPState

__all__ = ["setup", "init_hyperparameters", "init_factors", "init_resp"]


def setup(model, S: np.ndarray, A: np.ndarray, groups: np.ndarray | None = None, pivots: bool = True):
    """Validate and store the data as the model's ``state_`` and initialise all factors and hyperparameters
    (C.2.1), without optimising (:meth:`~bdi_ppl.mhgp.MHGP.setup`; :meth:`~bdi_ppl.mhgp.MHGP.fit` calls it).

    :param S: ``[N, Q]`` states (``[N]`` is read as ``Q = 1``).
    :param A: ``[N, D]`` expert actions (``[N]`` is read as ``D = 1``).
    :param groups: ``None`` or ``[N]`` integer labels (one assignment per group).
    :param pivots: choose the collapsed engine's Nyström pivots (the SVI engine has inducing inputs of its own).
    :returns: ``model``.
    """
    S = as_2d("S", S)
    A = as_2d("A", A, n_expected=S.shape[0])
    if S.shape[0] < 2:
        raise ValueError(f"S must hold at least 2 points; got N = {S.shape[0]}")
    groups = None if groups is None else as_groups(groups, S.shape[0])
    if model.episode_gate and groups is None:
        raise ValueError("episode_gate needs one assignment per demonstration: pass groups (the demonstration "
                         "ids) to fit, or set episode_gate=False")
    if model.max_points is not None and S.shape[0] > model.max_points:
        keep = evenly_spaced(S.shape[0], model.max_points)
        S, A = S[keep], A[keep]
        groups = None if groups is None else as_groups(groups[keep], len(keep))
    warm_bounds = {} if model.state_ is None else model.state_.warm_bounds
    model.state_ = MHGPState(
        S=torch.tensor(S, dtype=DT),  # a copy: callers may pass read-only arrays (Demonstrations)
        A=torch.tensor(A, dtype=DT),
        groups=None if groups is None else torch.as_tensor(groups),
        z_weights=None if groups is None else torch.as_tensor(1.0 / np.bincount(groups)[groups], dtype=DT),
        warm_bounds=warm_bounds,
    )
    init_hyperparameters(model, model.lengthscale_init)
    init_factors(model, model.seed, pivots=pivots)
    mark_parameters(model)  # so a user's own pyro.infer.SVI(m.model, m.guide, ...) works too
    return model


def init_hyperparameters(model, lengthscale_factor: float) -> None:
    """C.2.1's initialisation on the stored data: lengthscales at ``lengthscale_factor · |max S − min S|``
    (the kernels :func:`setup` initialises), output scales at ``mean var(a*)`` (f) and 1 (g),
    ``μ0 = log(mu0_init · var(a*))``, ``λ_n = ½``, the constant noise at ``0.01 var(a*)``."""
    S, A = model.state_.S.numpy(), model.state_.A.numpy()
    N, D = A.shape
    var_a = torch.as_tensor(np.maximum(A.var(0), 1e-12), dtype=DT)
    ls0 = lengthscale_factor * float(max(abs(S.max() - S.min()), 1e-6))
    free = lambda mod, raw: raw not in mod._pyro_samples  # noqa: E731 (a prior wins over the init)
    init_f = model._default_f or model.init_lengthscales
    init_g = model._default_g or model.init_lengthscales
    with torch.no_grad():
        for k, os0 in [(k, float(var_a.mean())) for k in model.kernel_f] * init_f + [
            (model.kernel_g, 1.0)
        ] * init_g:
            scaled = isinstance(k, gpytorch.kernels.ScaleKernel)
            base = k.base_kernel if scaled else k
            if hasattr(base, "raw_lengthscale") and free(base, "raw_lengthscale"):
                base.lengthscale = ls0
            if scaled and free(k, "raw_outputscale"):
                k.outputscale = os0
    set_param(model, "mu0", torch.log(model.mu0_init * var_a))
    set_param(model, "Lambda", torch.full((N, D), 0.5, dtype=DT), constraints.positive)
    set_param(model, "noise", 0.01 * var_a, constraints.positive)


def init_factors(model, seed: int | None, pivots: bool = True) -> None:
    """Initial q(Z) (seeded, ``init``), the matching q(v), an empty history and (``pivots``) fresh pivots."""
    st = model.state_
    S, A = st.S.numpy(), st.A.numpy()
    groups = None if st.groups is None else st.groups.numpy()
    st.r = torch.as_tensor(init_resp(S, A, model.num_components, model.init, seed, groups), dtype=DT)
    with torch.no_grad(), hyper_values(model):
        st.beta_a, st.beta_b = update_sticks(st.r, model.beta.detach(), st.z_weights)
    model._predictor = None
    st.history = []
    if pivots:
        refresh_pivots(model)


def _kmeans(X: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ then 10 Lloyd steps on z-scored rows of ``X``; the labels ``[len(X)]``."""
    X = (X - X.mean(0)) / np.maximum(X.std(0), 1e-12)
    N = X.shape[0]
    centres = [X[rng.integers(N)]]
    for _ in range(1, min(M, N)):
        d2 = np.min(((X[:, None, :] - np.array(centres)[None]) ** 2).sum(-1), 1)
        centres.append(X[rng.choice(N, p=d2 / d2.sum())] if d2.sum() > 0 else X[rng.integers(N)])
    C = np.array(centres)
    for _ in range(10):
        lab = np.argmin(((X[:, None, :] - C[None]) ** 2).sum(-1), 1)
        C = np.array([X[lab == k].mean(0) if np.any(lab == k) else C[k] for k in range(len(C))])
    return lab


def init_resp(S: np.ndarray, A: np.ndarray, M: int, how: str, seed: int | None,
              groups: np.ndarray | None = None, signature_points: int = 16) -> np.ndarray:
    """Initial responsibilities ``[N, M]`` (seeded; no global RNG).

    ``"kmeans"``: k-means++ then 10 Lloyd steps on the z-scored ``[S, A]``, softened to
    ``0.9·onehot + 0.1/M`` — breaks the symmetry between components, which a uniform or purely random
    start cannot do reliably (every component then fits the average of the branches). ``"random"``:
    a flat-Dirichlet draw per row (the OMGP convention).

    With ``groups`` (``[N]`` labels ``0 … G−1``, one assignment per group) every row of a group gets the
    group's row: ``"kmeans"`` clusters the groups by their *signature*, the group's states at
    ``signature_points`` evenly spaced positions along it (its rows in order: a demonstration's path), so
    that demonstrations of one route start in one component; ``"random"`` draws one row per group.
    """
    N = S.shape[0]
    if how not in ("kmeans", "random"):
        raise ValueError(f"init must be 'kmeans' or 'random'; got {how!r}")
    if M == 1:
        return np.ones((N, 1))
    rng = np.random.default_rng(seed)
    G = N if groups is None else int(groups.max()) + 1
    if how == "random":
        e = rng.exponential(size=(G, M))
        r = e / e.sum(1, keepdims=True)
        return r if groups is None else r[groups]
    if groups is None:
        lab = _kmeans(np.concatenate([S, A], 1), M, rng)
    else:
        sig = []
        for e in range(G):
            rows = np.flatnonzero(groups == e)
            sig.append(S[rows[np.linspace(0, len(rows) - 1, signature_points).round().astype(int)]].ravel())
        lab = _kmeans(np.array(sig), M, rng)[groups]
    onehot = np.zeros((N, M))
    onehot[np.arange(N), lab] = 1.0
    return 0.9 * onehot + 0.1 / M
