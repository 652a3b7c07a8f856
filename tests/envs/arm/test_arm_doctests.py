"""The ``>>>`` examples in the arm modules' docstrings run and are right."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["bdi_ppl.envs.arm.kinematics", "bdi_ppl.envs.arm.model", "bdi_ppl.envs.arm.controller",
           "bdi_ppl.envs.arm.shaft_reach", "bdi_ppl.envs.arm.shaft_reach_expert", "bdi_ppl.envs.arm.table_sweep",
           "bdi_ppl.envs.arm.table_sweep_expert", "bdi_ppl.envs.arm.ring_threading",
           "bdi_ppl.envs.arm.ring_threading_expert", "bdi_ppl.envs.arm.ring_threading_sim_expert",
           "bdi_ppl.envs.arm.shaft_insertion",
           "bdi_ppl.envs.arm.shaft_insertion_expert"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
