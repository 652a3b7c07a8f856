"""One smoke test per figure script: ``main(args)`` on a quick run folder returns the data it drew."""

from __future__ import annotations

import argparse
import importlib

import numpy as np
import pytest

CASES = [("fig4_7", "ch4_wall_wide"), ("fig4_5", "ch4_wall_wide"), ("fig4_6", "ch4_wall_complex"),
         ("fig3_3", "ch3_aperture"), ("fig3_4", "ch3_aperture"), ("fig3_5", "ch3_aperture"),
         ("fig3_5", "ch3_chi_sensitivity")]


@pytest.mark.parametrize("module, study", CASES, ids=[f"{m}-{s}" for m, s in CASES])
def test_figure_script(quick_study, tmp_path, module, study):
    mod = importlib.import_module(f"paper_figures.{module}")
    out = tmp_path / f"{module}.png"
    data = mod.main(argparse.Namespace(run_folder=str(quick_study(study)), out=str(out)))
    assert out.exists() and data["path"] == out
    if module == "fig4_7":
        assert set(data["demo_success"]) == {"BC", "MGP-BC", "MHGP-BDI"} and data["curves"]
    if module == "fig4_5":
        dens = data["MHGP-BDI"]
        assert np.all(dens >= 0) and dens.max() > 0
        from paper_figures._common import RunFolder

        run = RunFolder(quick_study(study))
        with np.load(run.artifact("MHGP-BDI", 0, "start_prediction.npz")) as z:
            assert z["mean"].shape == (5, 2) and z["weights"].shape == (5,)  # every component, not one
            assert abs(z["weights"].sum() - 1.0) < 1e-6
    if module == "fig3_3":
        u = data["uncertainty"]
        assert np.nanmin(u) == 0.0 and np.nanmax(u) == 1.0  # normalised near the demonstrations
        assert np.isnan(u).mean() > 0.5  # most of the grid is far from three demonstrations: greyed out
        assert "precision" in data and data["precision_aperture_ratio"] > 0
    if module == "fig3_5" and study == "ch3_chi_sensitivity":
        assert set(data["sweep"]) == {"EnsembleDAgger", "DP-OnIL_UCB"}
        for rec in data["sweep"].values():  # a larger fixed χ leaves fewer training states above it
            lo, hi = (np.mean([s for c, s in zip(rec["chi"], rec["share"], strict=True) if c == v])
                      for v in (1e-5, 1e-3))
            assert 0.0 <= hi <= lo <= 1.0
        assert "χ = 1e-05" in data["quantiles"] and "| DP-OnIL_UCB |" in data["quantiles"]


def test_mixture_density_integrates_to_one():
    from paper_figures.fig4_5 import mixture_density

    x = np.linspace(-10, 10, 4001)
    d = mixture_density(x, np.array([[-2.0, 0], [3.0, 0]]), np.array([[0.5, 1], [1.0, 1]]), np.array([0.3, 0.7]))
    assert abs(np.trapezoid(d, x) - 1.0) < 1e-6
    assert d[np.argmin(abs(x + 2))] > d[np.argmin(abs(x))]  # bimodal: a dip between the modes


def test_r_squared():
    from paper_figures.fig3_5 import r_squared

    assert r_squared(np.arange(5), 2 * np.arange(5) + 1) == pytest.approx(1.0)
    assert np.isnan(r_squared(np.arange(5), np.ones(5)))


@pytest.mark.parametrize("study", ["ch3_aperture", "ch4_wall_wide"])
def test_compare_table(quick_study, tmp_path, study):
    from paper_figures import compare

    out = tmp_path / "compare.md"
    data = compare.main(argparse.Namespace(run_folder=str(quick_study(study)), out=str(out)))
    text = out.read_text()
    assert text == data["table"] + "\n"
    if study == "ch3_aperture":
        assert "| DP-OnIL_UCB |" in text and "| 96 |" in text  # the thesis's number beside ours
    else:
        assert "| MHGP-BDI |" in text and "Thesis:" in text and "first 10 tests" in text
        assert "p vs MHGP-BDI (demo / task)" in text
        # the quick study's 3 test episodes: the first-10 rate is over all of them, so it equals the rate
        for ok in data.values():
            if isinstance(ok, list):
                for r in ok:
                    assert compare.first_tests(r) == pytest.approx(r["test_performance"])
    folder = quick_study(study)
    data = compare.main(argparse.Namespace(run_folder=str(folder), out=None))  # default: beside the figures
    assert (folder / "figures" / "compare.md").read_text() == data["table"] + "\n"
    # a folder without the proposed method yet (a study still running) names it as missing, with no p-values
    ref = "DP-OnIL_UCB" if study == "ch3_aperture" else "MHGP-BDI"
    data = compare.main(argparse.Namespace(run_folder=str(_without(folder, ref, tmp_path)), out=str(out)))
    assert f"p vs {ref} (none in this folder yet)" in data["table"] and f"| {ref} |" not in data["table"]


def _without(folder, method, tmp_path):
    """A copy of run folder ``folder`` without ``method``'s results."""
    import shutil

    copy = tmp_path / f"without_{method}"
    shutil.copytree(folder, copy)
    shutil.rmtree(copy / "results" / method)
    for p in (copy / "results").glob(f"{method}*.json"):
        p.unlink()
    return copy


def test_calibration_table(quick_study, tmp_path):
    """The calibration report on a tiny sweep: one row per variant, the expert measured on each."""
    from paper_figures import calibration

    out = tmp_path / "calibration.png"
    rows = calibration.main(argparse.Namespace(run_folder=str(quick_study("ch3_aperture_calibration")),
                                               out=str(out), expert_episodes=5))
    assert [r["variant"] for r in rows] == ["inertia_alpha=1.0, observe_velocity=True, velocity_gain=1.0",
                                            "inertia_alpha=0.2, observe_velocity=True, velocity_gain=1.0"]
    for r in rows:
        assert 0.0 <= r["autonomous_mean"] <= 1.0 and r["seeds"] == 1
        assert r["expert_success"] == 1.0  # the seeing expert handles both (5 episodes each)
        assert sum(r["terminations"].values()) == 3  # the final test's 3 episodes
        assert len(r["curve"]) == 2 and r["test_distance"] >= 0  # iterations 0 and 1; iter0_demos saved
    table = out.with_suffix(".md").read_text()
    assert "inertia_alpha=0.2, observe_velocity=True, velocity_gain=1.0" in table and out.exists()
    with pytest.raises(ValueError, match="expert-episodes"):
        calibration.main(argparse.Namespace(run_folder=str(quick_study("ch3_aperture_calibration")),
                                            out=str(out), expert_episodes=0))


def test_handovers_table(quick_study, tmp_path):
    from paper_figures import handovers

    out = tmp_path / "handovers.md"
    rows = handovers.main(argparse.Namespace(run_folder=str(quick_study("ch3_aperture")), out=str(out),
                                             margin=1.0, far=1.0))
    assert {r["label"] for r in rows} == {"DAgger", "EnsembleDAgger", "DP-OnIL_UCB"}
    for r in rows:
        assert 0.0 <= r["expert_share_near"] <= 1.0 and 0.0 <= r["expert_share_elsewhere"] <= 1.0
        assert 0 <= r["failed_in_auto"] <= r["failed"] <= r["episodes"]
        assert r["auto_steps"] > 0 and 0.0 <= r["auto_far_share"] <= 1.0  # measured against iter0_demos
    assert "| DP-OnIL_UCB |" in out.read_text()
    with pytest.raises(ValueError, match="on-policy"):
        handovers.main(argparse.Namespace(run_folder=str(quick_study("ch4_wall_wide")), out=str(out),
                                          margin=1.0, far=1.0))


def test_precision_inputs_table(quick_study, tmp_path):
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import run_episode
    from paper_figures import precision_inputs

    out = tmp_path / "precision_inputs.md"
    rows = precision_inputs.main(argparse.Namespace(run_folder=str(quick_study("ch3_aperture")), out=str(out),
                                                    seeds=1))
    assert [r["inputs"] for r in rows] == ["full state"] and "vel_corr" not in rows[0]  # v0 states are (x, y)
    assert -1.0 <= rows[0]["pos_corr"] <= 1.0 and rows[0]["pos_change"] >= 0.0
    assert "| full state | 1 |" in out.read_text()
    # aperture-v1 states (x, y, v_x, v_y): the position model is untouched by a velocity shuffle
    env = make_task("aperture_v1")
    expert = make_expert(env, np.random.default_rng(0))
    demos = Demonstrations.concatenate([run_episode(env, expert, seed=s)[0] for s in range(3)])
    rows = precision_inputs.seed_rows(demos, seed=0)
    assert [r["inputs"] for r in rows] == ["full state", "position (x, y)"]
    assert rows[1]["vel_change"] == 0.0 and rows[1]["vel_corr"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="on-policy"):
        precision_inputs.main(argparse.Namespace(run_folder=str(quick_study("ch4_wall_wide")), out=str(out), seeds=1))


def test_kappa_sweep_table(quick_study, tmp_path):
    from paper_figures import kappa_sweep

    out = tmp_path / "kappa_sweep.png"
    rows = kappa_sweep.main(argparse.Namespace(run_folder=str(quick_study("ch4_demonstrator_calibration")),
                                               out=str(out), expert_episodes=3, margin=1.0))
    assert [(r["method"], r["value"]) for r in rows] == [("DART", 0.1), ("DART", 0.4)]
    for r in rows:
        assert 0.0 <= r["demo_all"] <= 1.0 and 0.0 <= r["demo_final"] <= 1.0 and 0.0 <= r["performance"] <= 1.0
        assert 0.0 <= r["expert_success"] <= 1.0 and r["seeds"] == 1
        assert r["near_level"] > 0 and r["away_level"] > 0  # DART injects at iteration 2
    assert out.exists() and "| DART | 0.4 |" in out.with_suffix(".md").read_text()
    with pytest.raises(ValueError, match="disturbance"):
        kappa_sweep.main(argparse.Namespace(run_folder=str(quick_study("ch3_aperture")), out=str(out),
                                            expert_episodes=3, margin=1.0))


def test_precision_clearance_table(tmp_path):
    from paper_figures import precision_clearance

    out = tmp_path / "pc.png"
    rows = precision_clearance.main(argparse.Namespace(tasks=["aperture_v1"], demos=3, seed=0, out=str(out)))
    assert [r["inputs"] for r in rows] == ["full state", "position (x, y)"]
    for r in rows:
        assert r["speed_rho"] > 0  # the expert is slower where the clearance is small: a property of the data
        assert -1.0 <= r["ucb_rho"] <= 1.0 and -1.0 <= r["mu_rho"] <= 1.0
        assert r["mu"].shape == r["clearance"].shape == (r["points"],)
    assert out.exists() and "| aperture_v1 | position (x, y) |" in out.with_suffix(".md").read_text()
    with pytest.raises(ValueError, match="tasks"):
        precision_clearance.main(argparse.Namespace(tasks=["nope"], demos=3, seed=0, out=str(out)))
    with pytest.raises(ValueError, match="demos"):
        precision_clearance.main(argparse.Namespace(tasks=["aperture"], demos=0, seed=0, out=str(out)))


def test_routes_table(quick_study, tmp_path):
    from paper_figures import routes

    folder = quick_study("ch4_wall_complex")
    out = tmp_path / "routes.md"
    data = routes.main(argparse.Namespace(run_folder=str(folder), out=str(out)))
    assert set(data) == {"MGP-BC", "MGP-BDI", "MHGP-BDI"}
    names = {"none"} | {a.name for a in __import__("bdi_ppl.envs", fromlist=["get_layout"]).get_layout(
        "wall_complex").apertures}
    for count in data.values():
        assert sum(count.values()) > 0
        assert all(set(route.split(" → ")) <= names for route in count)
    assert "| MHGP-BDI |" in out.read_text()


def test_routes_table_on_a_robot_task(quick_study, tmp_path):
    """No 2-D layout: the registry's route hook names the target each stored test ended at, or 'neither'."""
    from paper_figures import routes
    from paper_figures._common import npz_list

    folder = quick_study("ur5e_shaft_reach")
    out = tmp_path / "routes.md"
    data = routes.main(argparse.Namespace(run_folder=str(folder), out=str(out)))
    run = routes.RunFolder(folder)
    for label, count in data.items():
        assert set(count) <= {"target 0", "target 1", "neither"}
        stored = sum(len(npz_list(run.artifact(label, r["seed"], "test_trajectories.npz")))
                     for r in run.by_label[label])
        assert sum(count.values()) == stored > 0
    assert "route hook" in out.read_text()
    with pytest.raises(ValueError, match="neither a 2-D layout nor a route hook"):
        routes.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_reach_ch3_v2")), out=str(out)))


def test_subjects_report(quick_study, tmp_path):
    """Table 4.5 on the quick four-subjects study: one value per (method, subject), mean ± std over subjects
    (population std), the thesis's numbers beside them, a PNG."""
    from paper_figures import subjects

    out = tmp_path / "subjects.png"
    data = subjects.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_insertion_subjects")),
                                            out=str(out)))
    assert data["methods"] == ["MGP-BC", "MHGP-BDI"] and data["subjects"] == ["subject_a", "subject_d"]
    for key in ("final_demo_success", "test_performance"):
        for m in data["methods"]:
            assert set(data["values"][key][m]) == {"subject_a", "subject_d"}
            assert all(0.0 <= v <= 1.0 for v in data["values"][key][m].values())
    table = out.with_suffix(".md").read_text()
    assert "| subject_a |" in table and "| MGP-BC |" in table and "40.0 ± 15.8" in table  # the thesis's MGP-BC
    assert out.exists() and out.stat().st_size > 10_000
    assert subjects._ms([0.5, 0.3, 0.6, 0.2], 100) == "40.0 ± 15.8"  # the thesis's Table 4.5 arithmetic
    assert subjects.method_key("DP-OnIL_UCB subject=subject_b") == "DP-OnIL_UCB"
    with pytest.raises(ValueError, match="no expert.subject"):
        subjects.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_insertion")), out=str(out)))


def test_handovers_on_a_robot_task(quick_study, tmp_path):
    """No 2-D layout: near a clearance is the registry's near hook, distances in m over the row's pos_dims."""
    from paper_figures import handovers

    out = tmp_path / "handovers.md"
    rows = handovers.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_reach_ch3_v2")), out=str(out),
                                             margin=1.0, far=None))
    assert len(rows) == 8
    gated = [r for r in rows if not r["label"].startswith("BC")]
    assert any(r["expert_share_near"] < 1.0 for r in gated)  # the gated methods let the robot drive somewhere
    for r in rows:
        assert 0.0 <= r["expert_share_near"] <= 1.0 and 0 <= r["failed_in_auto"] <= r["failed"] <= r["episodes"]
    text = out.read_text()
    assert "near hook" in text and "0.01 m" in text
    with pytest.raises(ValueError, match="far must be a positive distance in m"):
        handovers.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_reach_ch3_v2")), out=str(out),
                                          margin=1.0, far=-1.0))


def test_handovers_counts_the_gate_s_stretches(quick_study, tmp_path):
    from paper_figures import handovers

    np.testing.assert_array_equal(handovers.expert_stretches(np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)), [2, 1, 3])
    assert handovers.expert_stretches(np.zeros(4, bool)).size == 0
    np.testing.assert_array_equal(handovers.expert_stretches(np.ones(3, bool)), [3])
    rows = handovers.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_reach_ch3_v2")),
                                             out=str(tmp_path / "h.md"), margin=1.0, far=None))
    for r in rows:
        if r["label"].startswith("BC"):  # BC's episodes are all expert-driven: one hand-over, one long stretch
            assert r["handovers_per_episode"] == 1.0 and r["short_stretch_share"] == 0.0
        else:
            assert r["handovers_per_episode"] >= 0.0
            assert np.isnan(r["short_stretch_share"]) or 0.0 <= r["short_stretch_share"] <= 1.0
    assert "hand-overs per episode" in (tmp_path / "h.md").read_text()


@pytest.mark.parametrize("name", ["ur5e_shaft_reach_ch3_v2", "ur5e_shaft_reach"])
def test_test_ends_table(quick_study, tmp_path, name):
    """Both loops: the final test's terminations add up to its episodes; the stored tests split into ended and
    timed out, each trajectory judged against the task's time limit."""
    from bdi_ppl.study import load_results
    from paper_figures import test_ends
    from paper_figures._common import npz_list

    folder = quick_study(name)
    out = tmp_path / "test_ends.md"
    rows = test_ends.main(argparse.Namespace(run_folder=str(folder), out=str(out), margin=1.0, far=None))
    cfg, results = load_results(folder)
    assert rows and {r["label"] for r in rows} == {r["label"] for r in results}
    for r in rows:
        mine = [x for x in results if x["label"] == r["label"]]
        tests = sum(next(it["test"]["num_episodes"] for it in reversed(x["iterations"]) if it.get("test"))
                    for x in mine)
        assert sum(r["terminations"].values()) == tests
        assert r["ended"] + r["timed_out"] == r["kept"] > 0
        assert 0 <= r["ended_near"] <= r["ended"] and 0 <= r["timed_out_far"] <= r["timed_out"]
    run = test_ends.RunFolder(folder)
    label = rows[0]["label"]
    limit = test_ends._max_steps(run, label)
    assert limit == {"ur5e_shaft_reach_ch3_v2": 150, "ur5e_shaft_reach": 400}[name]
    trajs = [t for x in run.by_label[label] for t in npz_list(run.artifact(label, x["seed"], "test_trajectories.npz"))]
    assert rows[0]["timed_out"] == sum(len(t) > limit for t in trajs)
    assert "timed out" in out.read_text()
    with pytest.raises(ValueError, match="far must be a positive distance"):
        test_ends.main(argparse.Namespace(run_folder=str(folder), out=str(out), margin=1.0, far=0.0))


def test_fig3_9_on_policy_modes_on_a_robot_task(quick_study, tmp_path):
    from paper_figures import fig3_9

    out = tmp_path / "fig3_9.png"
    data = fig3_9.main(argparse.Namespace(run_folder=str(quick_study("ur5e_ring_threading_v1")), out=str(out)))
    assert set(data["modes"]) == {"EnsembleDAgger subject=subject_a", "DP-OnIL_mu subject=subject_a",
                                  "DP-OnIL_UCB subject=subject_a"}
    assert all(m["expert"] > 0 and m["auto"] > 0 for m in data["modes"].values())  # both modes drawn
    assert out.exists() and out.stat().st_size > 30_000
    with pytest.raises(ValueError, match="fig3_9 needs a onpolicy one"):
        fig3_9.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_insertion")), out=str(out)))


def test_fig4_9_disturbance_along_a_demonstration(quick_study, tmp_path):
    from paper_figures import fig4_9

    out = tmp_path / "fig4_9.png"
    data = fig4_9.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_insertion")), out=str(out)))
    level = data["levels"]["MHGP-BDI"]
    assert level.ndim == 1 and level.size > 10 and np.all(level >= 0) and level.max() > 0
    # state-dependent: smaller at the hole than in open space (the seeded quick run)
    assert data["near_mean"]["MHGP-BDI"] < data["far_mean"]["MHGP-BDI"]
    assert out.exists() and out.stat().st_size > 30_000
    with pytest.raises(ValueError, match="disturbance"):
        fig4_9.main(argparse.Namespace(run_folder=str(quick_study("ur5e_shaft_reach_ch3_v2")), out=str(out)))


def test_draw_all_adds_the_robot_and_subject_figures():
    from paper_figures import figure_names

    cfg = {"loop": "onpolicy", "task": "ur5e_ring_threading", "expert": {},
           "runs": [{"label": "BC subject=subject_a", "overrides": {"expert": {"subject": "subject_a"}}}]}
    assert figure_names(cfg) == ["fig3_5", "fig3_3", "fig3_4", "fig3_9", "subjects"]
    assert figure_names({**cfg, "task": "aperture", "runs": [{"label": "BC"}]}) == ["fig3_5", "fig3_3", "fig3_4"]


def test_figure_scripts_lay_out_constrained_and_leave_matplotlib_as_it_was(tmp_path):
    """The scripts' figures use the constrained layout engine; importing ``paper_figures`` changes no global
    matplotlib setting, so a figure the package draws afterwards in the same process (the SBC rank histograms, which
    call ``tight_layout``) draws without a layout warning (warnings are errors here)."""
    import matplotlib
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    keys = ("figure.constrained_layout.use", "figure.autolayout")  # the layout settings (the scripts select Agg)
    before = {k: matplotlib.rcParams[k] for k in keys}
    import paper_figures  # noqa: F401
    from paper_figures._common import plt

    fig, _ = plt.subplots(1, 2)
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    plt.close(fig)
    assert {k: matplotlib.rcParams[k] for k in keys} == before

    from bdi_ppl.inference.sbc_ranks import plot_rank_histograms

    rng = np.random.default_rng(0)
    out = plot_rank_histograms({"a": rng.integers(0, 10, 50)}, 9, tmp_path / "ranks.png", bins=5)
    assert (tmp_path / "ranks.png").exists() and not isinstance(out.get_layout_engine(), ConstrainedLayoutEngine)


def test_failure_timing_counts_the_steps_that_end_a_failed_episode():
    """In auto mode: the auto-mode states near a clearance that end the episode; in expert mode: the expert's last
    stretch."""
    from paper_figures.handovers import failure_timing

    mode = np.array([0, 1, 1, 0, 0, 0, 0], bool)
    near = np.array([0, 0, 1, 0, 1, 1, 1], bool)
    assert failure_timing(mode, near) == (True, 3)  # three near states in auto mode before the failure
    assert failure_timing(mode, np.zeros(7, bool)) == (True, 0)  # failed away from any clearance
    assert failure_timing(np.array([0, 0, 1, 1], bool), np.array([0, 1, 1, 1], bool)) == (False, 2)
    assert failure_timing(np.ones(3, bool), np.zeros(3, bool)) == (False, 3)
    with pytest.raises(ValueError, match="one flag per state"):
        failure_timing(mode, near[:-1])
