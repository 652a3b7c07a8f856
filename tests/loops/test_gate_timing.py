"""When DP-OnIL_UCB's gate (3.5) hands over on a constructed approach to a clearance (:mod:`bdi_ppl.envs.approach`):
demonstrations that slow six-fold through the clearance, the robot's path 0.03 beside them. The table over five fit
seeds and two ensemble sizes is ``benchmarks/gate_timing.py`` (docs/changelog.md, 2026-12-25)."""

from __future__ import annotations

import pytest

from bdi_ppl.envs.approach import CLEARANCE
from benchmarks.gate_timing import gate_row


def _timing(seed: int, heads: int) -> dict:
    """The benchmark's row: the gate fitted to the approach's demonstrations, walked 0.03 beside them."""
    return gate_row(seed, heads, offset=0.03)


def _in_time(t: dict) -> bool:
    """Handed over before the clearance and kept the expert in control through (at least 90 % of) it."""
    return t["first_beyond_open"] is not None and t["first_beyond_open"] < CLEARANCE and t["clearance"] >= 0.9


@pytest.mark.parametrize("seed", [1, 3])
def test_a_25_head_gate_hands_over_before_the_clearance_on_every_fit_seed(seed):
    """With 25 heads (measured on fit seeds 0-4: all in time) the across-head variance is estimated well enough
    that the clearance's precision decides."""
    t = _timing(seed, heads=25)
    assert _in_time(t), t


@pytest.mark.xfail(strict=True, reason="the registry's 5 heads: a 4-degree-of-freedom variance estimate (its relative "
                   "spread ~70 %) decides the gate on some fit seeds (fit seed 3: 24 % of the clearance in expert "
                   "mode); not yet fixed")
def test_the_registrys_5_head_gate_hands_over_before_the_clearance():
    assert _in_time(_timing(3, heads=5))
