"""The docs' method pages are written from the registry: one per row, each default in its table."""

from __future__ import annotations

from bdi_ppl.methods import LOOPS, get_method, list_methods
from paper_figures.method_pages import PAGES, page


def test_every_registry_row_has_a_page_with_its_defaults() -> None:
    for loop in LOOPS:
        for name in list_methods(loop):
            assert (loop, name) in PAGES, (loop, name)
            text = page(loop, name)
            for key in get_method(loop, name).defaults:
                assert f"| `{key}` |" in text, (loop, name, key)


def test_a_deviation_from_the_thesis_is_marked() -> None:
    # the registry's mixtures start EM warm; the thesis (C.2.1) starts cold
    assert "| `warm_start` | `True` | `False` | **deviates**" in page("disturbance", "MHGP-BDI")
