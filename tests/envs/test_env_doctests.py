"""The ``>>>`` examples in the env modules' docstrings run and are right."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["bdi_ppl.envs", "bdi_ppl.envs.geometry", "bdi_ppl.envs.layouts", "bdi_ppl.envs.task",
           "bdi_ppl.envs.experts", "bdi_ppl.envs.wrappers", "bdi_ppl.envs.rollout", "bdi_ppl.envs.render",
           "bdi_ppl.envs.metrics", "bdi_ppl.envs.registry", "bdi_ppl.envs.subjects"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
