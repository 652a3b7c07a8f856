"""Input validation of :class:`~bdi_ppl.mhgp.MHGP`: its data (``S``, ``A``, ``groups``) and its fitting settings
(:func:`fit_settings`, the constructor's keywords); each bad value raises ``ValueError`` naming it."""

from __future__ import annotations

import numpy as np

from bdi_ppl.checks import check_int, check_number

__all__ = ["as_2d", "as_groups", "evenly_spaced", "first_rows", "fit_settings"]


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
    return np.ascontiguousarray(arr)  # a view such as S[::-1] has negative strides, which torch refuses


def _is_int(value, minimum: int) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= minimum


def fit_settings(*, max_iter, tol, e_tol, max_e_sweeps, m_steps, optimizer, lr, prune_tol, max_points, rank_tol,
                 max_rank, lowrank_min_points, restarts, init, num_threads, lambda_fixed_point, select, select_k,
                 select_min_resp, min_component_mass, init_lengthscales, lengthscale_init, mu0_init, warm_start,
                 warm_lengthscales, warm_max_points, progress, episode_gate=False, continue_resp="predictive") -> dict:
    """:class:`~bdi_ppl.mhgp.MHGP`'s fitting settings (its constructor's keywords of the same names), validated
    and normalised; a bad value raises ``ValueError`` naming the keyword."""
    check_int("max_iter", max_iter, 1)
    check_number("tol", tol, low=0.0)
    if max_points is not None:
        check_int("max_points", max_points, 2)
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam'; got {optimizer!r}")
    if rank_tol < 0:
        raise ValueError(f"rank_tol must be >= 0; got {rank_tol}")
    if max_rank is not None and not _is_int(max_rank, 1):
        raise ValueError(f"max_rank must be None or an integer >= 1; got {max_rank!r}")
    if not _is_int(restarts, 1):
        raise ValueError(f"restarts must be an integer >= 1; got {restarts!r}")
    if select not in ("variance", "local", "gated"):
        raise ValueError(f"select must be 'variance', 'local' or 'gated'; got {select!r}")
    if not 0.0 <= select_min_resp <= 1.0:
        raise ValueError(f"select_min_resp must lie in [0, 1]; got {select_min_resp!r}")
    if continue_resp not in ("predictive", "uniform"):
        raise ValueError(f"continue_resp must be 'predictive' or 'uniform'; got {continue_resp!r}")
    if not isinstance(episode_gate, bool):
        raise ValueError(f"episode_gate must be True or False; got {episode_gate!r}")
    if int(select_k) < 1:
        raise ValueError(f"select_k must be >= 1; got {select_k!r}")
    if min_component_mass < 0:
        raise ValueError(f"min_component_mass must be >= 0; got {min_component_mass}")
    for name, value in (("lengthscale_init", lengthscale_init), ("mu0_init", mu0_init)):
        if isinstance(value, bool) or not (isinstance(value, (int, float, np.floating, np.integer))
                                           and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0; got {value!r}")
    factors = tuple(warm_lengthscales) if isinstance(warm_lengthscales, (list, tuple)) else None
    if not factors or not all(isinstance(c, (int, float)) and np.isfinite(c) and c > 0 for c in factors):
        raise ValueError(f"warm_lengthscales must be a non-empty sequence of numbers > 0; got {warm_lengthscales!r}")
    if warm_max_points is not None and not _is_int(warm_max_points, 2):
        raise ValueError(f"warm_max_points must be None or an integer >= 2; got {warm_max_points!r}")
    if not (isinstance(warm_start, bool) or warm_start == "best"):
        raise ValueError(f"warm_start must be False, True or 'best'; got {warm_start!r}")
    return dict(
        max_iter=int(max_iter), tol=tol, e_tol=e_tol, max_e_sweeps=int(max_e_sweeps), m_steps=int(m_steps),
        optimizer=optimizer, lr=lr, prune_tol=prune_tol, max_points=max_points, rank_tol=float(rank_tol),
        max_rank=None if max_rank is None else int(max_rank), lowrank_min_points=int(lowrank_min_points),
        restarts=int(restarts), init=init, num_threads=num_threads, lambda_fixed_point=bool(lambda_fixed_point),
        select=select, select_k=int(select_k), select_min_resp=float(select_min_resp), episode_gate=bool(episode_gate),
        continue_resp=continue_resp,
        min_component_mass=float(min_component_mass), init_lengthscales=bool(init_lengthscales),
        lengthscale_init=float(lengthscale_init), mu0_init=float(mu0_init), warm_start=warm_start,
        warm_lengthscales=tuple(float(c) for c in factors),
        warm_max_points=None if warm_max_points is None else int(warm_max_points), progress=progress,
    )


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


def first_rows(groups: np.ndarray) -> np.ndarray:
    """``[G]`` the first row of each group of ``groups [N]`` (labels ``0 … G − 1``, as :func:`as_groups` makes
    them): the row whose responsibilities are the group's."""
    first = np.full(int(groups.max()) + 1, groups.size)
    np.minimum.at(first, groups, np.arange(groups.size))
    return first
