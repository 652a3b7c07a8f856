"""The docs' results pages are generated: regenerating one from the committed study folders gives the committed page."""

from __future__ import annotations

from pathlib import Path

import pytest

from paper_figures.results import ITEMS, ROOT, render_item, write_pages

DOCS = ROOT / "docs" / "results"


@pytest.mark.parametrize("slug", ["figure_3_7", "table_c_1"])
def test_a_page_regenerates_as_committed(slug: str) -> None:
    item = next(i for i in ITEMS if i.slug == slug)
    assert render_item(item, DOCS) == (DOCS / f"{slug}.md").read_text(encoding="utf-8")


def test_every_item_has_a_committed_page_and_its_folders_exist() -> None:
    for item in ITEMS:
        assert (DOCS / f"{item.slug}.md").exists(), item.slug
        for rel, config in item.folders:
            assert (ROOT / rel / "meta.json").exists(), rel
            assert (ROOT / config).exists(), config


def test_a_readme_without_markers_is_refused(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no table here\n")
    with pytest.raises(ValueError, match="readme"):
        write_pages(tmp_path / "results", readme=readme)


def test_the_readme_table_is_the_generated_one() -> None:
    """The README's results-at-a-glance table is what ``glance_rows`` writes from the folders (so every number in it
    is a folder's), and Table 3.2's row compares interventions with EnsembleDAgger's, as the thesis does."""
    from paper_figures.results import glance_rows

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    rows = glance_rows()
    assert "\n".join(rows) in readme
    row = next(r for r in rows if r.startswith("| Table 3.2 |"))
    item = next(i for i in ITEMS if i.slug == "table_3_2")
    assert row.count("EnsembleDAgger ") == 1 + len(item.folders)  # the thesis cell and one comparison per folder


def test_the_thesis_numbers_come_from_the_shipped_config_over_the_folders_record():
    """A folder recorded its config's ``[thesis]`` when it ran; the shipped config of the same name may carry more of
    the thesis's numbers (Table 4.4's per method), and the compare table sets them beside ours."""
    from paper_figures.compare import thesis_numbers

    recorded = {"name": "ur5e_shaft_reach", "thesis": {"summary": "as recorded", "extra": 1}}
    t = thesis_numbers(recorded)
    assert t["extra"] == 1  # the folder's own entries stay
    assert t["test_performance"]["MHGP-BDI"] == 1.0 and t["test_performance"]["DART"] == "N/A"  # Table 4.4
    assert t["demo_success"]["MGP-BDI"] == 0.2
    assert thesis_numbers({"name": "no_such_study", "thesis": {"summary": "x"}}) == {"summary": "x"}
    assert thesis_numbers({"thesis": {}}) == {}


def test_a_page_s_command_reruns_what_its_folder_holds() -> None:
    """A folder that ran some of its config's methods, on other seeds or with other hyperparameters gets the options
    that reproduce it; a folder that ran the config as shipped gets none."""
    from paper_figures.results import command_options

    ring = "experiments/ur5e_ring_threading_v1.toml"
    assert command_options(ROOT / "studies/ur5e_ring_threading_v1_seeds012", ring) == (
        " --methods BC EnsembleDAgger DP-OnIL_UCB --set 'seeds=[0, 1, 2]'")
    assert command_options(ROOT / "studies/ur5e_ring_threading_v1_continue", ring) == (
        " --methods BC EnsembleDAgger DP-OnIL_UCB --set 'seeds=[0, 1, 2]'"
        " --set 'hyperparameters.BC.continue_fits=true'"
        " --set 'hyperparameters.DP-OnIL_UCB.continue_fits=true'"
        " --set 'hyperparameters.EnsembleDAgger.continue_fits=true'")
    assert command_options(ROOT / "studies/robot_suite/ur5e_ring_threading_v1", ring) == ""
