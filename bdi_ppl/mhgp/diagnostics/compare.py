r"""The variational posterior of a fitted :class:`~bdi_ppl.mhgp.MHGP` against NUTS
(:mod:`~bdi_ppl.mhgp.diagnostics.nuts`) on the same model and hyperparameters: :func:`compare_vi_nuts` (a table)
and :func:`write_report` (markdown with ArviZ's trace, rank and PPC plots, ``r_hat`` / ESS, LOO of both).
``bdi-ppl diagnose`` runs both (issue 15, item 2).

Compared, per component ``m`` (NUTS components relabelled to VI's by the Hungarian assignment on the mean of
``f``; ``attrs["relabel"]``), point ``p`` and action dimension ``d``:

* ``mean``: VI :math:`\mu_*^{(m)}` (4.31) against the NUTS mean of :math:`f_*^{(m)}`;
* ``latent var``: VI :math:`c_*^{2(m)}` (4.33) against the NUTS variance of :math:`f_*^{(m)}`;
* ``pred var``: VI :math:`\sigma_*^{2(m)} = c_*^{2(m)} + e^{\mu_{g*}+\sigma_{g*}^2/2}` (4.32) against
  :math:`\mathrm{Var}[f_*^{(m)}] + \mathrm{E}[e^{g_*}]` under NUTS;
* ``noise``: :math:`\mathrm{E}[e^{g_*}]` (4.28, 4.29) under both;
* ``pi``: mean and sd of :math:`\pi_m` (4.16) under ``q(v)`` and under NUTS;
* sampled hyperparameters (``hyper_priors=True``): the VI point value against the NUTS mean and sd.

Agreement rule (the ``verdict`` column): a mean agrees if ``|VI − NUTS| ≤ 0.5·sd_NUTS + 3·MCSE``; a variance or
sd agrees if ``VI / NUTS`` lies in ``[0.8, 1.25]``; else ``VI low`` / ``VI high``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import arviz as az
import numpy as np

from bdi_ppl.inference.arviz_common import varying_var_names
from bdi_ppl.mhgp.diagnostics.nuts import nuts_inference_data

__all__ = ["VINUTSComparison", "compare_vi_nuts", "write_report", "two_branch_data", "two_branch_groups"]

MEAN_SD_FRAC, MEAN_MCSE, RATIO_LO, RATIO_HI = 0.5, 3.0, 0.8, 1.25


def two_branch_data(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The README's bimodal toy data: ``s ~ U(0, 3)``, ``a = ±sin(s) + 0.05 ε`` (even rows +, odd rows −)."""
    rng = np.random.default_rng(seed)
    S = rng.uniform(0, 3, (n, 1))
    sign = np.where(np.arange(n)[:, None] % 2 == 0, 1.0, -1.0)
    return S, sign * np.sin(S) + 0.05 * rng.normal(size=(n, 1))


def two_branch_groups(n: int, num_groups: int) -> np.ndarray:
    """``[n]`` labels ``row mod num_groups`` for :func:`two_branch_data`: with ``num_groups`` even, each group lies
    on one branch (like a demonstration that takes one route), for one assignment per group
    (``MHGP.fit(..., groups=)``)."""
    if isinstance(num_groups, bool) or not isinstance(num_groups, (int, np.integer)) or num_groups < 2 \
            or num_groups % 2 or num_groups > n:
        raise ValueError(f"num_groups must be an even integer in [2, n = {n}]; got {num_groups!r}")
    return np.arange(n) % num_groups


@dataclass
class VINUTSComparison:
    """What :func:`compare_vi_nuts` measured."""

    rows: list[dict]
    vi: az.InferenceData
    nuts: az.InferenceData
    points: np.ndarray
    nuts_seconds: float
    settings: dict = field(default_factory=dict)

    def markdown_table(self) -> str:
        head = "| quantity | component | point | dim | VI | NUTS (± MCSE) | NUTS sd | VI / NUTS | verdict |"
        lines = [head, "|" + "---|" * 9]
        for r in self.rows:
            ratio = "" if r["ratio"] is None else f"{r['ratio']:.2f}"
            sd = "" if r["nuts_sd"] is None else f"{r['nuts_sd']:.4g}"
            lines.append(f"| {r['quantity']} | {r['component']} | {r['point']} | {r['dim']} | {r['vi']:.4g} | "
                         f"{r['nuts']:.4g} ± {r['mcse']:.2g} | {sd} | {ratio} | {r['verdict']} |")
        return "\n".join(lines)


def _mcse_mean(x: np.ndarray) -> float:
    """MCSE of the mean of draws ``x [chain, draw]`` (ArviZ)."""
    return float(az.mcse(x, method="mean")) if np.ptp(x) > 0 else 0.0


def _mcse_var(x: np.ndarray) -> float:
    """MCSE of the variance: that of the mean of ``(x − x̄)²``."""
    return _mcse_mean((x - x.mean()) ** 2)


def _mean_row(q, m, p, d, vi, draws) -> dict:
    mu, sd, mc = float(draws.mean()), float(draws.std()), _mcse_mean(draws)
    ok = abs(vi - mu) <= MEAN_SD_FRAC * sd + MEAN_MCSE * mc
    return dict(quantity=q, component=m, point=p, dim=d, vi=float(vi), nuts=mu, mcse=mc, nuts_sd=sd,
                ratio=None, verdict="agree" if ok else ("VI low" if vi < mu else "VI high"))


def _ratio_row(q, m, p, d, vi, nuts, mcse) -> dict:
    ratio = float(vi) / nuts if nuts > 0 else np.inf
    verdict = "agree" if RATIO_LO <= ratio <= RATIO_HI else ("VI low" if ratio < RATIO_LO else "VI high")
    return dict(quantity=q, component=m, point=p, dim=d, vi=float(vi), nuts=float(nuts), mcse=float(mcse),
                nuts_sd=None, ratio=ratio, verdict=verdict)


def compare_vi_nuts(
    model,
    points: np.ndarray,
    *,
    num_samples: int = 500,
    warmup_steps: int = 500,
    num_chains: int = 4,
    seed: int = 0,
    hyper_priors: bool = False,
    vi_samples: int = 1000,
    disable_progbar: bool = False,
    nuts_idata: az.InferenceData | None = None,
    **nuts_kwargs,
) -> VINUTSComparison:
    """Run NUTS on ``model`` (fitted, small data) and compare its posterior with the variational one at
    ``points [P, Q]`` (module docstring). ``nuts_kwargs`` go to
    :func:`~bdi_ppl.mhgp.diagnostics.nuts.nuts_inference_data`; ``nuts_idata``: a record it already returned for
    ``model`` at these ``points`` (then NUTS is not run again)."""
    points = np.asarray(points, dtype=np.float64)
    t0 = time.perf_counter()
    nuts = nuts_idata
    if nuts is None:
        nuts = nuts_inference_data(model, num_samples=num_samples, warmup_steps=warmup_steps,
                                   num_chains=num_chains, seed=seed, points=points, hyper_priors=hyper_priors,
                                   disable_progbar=disable_progbar, **nuts_kwargs)
    elif not np.array_equal(nuts.constant_data["points"].values, points):
        raise ValueError("nuts_idata was drawn at other points")
    wall = time.perf_counter() - t0 if nuts_idata is None else float(nuts.posterior.attrs["wall_time_s"])
    vi = model.to_inference_data(num_samples=vi_samples, chains=num_chains, seed=seed, points=points)
    pred = model.predict(points)
    fn_mean, fn_var = model.predictor().components(points)  # [M, P, D] (4.31, 4.33)
    gn_mean, gn_var = model.predictor().disturbance(points)  # [P, D] (4.28, 4.29)
    noise_vi = np.exp(gn_mean + 0.5 * gn_var)
    post = nuts.posterior
    f_new = post["f_new"].values  # [C, K, M, P, D]
    e_noise = np.exp(post["g_new"].values)  # [C, K, P, D]
    M, P, D = fn_mean.shape
    rows: list[dict] = []
    for m in range(M):
        for p in range(P):
            for d in range(D):
                x = f_new[:, :, m, p, d]
                rows.append(_mean_row("mean f*", m, p, d, pred.mean[m, p, d], x))
                lat = float(x.var())
                rows.append(_ratio_row("latent var c²", m, p, d, fn_var[m, p, d], lat, _mcse_var(x)))
                en = float(e_noise[:, :, p, d].mean())
                rows.append(_ratio_row("pred var σ²*", m, p, d, pred.var[m, p, d], lat + en,
                                       _mcse_var(x) + _mcse_mean(e_noise[:, :, p, d])))
    for p in range(P):
        for d in range(D):
            en = e_noise[:, :, p, d]
            rows.append(_ratio_row("noise E[exp g*]", "", p, d, noise_vi[p, d], float(en.mean()), _mcse_mean(en)))
    pi_vi, pi_nuts = vi.posterior["pi"].values, post["pi"].values
    for m in range(M):
        rows.append(_mean_row("pi mean", m, "", "", float(pi_vi[..., m].mean()), pi_nuts[..., m]))
        x = pi_nuts[..., m]
        rows.append(_ratio_row("pi sd", m, "", "", float(pi_vi[..., m].std()), float(x.std()),
                               _mcse_var(x) / max(2 * float(x.std()), 1e-300)))
    sampled = nuts.posterior.attrs.get("hyper_priors", "")  # netCDF attrs: a comma-joined string
    for name in sampled.split(",") if isinstance(sampled, str) else list(sampled):
        if not name:
            continue
        vals_vi = vi.posterior[name].values[0, 0]
        draws = post[name].values
        for idx in np.ndindex(vals_vi.shape):
            x = draws[(slice(None), slice(None)) + idx]
            rows.append(_mean_row(name, ",".join(map(str, idx)), "", "", float(vals_vi[idx]), x))
    settings = dict(num_samples=num_samples, warmup_steps=warmup_steps, num_chains=num_chains, seed=seed,
                    hyper_priors=hyper_priors, vi_samples=vi_samples, **nuts_kwargs)
    return VINUTSComparison(rows, vi, nuts, points, wall, settings)


def _pp(idata: az.InferenceData) -> int:
    pp = idata.posterior_predictive
    return int(min(100, pp.sizes["chain"] * pp.sizes["draw"]))


def _frame_markdown(df) -> str:
    cols = list(df.columns)
    lines = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [f"| {idx} | " + " | ".join(f"{v:.4g}" for v in row) + " |"
              for idx, row in zip(df.index, df.values, strict=True)]
    return "\n".join(lines)


def _loo_line(name: str, idata: az.InferenceData) -> str:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loo = az.loo(idata, pointwise=True)
    k = np.asarray(loo.pareto_k)
    return (f"| {name} | {loo.elpd_loo:.1f} | {loo.se:.1f} | {loo.p_loo:.1f} | {int((k > 0.7).sum())} of {k.size} |")


def write_report(cmp: VINUTSComparison, out: str | Path) -> Path:
    """Write ``out/report.md`` and its PNGs (trace, rank, PPC of NUTS; PPC of VI); returns the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    nuts, vi = cmp.nuts, cmp.vi
    shown = [v for v in ("pi", "f_new", "g_new") if v in nuts.posterior]
    figs = {}
    for name, fn in (("trace", lambda: az.plot_trace(nuts, var_names=shown, compact=True)),
                     ("rank", lambda: az.plot_rank(nuts, var_names=shown)),
                     ("ppc_nuts", lambda: az.plot_ppc(nuts, num_pp_samples=_pp(nuts))),
                     ("ppc_vi", lambda: az.plot_ppc(vi, num_pp_samples=_pp(vi)))):
        fn()
        path = out / f"{name}.png"
        plt.gcf().savefig(path, dpi=80, bbox_inches="tight")
        plt.close("all")
        figs[name] = path.name
    varying = varying_var_names(nuts)
    summ = az.summary(nuts, var_names=varying)
    key = az.summary(nuts, var_names=[v for v in shown if v in varying])
    div = int(nuts.sample_stats["diverging"].values.sum())
    at = nuts.posterior.attrs
    lines = [
        "# MHGP: variational posterior against NUTS",
        "",
        f"Model: {at['model']}, N = {at['num_obs']}, Q = {at['state_dim']}, D = {at['action_dim']}; NUTS: "
        f"{at['chains']} chains × {at['draws_per_chain']} draws after {at['warmup_steps']} warm-up steps, "
        f"{at['latent_dim']} latent dimensions, hyperparameters {at['hyper_prior']}, "
        f"{cmp.nuts_seconds:.0f} s. Points: {np.array2string(cmp.points.ravel(), precision=3)}.",
        "NUTS components are relabelled to VI's by the Hungarian assignment on the mean of f (permutation per "
        f"chain: {at['relabel']}).",
        "",
        "## NUTS diagnostics",
        "",
        f"Over all {len(summ)} varying scalars ({', '.join(varying)}): max r_hat {summ['r_hat'].max():.3f}, "
        f"min ess_bulk {summ['ess_bulk'].min():.0f}, min ess_tail {summ['ess_tail'].min():.0f}; "
        f"{div} divergent transitions.",
        "",
        _frame_markdown(key[["mean", "sd", "mcse_mean", "ess_bulk", "ess_tail", "r_hat"]]),
        "",
        f"![trace]({figs['trace']})  ![rank]({figs['rank']})",
        "",
        "## Posterior predictive checks",
        "",
        f"NUTS: ![ppc]({figs['ppc_nuts']})  VI: ![ppc]({figs['ppc_vi']})",
        "",
        "## LOO (PSIS)",
        "",
        "| posterior | elpd_loo | se | p_loo | Pareto k > 0.7 |",
        "|---|---|---|---|---|",
        _loo_line("VI", vi),
        _loo_line("NUTS", nuts),
        "",
        "## VI against NUTS",
        "",
        f"Verdict rule: a mean agrees if |VI − NUTS| ≤ {MEAN_SD_FRAC}·sd_NUTS + {MEAN_MCSE}·MCSE; a variance or sd "
        f"if VI / NUTS ∈ [{RATIO_LO}, {RATIO_HI}].",
        "",
        cmp.markdown_table(),
        "",
    ]
    counts: dict[str, dict[str, int]] = {}
    for r in cmp.rows:
        counts.setdefault(r["quantity"], {}).setdefault(r["verdict"], 0)
        counts[r["quantity"]][r["verdict"]] += 1
    lines += ["Verdicts per quantity: " + "; ".join(
        f"{q}: " + ", ".join(f"{n} {v}" for v, n in sorted(c.items())) for q, c in counts.items()) + ".", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
