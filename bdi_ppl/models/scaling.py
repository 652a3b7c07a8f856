"""Input / output scaling and array checks shared by every model of the package.

:class:`Scaler` standardises per column, ``z = (x − mean) / std``, with an optional floor on a varying column's
scale (the chapter-3 networks' ``input_std_floor``, checked by :func:`std_floor`); :func:`as_float_array` turns a
user's argument into a finite float64 array or raises an error that names it.

>>> import numpy as np
>>> sc = Scaler.fit(np.array([[0.0, 1.0], [2.0, 1.0]]))
>>> sc.transform(np.array([[1.0, 1.0]])).tolist()
[[0.0, 0.0]]
>>> Scaler.fit(np.array([[0.0], [1e-4]]), min_std=0.01).std.tolist()
[0.01]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["CONSTANT_STD", "Scaler", "as_float_array", "std_floor"]


def as_float_array(name: str, x: object, ndim: int, cols: int | None = None) -> np.ndarray:
    """``x`` as a finite float64 array of ``ndim`` dims (and ``cols`` columns), else ``ValueError``."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be a numeric array; got {type(x).__name__}") from err
    if arr.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array; got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    if cols is not None and ndim >= 2 and arr.shape[1] != cols:
        raise ValueError(f"{name} must have {cols} columns; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


#: a column whose std is below this is constant (:class:`Scaler` does not scale it)
CONSTANT_STD = 1e-8


def std_floor(value: float) -> float:
    """A model's ``input_std_floor`` checked: a finite number ≥ 0 (state units; :class:`Scaler`'s ``min_std``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
            math.isfinite(value) and value >= 0):
        raise ValueError(f"input_std_floor must be a finite number >= 0 (state units); got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Scaler:
    """Per-column standardisation ``z = (x − mean) / std`` (a ``std`` below ``CONSTANT_STD`` = 1e-8 → 1: the column is
    constant).

    Models standardise inputs (and regression outputs) with a scaler fitted on their training data and
    undo it on prediction; the scaler is stored on the model (``model.x_scaler``, ``model.y_scaler``).

    ``min_std`` (the models' ``input_std_floor``) floors the scale of a column that varies, in the column's own
    units: ``std ← max(std, min_std)``. A column that barely varies in the training data (the UR5e's wrist joint,
    held at −π/2 by the orientation control: a spread of 10⁻⁴ rad) is otherwise stretched to unit spread, and a
    drift of a few mrad at test time, which carries no information about the task, becomes an input many spreads out
    (README, "Chapter 3 on the simulated robot tasks", "With an input-scale floor").
    """

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, min_std: float | np.ndarray = 0.0) -> Scaler:
        """:param x: data ``[N, Q]``.
        :param min_std: a floor on each varying column's scale (≥ 0; a scalar or one per column)."""
        x = np.asarray(x, dtype=np.float64)
        floor = np.asarray(min_std, dtype=np.float64)
        if not (np.all(np.isfinite(floor)) and np.all(floor >= 0)) or floor.ndim > 1 or (
                floor.ndim == 1 and floor.shape[0] != x.shape[-1]):
            raise ValueError(f"min_std must be a finite number >= 0 or one per column ({x.shape[-1]}); "
                             f"got {min_std!r}")
        std = x.std(axis=0)
        std = np.where(std < CONSTANT_STD, 1.0, np.maximum(std, floor))
        return cls(mean=x.mean(axis=0), std=std)

    def transform(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.std

    def inverse(self, z: np.ndarray) -> np.ndarray:
        return z * self.std + self.mean

    def inverse_var(self, v: np.ndarray) -> np.ndarray:
        return v * self.std**2
