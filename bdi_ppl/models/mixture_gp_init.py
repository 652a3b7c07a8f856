"""Input validation and initial responsibilities of :class:`~bdi_ppl.models.MHGP`."""

from __future__ import annotations

import numpy as np

__all__ = ["as_2d", "init_resp"]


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


def init_resp(S: np.ndarray, A: np.ndarray, M: int, how: str, seed: int | None) -> np.ndarray:
    """Initial responsibilities ``[N, M]`` (seeded; no global RNG).

    ``"kmeans"``: k-means++ then 10 Lloyd steps on the z-scored ``[S, A]``, softened to
    ``0.9·onehot + 0.1/M`` — breaks the symmetry between components, which a uniform or purely random
    start cannot do reliably (every component then fits the average of the branches). ``"random"``:
    a flat-Dirichlet draw per row (the OMGP convention).
    """
    N = S.shape[0]
    if M == 1:
        return np.ones((N, 1))
    rng = np.random.default_rng(seed)
    if how == "random":
        e = rng.exponential(size=(N, M))
        return e / e.sum(1, keepdims=True)
    if how != "kmeans":
        raise ValueError(f"init must be 'kmeans' or 'random'; got {how!r}")
    X = np.concatenate([S, A], 1)
    X = (X - X.mean(0)) / np.maximum(X.std(0), 1e-12)
    centres = [X[rng.integers(N)]]
    for _ in range(1, min(M, N)):
        d2 = np.min(((X[:, None, :] - np.array(centres)[None]) ** 2).sum(-1), 1)
        centres.append(X[rng.choice(N, p=d2 / d2.sum())] if d2.sum() > 0 else X[rng.integers(N)])
    C = np.array(centres)
    for _ in range(10):
        lab = np.argmin(((X[:, None, :] - C[None]) ** 2).sum(-1), 1)
        C = np.array([X[lab == k].mean(0) if np.any(lab == k) else C[k] for k in range(len(C))])
    onehot = np.zeros((N, M))
    onehot[np.arange(N), lab] = 1.0
    return 0.9 * onehot + 0.1 / M
