"""Shared plumbing of the package's ArviZ exports (:mod:`~bdi_ppl.mhgp.diagnostics.arviz`,
:mod:`~bdi_ppl.models.arviz_export`): argument checks, one seeded ``numpy`` Generator per chain, named
datasets per group, and :func:`varying_var_names` (the variables ArviZ's convergence diagnostics are
defined for).

Chains are independent streams of independent draws: chain ``c`` draws from
``numpy.random.default_rng(SeedSequence(seed).spawn(chains)[c])``, so a seed reproduces every draw and no
global RNG (numpy, torch or Pyro) is read or changed.

>>> import numpy as np
>>> [g.standard_normal() for g in chain_rngs(0, 2)] == [g.standard_normal() for g in chain_rngs(0, 2)]
True
>>> check_draws(0, 4)
Traceback (most recent call last):
...
ValueError: num_samples must be an integer >= 1; got 0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import arviz as az
import numpy as np
import xarray as xr

__all__ = ["check_draws", "chain_rngs", "check_points", "dataset", "varying_var_names", "netcdf_attrs"]


def check_draws(num_samples: object, chains: object) -> tuple[int, int]:
    """``(num_samples, chains)`` as ints, or a ``ValueError`` naming the bad argument."""
    for name, val in (("num_samples", num_samples), ("chains", chains)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {val!r}")
    return int(num_samples), int(chains)


def chain_rngs(seed: int | None, chains: int, streams: int = 1) -> list[list[np.random.Generator]] | list:
    """One independent ``numpy`` Generator per chain, from ``SeedSequence(seed).spawn(chains)``.

    With ``streams > 1``: a list of ``streams`` such lists; stream 0 is the chains' own seeds, stream
    ``k ≥ 1`` the ``k``-th child each chain's seed spawns (so adding a stream never changes stream 0).
    """
    children = np.random.SeedSequence(seed).spawn(chains)
    if streams == 1:
        return [np.random.default_rng(c) for c in children]
    extra = [c.spawn(streams - 1) for c in children]
    return [[np.random.default_rng(c) for c in children]] + [
        [np.random.default_rng(e[k]) for e in extra] for k in range(streams - 1)
    ]


def check_points(points: object, width: int, name: str = "points") -> np.ndarray | None:
    """``points`` as a finite float64 ``[P, width]`` array (``None`` passes through), else ``ValueError``."""
    if points is None:
        return None
    X = np.asarray(points, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != width or X.shape[0] < 1:
        raise ValueError(f"{name} must be a [P, {width}] array of states (P >= 1); got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} contains NaN or inf")
    return X


def netcdf_attrs(attrs: Mapping[str, object]) -> dict[str, object]:
    """Attributes a netCDF file can hold: bools become ints, ``None`` becomes ``"none"``, sequences are
    joined by commas."""
    out: dict[str, object] = {}
    for key, val in attrs.items():
        if isinstance(val, (bool, np.bool_)):
            val = int(val)
        elif val is None:
            val = "none"
        elif isinstance(val, (list, tuple)):
            val = ",".join(str(v) for v in val)
        out[key] = val
    return out


def dataset(
    data: Mapping[str, np.ndarray],
    dims: Mapping[str, Sequence[str]],
    coords: Mapping[str, Sequence],
    attrs: Mapping[str, object],
    chained: bool = True,
) -> xr.Dataset:
    """One InferenceData group: ``data`` arrays ``[chain, draw, *shape]`` (``chained``) or ``[*shape]``,
    every dimension named by ``dims`` (ArviZ's ``dict_to_dataset``, per group, so a name such as ``a`` can
    have different dims in different groups)."""
    used = {d for v in data for d in dims.get(v, ())}
    return az.dict_to_dataset(
        dict(data),
        attrs=netcdf_attrs(attrs),
        coords={k: v for k, v in coords.items() if k in used},
        dims={k: list(v) for k, v in dims.items() if k in data},
        default_dims=None if chained else [],
        index_origin=0,
    )


def varying_var_names(idata: az.InferenceData, group: str = "posterior") -> list[str]:
    """Names of the variables in ``group`` whose every element varies across the draws.

    ArviZ's ``r_hat`` is undefined for a variable that is constant over the draws (a point estimate
    repeated, such as a MAP hyperparameter, or an assignment ``z_n`` whose responsibility is one-hot):
    ``az.summary`` then reports ``nan`` with NumPy's ``RuntimeWarning: invalid value encountered``.
    ``az.summary(idata, var_names=varying_var_names(idata))`` summarises the others without warnings.

    >>> import arviz as az, numpy as np
    >>> idata = az.from_dict(posterior={"x": np.arange(8.0).reshape(2, 4), "c": np.ones((2, 4))})
    >>> varying_var_names(idata)
    ['x']
    """
    ds = idata[group]
    out = []
    for name, da in ds.data_vars.items():
        vals = da.values.reshape(da.sizes["chain"] * da.sizes["draw"], -1)
        if vals.shape[0] > 1 and np.all(vals.max(0) > vals.min(0)):
            out.append(str(name))
    return out
