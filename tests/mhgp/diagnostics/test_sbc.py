"""SBC of MHGP (bdi_ppl/mhgp/diagnostics/sbc.py): a tiny run (seconds) has ranks in 0..L for every summary,
writes every replication as it finishes and resumes; the fit holds the hyperparameters at the simulation
values and optimises only Λ; simulations are seeded; bad settings name the argument."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bdi_ppl.mhgp.collapsed.em import run_em
from bdi_ppl.mhgp.diagnostics import sbc as mhgp_sbc
from bdi_ppl.mhgp.diagnostics.sbc import (
    SBCConfig,
    held_model,
    load_run,
    quantity_names,
    run_sbc,
    simulate,
    write_report,
)

TINY = SBCConfig(n=12, draws=19, bins=5, max_iter=6, m_steps=4, seed=3)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sbc")
    return run_sbc(TINY, replications=4, out=out, progress=False)


def test_tiny_sbc_ranks_have_the_right_range_and_shape(tiny_run):
    assert sorted(tiny_run.ranks) == sorted(quantity_names(TINY)) and len(tiny_run.ranks) == 10
    for q, r in tiny_run.ranks.items():
        assert r.shape == (4,) and r.dtype == np.int64, q
        assert r.min() >= 0 and r.max() <= TINY.draws, q
    for rec in tiny_run.records:
        assert np.isclose(sum(rec["true_pi"]), 1.0) and np.isclose(sum(rec["vi_pi"]), 1.0)
        assert all(rec["sd"][q] > 0 for q in quantity_names(TINY))  # every summary varies over q's draws
        assert rec["true"]["pi_max"] == max(rec["true_pi"])
    files = sorted(p.name for p in (tiny_run.folder / "reps").iterdir())
    assert files == [f"rep_{r:05d}.json" for r in range(4)]


def test_report_files(tiny_run):
    checks = write_report(tiny_run)
    assert list(checks) == quantity_names(TINY)
    table = (tiny_run.folder / "sbc_table.md").read_text()
    assert "R = 4 replications, L = 19 draws" in table and table.count("\n| ") == 22
    assert "Extreme ranks (expected 0.4 of each under calibration)" in table
    assert (tiny_run.folder / "sbc_ranks.png").read_bytes()[:4] == b"\x89PNG"
    summary = json.loads((tiny_run.folder / "summary.json").read_text())
    assert set(summary) == set(quantity_names(TINY)) and "verdict" in summary["pi_max"]
    assert all(summary[q]["z_sd"] > 0 and summary[q]["z_robust_sd"] > 0 for q in summary)
    with np.load(tiny_run.folder / "ranks.npz") as z:
        np.testing.assert_array_equal(z["pi_max"], tiny_run.ranks["pi_max"])


def test_a_rerun_resumes_and_extends(tiny_run, monkeypatch):
    done = []
    real = mhgp_sbc.replicate
    monkeypatch.setattr(mhgp_sbc, "replicate", lambda cfg, r: done.append(r) or real(cfg, r))
    again = run_sbc(TINY, replications=5, out=tiny_run.folder, progress=False)
    assert done == [4]  # only the new replication ran
    assert [rec["r"] for rec in again.records] == [0, 1, 2, 3, 4]
    assert again.records[:4] == tiny_run.records
    assert len(load_run(tiny_run.folder, 4).records) == 4


def test_a_rerun_with_other_settings_is_refused(tiny_run):
    with pytest.raises(ValueError, match=r"out: .* different config \(keys \['n'\]\)"):
        run_sbc(SBCConfig(n=13, draws=19, bins=5, max_iter=6, m_steps=4, seed=3), 1, tiny_run.folder)


def test_replications_are_reproducible(tiny_run):
    rec = mhgp_sbc.replicate(TINY, 1)
    assert rec["ranks"] == tiny_run.records[1]["ranks"] and rec["true"] == tiny_run.records[1]["true"]


def test_simulation_is_seeded_and_from_the_prior():
    cfg = SBCConfig(n=12)
    a, b = simulate(cfg, np.random.default_rng(5)), simulate(cfg, np.random.default_rng(5))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert a["f"].shape == (2, 12, 1) and a["g"].shape == (12, 1) and a["a"].shape == (12, 1)
    np.testing.assert_allclose(a["pi"], [a["v"][0], 1 - a["v"][0]])
    # over draws, g at a point is N(mu0, g_outputscale): its mean and variance within 5 standard errors
    g = np.array([simulate(cfg, np.random.default_rng(s))["g"][6, 0] for s in range(150)])
    assert abs(g.mean() - cfg.mu0) < 5 * np.sqrt(cfg.g_outputscale / 150)
    assert abs(g.var() - cfg.g_outputscale) < 5 * cfg.g_outputscale * np.sqrt(2 / 150)


def test_the_fit_holds_the_hyperparameters_and_moves_lambda():
    cfg = SBCConfig(n=12, max_iter=6, m_steps=4, f_lengthscale=0.7, g_outputscale=0.5, mu0=-2.0, beta=2.0)
    sim = simulate(cfg, np.random.default_rng(0))
    m = held_model(cfg, sim["a"], seed=0)
    lam0 = m.Lambda.detach().clone()
    run_em(m)
    hyper = m.posterior().hyper
    for k in range(2):
        np.testing.assert_allclose(hyper[f"kernel_f.{k}.base_kernel.lengthscale"], 0.7)
        np.testing.assert_allclose(hyper[f"kernel_f.{k}.outputscale"], 1.0)
    np.testing.assert_allclose(hyper["kernel_g.outputscale"], 0.5)
    np.testing.assert_allclose(hyper["kernel_g.base_kernel.lengthscale"], 1.0)
    np.testing.assert_allclose(hyper["mu0"], -2.0)
    np.testing.assert_allclose(hyper["beta"], 2.0)
    assert float((m.Lambda.detach() - lam0).abs().max()) > 1e-3  # q(g) was fitted


@pytest.mark.parametrize("kwargs, message", [
    ({"n": 2}, "n must be an integer ≥ 4"),
    ({"components": 1}, "components must be an integer ≥ 2"),
    ({"draws": 98}, "draws + 1 must be divisible by bins = 10"),
    ({"beta": 0.0}, "beta must be a positive finite number"),
    ({"mu0": float("nan")}, "mu0 must be a finite number"),
    ({"points": (4.0,)}, "points must be a non-empty sequence of states in [0, s_max = 3.0]"),
    ({"f_lengthscale": -1.0}, "f_lengthscale must be a positive finite number"),
], ids=["n", "components", "draws", "beta", "mu0", "points", "lengthscale"])
def test_bad_settings_name_the_argument(kwargs, message):
    with pytest.raises(ValueError) as e:
        SBCConfig(**kwargs)
    assert message in str(e.value)


def test_bad_replications_and_folders(tmp_path):
    with pytest.raises(ValueError, match="replications must be an integer ≥ 1; got 0"):
        run_sbc(TINY, 0, tmp_path)
    with pytest.raises(FileNotFoundError, match="is not an SBC run folder"):
        load_run(tmp_path / "nothing")
