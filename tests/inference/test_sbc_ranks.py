"""SBC rank statistics (bdi_ppl/inference/sbc_ranks.py) can fail: on a conjugate Gaussian model, whose exact
posterior is known, exact draws pass, and draws with a shrunken, widened or shifted spread are flagged with
the right shape. Seeds are fixed; R = 300 replications of L = 99 draws."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.inference.sbc_ranks import check_uniformity, plot_rank_histograms, rank_table, ranks_of

R, L = 300, 99


def _gaussian_ranks(scale: float = 1.0, shift: float = 0.0, seed: int = 0) -> np.ndarray:
    """theta ~ N(0, 1), y ~ N(theta, 1): posterior N(y/2, 1/2); draws with sd × scale, mean + shift·sd."""
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=R)
    y = theta + rng.normal(size=R)
    sd = np.sqrt(0.5)
    draws = y[:, None] / 2 + shift * sd + scale * sd * rng.normal(size=(R, L))
    return ranks_of(theta, draws, rng)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_exact_posterior_passes(seed):
    c = check_uniformity(_gaussian_ranks(seed=seed), L)
    assert c.verdict == "uniform", c
    assert c.chi2_p >= 0.01 and c.ks_p >= 0.01 and abs(c.bias_z) < 3 and abs(c.dispersion_z) < 3


def test_an_over_confident_posterior_is_flagged_as_u_shaped():
    c = check_uniformity(_gaussian_ranks(scale=0.5), L)
    assert c.verdict.startswith("under-dispersed"), c
    assert c.chi2_p < 1e-6 and c.dispersion > 1.5 and c.dispersion_z > 5


def test_a_too_wide_posterior_is_flagged_as_cap_shaped():
    c = check_uniformity(_gaussian_ranks(scale=2.0), L)
    assert c.verdict.startswith("over-dispersed"), c
    assert c.dispersion < 0.6 and c.dispersion_z < -5


@pytest.mark.parametrize("shift, word", [(-1.0, "ranks high"), (1.0, "ranks low")])
def test_a_shifted_posterior_is_flagged_as_biased(shift, word):
    c = check_uniformity(_gaussian_ranks(shift=shift), L)
    assert c.verdict.startswith("biased") and word in c.verdict, c
    assert abs(c.bias_z) > 5 and np.sign(c.bias_z) == -np.sign(shift)


def test_ranks_count_draws_below_and_break_ties_uniformly():
    rng = np.random.default_rng(0)
    draws = np.array([[0.0, 1.0, 2.0, 3.0]])
    assert ranks_of(np.array([2.5]), draws, rng).tolist() == [3]
    assert ranks_of(np.array([-1.0]), draws, rng).tolist() == [0]
    assert ranks_of(np.array([9.0]), draws, rng).tolist() == [4]
    tied = ranks_of(np.full(4000, 1.0), np.ones((4000, 3)), rng)  # all ties: uniform on 0..3
    assert set(tied.tolist()) == {0, 1, 2, 3}
    np.testing.assert_allclose(np.bincount(tied) / 4000, 0.25, atol=0.03)


@pytest.mark.parametrize("call, message", [
    (lambda: ranks_of(np.zeros(3), np.zeros((2, 5)), np.random.default_rng(0)), "true must be [R]"),
    (lambda: ranks_of(np.array([np.nan]), np.zeros((1, 5)), np.random.default_rng(0)), "must be finite"),
    (lambda: check_uniformity(np.zeros(10, int), 98), "bins must be an integer >= 2 dividing L + 1 = 99"),
    (lambda: check_uniformity(np.full(10, 100), 99), "integers in 0..99"),
    (lambda: check_uniformity(np.zeros(10, int), 0), "L must be an integer >= 1"),
    (lambda: check_uniformity(np.zeros(10, int), 99, alpha=2.0), "alpha must lie in (0, 1)"),
], ids=["shapes", "nan", "bins", "range", "L", "alpha"])
def test_bad_input_names_the_argument(call, message):
    with pytest.raises(ValueError) as e:
        call()
    assert message in str(e.value)


def test_table_and_histograms(tmp_path):
    ranks = {"exact": _gaussian_ranks(), "narrow": _gaussian_ranks(scale=0.5)}
    checks = {k: check_uniformity(v, L) for k, v in ranks.items()}
    table = rank_table(checks, notes={"narrow": "sd × 0.5"}, extra={"extra col": {"exact": "a", "narrow": "b"}})
    lines = table.splitlines()
    assert len(lines) == 4 and "extra col" in lines[0]
    assert "| narrow (sd × 0.5) |" in lines[3] and "under-dispersed" in lines[3] and "| b |" in lines[3]
    assert lines[2].endswith("| a | uniform |")
    path = tmp_path / "ranks.png"
    plot_rank_histograms(ranks, L, path)
    assert path.stat().st_size > 5000 and path.read_bytes()[:4] == b"\x89PNG"
