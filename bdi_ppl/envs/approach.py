"""A constructed approach to a clearance, for checking when an on-policy gate (3.5) hands over.

Demonstrations (:func:`approach_demos`) run along ``x`` from 0 to :data:`END` at ``y ≈ 0``: :data:`OPEN_SPEED` a
step in the open and :data:`SLOW_SPEED` from :data:`APPROACH` on, as a risk-sensitive demonstrator slows before and
through a clearance (``x ≥`` :data:`CLEARANCE`), with motor noise a tenth of the speed. :func:`gate_timing` walks a
gate along a path beside them and reports where it hands control to the expert. ``benchmarks/gate_timing.py``
tabulates it by ensemble size and fit seed.

>>> s, a, v = approach_demos(seed=0, n=2)
>>> s.shape[1], a.shape[1], bool((v[s[:, 0] >= CLEARANCE] < 0.1).all())
(2, 2, True)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bdi_ppl.checks import check_int, check_number

__all__ = ["APPROACH", "CLEARANCE", "END", "OPEN", "OPEN_SPEED", "SLOW_SPEED", "approach_demos", "gate_timing"]

#: the open space ends, the approach (slow) starts, the clearance starts, the path ends (x)
OPEN, APPROACH, CLEARANCE, END = 5.0, 7.0, 8.0, 10.0
#: the demonstrator's speed in the open and from the approach on (units a step)
OPEN_SPEED, SLOW_SPEED = 0.5, 0.08


def approach_demos(seed: int = 0, n: int = 5, spread: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` demonstrations: ``(states [N, 2], actions [N, 2], speeds [N])`` (the speed is the action's norm). Each
    starts at ``y ~ N(0, spread²)`` and steers back to ``y = 0``; the actions carry Gaussian motor noise of a tenth of
    the speed."""
    n = check_int("n", n, 1)
    spread = check_number("spread", spread, low=0.0)
    rng = np.random.default_rng(seed)
    states, actions = [], []
    for _ in range(n):
        x, y = 0.0, rng.normal(0.0, spread)
        while x < END:
            speed = OPEN_SPEED if x < APPROACH else SLOW_SPEED
            a = np.array([speed, -0.5 * y]) + rng.normal(0.0, 0.1 * speed, 2)
            states.append([x, y])
            actions.append(a)
            x, y = x + a[0], y + a[1]
    s, a = np.array(states), np.array(actions)
    return s, a, np.linalg.norm(a, axis=1)


def gate_timing(gate: Callable[[np.ndarray], bool], offset: float, points: int = 101) -> dict[str, float | None]:
    """Walk ``gate`` (``state [2] -> bool``, True = expert mode) along ``points`` states from ``x = 0`` to
    :data:`END` at ``y = offset``: the share of the states it hands to the expert in the open (``x <`` :data:`OPEN`),
    on the approach and in the clearance, and the first ``x`` beyond :data:`OPEN` where it does (``None``: none)."""
    offset = check_number("offset", offset)
    xs = np.linspace(0.0, END, check_int("points", points, 2))
    g = np.array([bool(gate(np.array([x, offset]))) for x in xs])
    beyond = xs[(xs >= OPEN) & g]
    return {"open": float(g[xs < OPEN].mean()), "approach": float(g[(xs >= APPROACH) & (xs < CLEARANCE)].mean()),
            "clearance": float(g[xs >= CLEARANCE].mean()), "first_beyond_open": float(beyond.min()) if beyond.size
            else None}
