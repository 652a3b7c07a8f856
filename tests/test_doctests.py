"""The ``>>>`` examples in the package's docstrings (outside ``bdi_ppl.envs``, which
``tests/envs/test_env_doctests.py`` covers) run and are right."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import bdi_ppl


def _modules_with_examples() -> list[str]:
    out = []
    for info in pkgutil.walk_packages(bdi_ppl.__path__, "bdi_ppl."):
        if info.name.startswith("bdi_ppl.envs"):
            continue
        tests = doctest.DocTestFinder().find(importlib.import_module(info.name))
        if any(t.examples for t in tests):
            out.append(info.name)
    return out


MODULES = _modules_with_examples()


def test_modules_are_found():
    assert "bdi_ppl.mhgp.model" in MODULES and "bdi_ppl.config" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
