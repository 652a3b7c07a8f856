"""Input validation and initial responsibilities of :class:`~bdi_ppl.models.MHGP`."""

from __future__ import annotations

import numpy as np

__all__ = ["as_2d", "as_groups", "evenly_spaced", "init_resp"]


def as_2d(name: str, x, n_expected: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array [N, dim]; got shape {arr.shape}")
    if n_expected is not None and arr.shape[0] != n_expected:
        raise ValueError(f"{name} has {arr.shape[0]} rows but S has {n_expected} (shape mismatch)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf (first at row {int(np.argwhere(~np.isfinite(arr))[0, 0])})")
    return arr


def evenly_spaced(n: int, k: int) -> np.ndarray:
    """Indices of ``k`` evenly spaced rows of ``n`` (fewer if rounding merges some): how a fit thins
    trajectory data (``max_points``, ``warm_max_points``)."""
    return np.unique(np.linspace(0, n - 1, int(k)).round().astype(np.int64))


def as_groups(groups, n_expected: int) -> np.ndarray:
    """Validate ``groups`` (``[N]`` integer labels, e.g. demonstration ids) and relabel them ``0 … G−1`` in
    order of first appearance."""
    g = np.asarray(groups)
    if g.shape != (n_expected,):
        raise ValueError(f"groups must have shape ({n_expected},) (one label per row of S); got {g.shape}")
    if g.dtype.kind not in "iub":
        if g.dtype.kind != "f" or not np.all(np.isfinite(g)) or not np.all(g == np.round(g)):
            raise ValueError("groups must hold integer labels (e.g. Demonstrations.episode)")
    _, first, inverse = np.unique(g, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))  # label ranks by first appearance
    return order[inverse].astype(np.int64)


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
