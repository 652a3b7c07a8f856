"""Argument checks shared by the constructors (models, gates, loops, layouts).

Each returns the value normalised (``int``, ``float``, ``bool``, a tuple) or raises a ``ValueError`` /
``TypeError`` that names the argument and says what was expected (DESIGN.md, "Errors"). The study runner
validates a config by building what it names (:mod:`bdi_ppl.study_checks`), so these are also the checks a
config's values meet before a study starts.

>>> check_int("batch_size", 64)
64
>>> check_number("lr", 1e-3, low=0.0, low_open=True)
0.001
>>> check_int("num_iterations", "five")
Traceback (most recent call last):
...
ValueError: num_iterations must be an integer ≥ 1; got 'five'
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any

import numpy as np

__all__ = ["check_int", "check_number", "check_bool", "check_choice", "check_sizes", "check_optional_int"]


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    """``value`` as an int ≥ ``minimum`` (a bool or a float such as ``2.0`` is not an integer)."""
    if not _is_int(value) or value < minimum:
        raise ValueError(f"{name} must be an integer ≥ {minimum}; got {value!r}")
    return int(value)


def check_optional_int(name: str, value: Any, minimum: int = 1) -> int | None:
    """``None``, or :func:`check_int`."""
    if value is None:
        return None
    if not _is_int(value) or value < minimum:
        raise ValueError(f"{name} must be None or an integer ≥ {minimum}; got {value!r}")
    return int(value)


def check_number(name: str, value: Any, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a finite float within ``[low, high]`` (``low_open`` / ``high_open``: that end excluded)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    ok = ok and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        lo = "" if low is None else f"{'>' if low_open else '≥'} {low:g}"
        hi = "" if high is None else f"{'<' if high_open else '≤'} {high:g}"
        bound = " and ".join(b for b in (lo, hi) if b)
        raise ValueError(f"{name} must be a finite number{' ' + bound if bound else ''}; got {value!r}")
    return float(value)


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is ``True`` or ``False`` (not ``1``, ``"yes"``)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false; got {value!r}")
    return bool(value)


def check_choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` if it is one of ``choices`` (compared by type too: ``1`` is not ``True``)."""
    if not any(type(value) is type(c) and value == c for c in choices):
        raise ValueError(f"{name} must be one of {list(choices)}; got {value!r}")
    return value


def check_sizes(name: str, value: Any) -> tuple[int, ...]:
    """A non-empty list/tuple of integers ≥ 1 (hidden layer sizes) as a tuple."""
    if not isinstance(value, (list, tuple)) or not value or not all(_is_int(v) and v >= 1 for v in value):
        raise ValueError(f"{name} must be a non-empty list of integers ≥ 1; got {value!r}")
    return tuple(int(v) for v in value)
