"""The shipped quick studies run end to end and produce their tables and figures."""

from __future__ import annotations

import json

import pytest

from bdi_ppl.config import load_config
from bdi_ppl.study import load_results
from tests.conftest import EXPERIMENTS

#: the quick studies that run in `make test`; each is a shipped config run end to end with ``--quick``
QUICK = ["ch4_wall_wide", "ch4_wall_complex", "ch3_aperture", "ch3_chi_sensitivity", "ch4_demonstrator_calibration",
         "ur5e_shaft_reach", "ur5e_table_sweep", "ur5e_ring_threading_sim", "ur5e_shaft_insertion",
         "metaworld_assembly", "ur5e_shaft_insertion_subjects", "ch3_ring_threading_calibration",
         "ur5e_ring_threading_v1", "ur5e_shaft_reach_ch3_v2", "metaworld_assembly_v2_fig3_7"]
#: earlier versions of a task whose quick section is its successor's (the same methods and loop on an earlier scene):
#: `pytest -m slow` runs them; `make test` runs the successor, and tests/envs/ their scenes and experts.
#: ``metaworld_assembly_fig3_7`` (the wider peg) also runs HG-DAgger, which ``make test`` runs end to end in
#: ``ur5e_ring_threading_sim``'s quick study and tests/test_executors.py's study.
EARLIER = ["ur5e_shaft_reach_ch3", "ur5e_shaft_reach_ch3_v1", "ur5e_ring_threading", "metaworld_assembly_fig3_7"]
#: sweeps whose loop, task and methods a quick study above already runs: ``tableC2_sensitivity`` (two MHGP-BDI
#: variants on ``wall_complex``, the loop and task of ``ch4_wall_complex``; labelled rows as ``ch3_chi_sensitivity``)
SWEEPS = ["tableC2_sensitivity"]
STUDIES = QUICK + [pytest.param(name, marks=pytest.mark.slow) for name in EARLIER + SWEEPS]


@pytest.mark.parametrize("name", STUDIES)
def test_quick_study_end_to_end(quick_study, name):
    folder = quick_study(name)
    cfg, results = load_results(folder)
    expected = load_config(EXPERIMENTS / f"{name}.toml", quick=True)
    assert {(r["label"], r["seed"]) for r in results} == {
        (run["label"], s) for run in expected["runs"] for s in expected["seeds"]}
    table = (folder / "summary.md").read_text()
    for run in expected["runs"]:
        assert f"| {run['label']} |" in table
    for r in results:
        assert r["wall_seconds"] > 0
        if cfg["loop"] == "disturbance":
            its = r["iterations"]
            assert its[0]["mean_disturbance"] == 0.0  # σ²_1 = 0
            assert r["learning_failure"] or r["test_performance"] is not None
            inject = r["hyperparameters"].get("inject", r["method"] == "DART")
            if len(its) > 1 and not inject:
                assert its[1]["mean_disturbance"] == 0.0
        else:
            assert 0.0 <= r["autonomous_success"] <= 1.0
            assert r["expert_actions"] > r["iterations"][0]["cumulative_expert_actions"]
    json.loads((folder / "config.json").read_text())


@pytest.mark.parametrize("name", STUDIES)
def test_quick_study_figures(quick_study, name, tmp_path):
    from paper_figures import draw_all

    folder = quick_study(name)
    paths = draw_all(folder, out=tmp_path)
    assert paths and all(p.exists() and p.stat().st_size > 10_000 for p in paths)


@pytest.mark.parametrize("name", ["ur5e_shaft_reach", "ur5e_table_sweep", "ur5e_shaft_insertion"])
def test_quick_arm_study_skips_the_2d_grids(quick_study, name):
    """A task without a 2-D layout runs through the same study code; its grid artifacts are skipped, with a note."""
    folder = quick_study(name)
    cfg, results = load_results(folder)
    for r in results:
        run_dir = folder / "results" / r["label"] / f"seed{r['seed']}"
        assert (run_dir / "test_trajectories.npz").exists() and (run_dir / "iter1_demos.npz").exists()
        assert not (run_dir / "vector_field.npz").exists()
        assert "vector_field.npz" in (run_dir / "skipped.md").read_text()
