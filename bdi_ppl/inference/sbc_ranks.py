r"""Rank statistics of simulation-based calibration (Talts, Betancourt, Simpson, Vehtari & Gelman 2018,
"Validating Bayesian inference algorithms with simulation-based calibration", arXiv:1804.06788).

For replications ``r = 1..R``: :math:`\theta_r \sim p(\theta)`, :math:`y_r \sim p(y\mid\theta_r)`, and ``L``
draws :math:`\theta_r^{(1..L)}` from the (approximate) posterior given :math:`y_r`. For a scalar summary
:math:`t(\theta)` the rank

.. math::

    \mathrm{rank}_r = \#\{\ell : t(\theta_r^{(\ell)}) < t(\theta_r)\} \in \{0, \dots, L\}

is discrete-uniform on ``0..L`` when the draws come from the exact posterior (ties broken uniformly at random).
Deviations have shapes (Talts et al., Fig. 3–5):

* **U-shape** (true values too often below or above every draw): the approximate posterior is too
  narrow (*under-dispersed*, over-confident);
* **∩-shape**: too wide (*over-dispersed*);
* **skew** (ranks piled at one end): *biased*; ranks near ``L`` mean the truth tends to lie above the draws,
  i.e. the posterior is too low.

:func:`check_uniformity` measures them, for normalised ranks :math:`u_r = \mathrm{rank}_r / L`:

* a chi-square test on ``bins`` equal bins of the ranks and a KS test of the jittered ranks
  :math:`(\mathrm{rank}_r + U(0,1)) / (L + 1)` against ``U(0, 1)``; ranks are called *uniform* when both
  p-values are at least ``alpha``;
* ``bias_z``: :math:`(\bar u - \tfrac12) / \sqrt{1/(12R)}`, the standardised mean rank;
* ``dispersion``: :math:`12\,\overline{(u-\tfrac12)^2}` (``1`` for uniform ranks, ``> 1`` U-shape, ``< 1``
  ∩-shape) and its z-score ``dispersion_z`` (the mean of :math:`(u-\tfrac12)^2` has variance
  :math:`1/(180R)` under uniformity).

A non-uniform quantity is named by its larger of ``|bias_z|``, ``|dispersion_z|`` when that exceeds
``SHAPE_Z``. (The normalisation by ``L`` rather than ``L + 1`` makes ``u`` exactly symmetric about ½, so
``bias_z`` and ``dispersion_z`` are computed on the discrete ranks without jitter; for ``L = 99`` the
variance of discrete-uniform ``u`` is ``1/12 · (1 + 2/L)``, a 2 % excess that ``dispersion`` reports, far
below its standard error at a few hundred replications.)

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> theta = rng.normal(size=300); y = theta + rng.normal(size=300)            # posterior N(y/2, 1/2)
>>> exact = y[:, None] / 2 + np.sqrt(0.5) * rng.normal(size=(300, 99))
>>> check_uniformity(ranks_of(theta, exact, rng), 99).verdict
'uniform'
>>> narrow = y[:, None] / 2 + 0.5 * np.sqrt(0.5) * rng.normal(size=(300, 99))  # sd halved
>>> check_uniformity(ranks_of(theta, narrow, rng), 99).verdict
'under-dispersed (U: posterior too narrow)'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import stats

__all__ = ["ranks_of", "RankCheck", "check_uniformity", "rank_table", "plot_rank_histograms", "SHAPE_Z"]

#: A non-uniform quantity's shape is named when its bias or dispersion z-score exceeds this.
SHAPE_Z = 2.0


def ranks_of(true: np.ndarray, draws: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Ranks ``#{draws < true}`` in ``0..L``, ties broken uniformly at random.

    :param true: ``[R]`` true values (one per replication).
    :param draws: ``[R, L]`` posterior draws.
    :param rng: breaks ties (point-valued or discrete summaries).
    :returns: ``[R]`` int ranks.
    """
    true = np.asarray(true, dtype=np.float64)
    draws = np.asarray(draws, dtype=np.float64)
    if true.ndim != 1 or draws.ndim != 2 or draws.shape[0] != true.shape[0] or draws.shape[1] < 1:
        raise ValueError(f"true must be [R] and draws [R, L] with L >= 1; got {true.shape} and {draws.shape}")
    if not (np.all(np.isfinite(true)) and np.all(np.isfinite(draws))):
        raise ValueError("true and draws must be finite")
    below = (draws < true[:, None]).sum(1)
    ties = (draws == true[:, None]).sum(1)
    return below + np.floor(rng.uniform(size=true.shape) * (ties + 1)).astype(np.int64)


@dataclass(frozen=True)
class RankCheck:
    """What :func:`check_uniformity` measured for one quantity (see the module docstring)."""

    replications: int
    draws: int
    chi2: float
    chi2_p: float
    ks: float
    ks_p: float
    mean_rank: float  # mean of u = rank / L (½ if uniform)
    bias_z: float
    dispersion: float  # 12 · mean (u − ½)²  (1 if uniform)
    dispersion_z: float
    verdict: str

    def as_dict(self) -> dict:
        return asdict(self)


def check_uniformity(ranks: np.ndarray, L: int, bins: int = 10, alpha: float = 0.01) -> RankCheck:
    """Chi-square and KS uniformity tests of SBC ranks, with their bias and dispersion (module docstring).

    :param ranks: ``[R]`` ranks in ``0..L``.
    :param L: posterior draws per replication.
    :param bins: chi-square bins (``L + 1`` must be divisible by ``bins`` so every bin holds as many ranks).
    :param alpha: level of each test.
    """
    ranks = np.asarray(ranks)
    if isinstance(L, bool) or not isinstance(L, (int, np.integer)) or L < 1:
        raise ValueError(f"L must be an integer >= 1; got {L!r}")
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 2 or (L + 1) % bins:
        raise ValueError(f"bins must be an integer >= 2 dividing L + 1 = {L + 1}; got {bins!r}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must lie in (0, 1); got {alpha!r}")
    if ranks.ndim != 1 or ranks.size < 2 or ranks.min() < 0 or ranks.max() > L:
        raise ValueError(f"ranks must be a [R] array (R >= 2) of integers in 0..{L}; got shape {ranks.shape}")
    R = ranks.size
    counts = np.bincount(ranks * bins // (L + 1), minlength=bins)
    chi2, chi2_p = stats.chisquare(counts)
    jitter = np.random.default_rng(0).uniform(size=R)  # fixed: the test is a function of the ranks
    ks = stats.kstest((ranks + jitter) / (L + 1), "uniform")
    u = ranks / L
    bias_z = (u.mean() - 0.5) / np.sqrt(1.0 / (12 * R))
    sq = ((u - 0.5) ** 2).mean()
    disp_z = (sq - 1.0 / 12) / np.sqrt(1.0 / (180 * R))
    uniform = chi2_p >= alpha and ks.pvalue >= alpha
    return RankCheck(R, int(L), float(chi2), float(chi2_p), float(ks.statistic), float(ks.pvalue), float(u.mean()),
                     float(bias_z), float(12 * sq), float(disp_z), _verdict(uniform, bias_z, disp_z))


def _verdict(uniform: bool, bias_z: float, disp_z: float) -> str:
    if uniform:
        return "uniform"
    if max(abs(bias_z), abs(disp_z)) <= SHAPE_Z:
        return "non-uniform (no U, ∩ or skew shape)"
    if abs(disp_z) >= abs(bias_z):
        return ("under-dispersed (U: posterior too narrow)" if disp_z > 0
                else "over-dispersed (∩: posterior too wide)")
    return ("biased (ranks high: posterior below the truth)" if bias_z > 0
            else "biased (ranks low: posterior above the truth)")


def rank_table(checks: Mapping[str, RankCheck], notes: Mapping[str, str] | None = None,
               extra: Mapping[str, Mapping[str, str]] | None = None) -> str:
    """A markdown table, one row per quantity: tests, bias, dispersion and the verdict; ``notes`` are shown
    beside a quantity's name, ``extra`` adds columns (column name -> quantity -> text) before the verdict."""
    notes, extra = notes or {}, extra or {}
    cols = ["quantity", "R", "mean u (½)", "bias z", "dispersion (1)", "dispersion z", "χ² p", "KS p",
            *extra, "verdict"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name, c in checks.items():
        label = f"{name} ({notes[name]})" if name in notes else name
        more = "".join(f" {col[name]} |" for col in extra.values())
        lines.append(f"| {label} | {c.replications} | {c.mean_rank:.3f} | {c.bias_z:+.1f} | {c.dispersion:.2f} | "
                     f"{c.dispersion_z:+.1f} | {c.chi2_p:.2g} | {c.ks_p:.2g} |{more} {c.verdict} |")
    return "\n".join(lines)


def plot_rank_histograms(ranks: Mapping[str, np.ndarray], L: int, path: str | Path, bins: int = 10,
                         band: float = 0.99, titles: Sequence[str] | None = None):
    """Rank histograms (one panel per quantity) with the ``band`` binomial interval of a bin's count under
    uniform ranks (grey, dashed edges) and its expectation (line), as in Talts et al. Fig. 1; writes ``path``
    (PNG).

    :returns: the matplotlib figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(ranks)
    if not names:
        raise ValueError("ranks must hold at least one quantity")
    cols = min(4, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(names):
            ax.axis("off")
            continue
        r = np.asarray(ranks[names[k]])
        R = r.size
        lo, hi = stats.binom.ppf([(1 - band) / 2, (1 + band) / 2], R, 1.0 / bins)
        ax.axhspan(lo, hi, color="0.85", zorder=0)
        ax.axhline(R / bins, color="0.4", lw=0.8, zorder=1)
        ax.hist(r, bins=np.linspace(-0.5, L + 0.5, bins + 1), color="C0", edgecolor="white", zorder=2)
        for edge in (lo, hi):  # the band's edges also over the bars
            ax.axhline(edge, color="0.3", lw=0.7, ls="--", zorder=3)
        ax.set_title(titles[k] if titles else names[k], fontsize=9)
        ax.set_xlim(-0.5, L + 0.5)
        ax.tick_params(labelsize=7)
        if k % cols == 0:
            ax.set_ylabel("count", fontsize=8)
        if k // cols == rows - 1:
            ax.set_xlabel(f"rank (0..{L})", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig
