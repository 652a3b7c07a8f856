"""Figure 3.5 (and 3.7, which has the same two panels): (a) box plot of on-policy demonstration success and
robot-autonomous success vs number of expert actions (Welch t-test markers against DP-OnIL_UCB); (b) for a χ sweep,
both performances vs χ with the squared correlation r² between log10 χ and each performance, and
(``quantile_table``) the share of training states above each χ for each method: the quantile of that method's own
risk the value means.

>>> # python -m paper_figures.fig3_5 runs/ch3_aperture --out fig3_5.png
"""

from __future__ import annotations

import re
import sys

import numpy as np

from bdi_ppl.report import welch_p
from paper_figures._common import (
    RunFolder,
    bootstrap_interval,
    legend,
    panel_letters,
    parser,
    per_seed_points,
    plt,
    save,
)


def r_squared(x: np.ndarray, y: np.ndarray) -> float:
    """Squared Pearson correlation (nan when either is constant)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return float("nan")
    return float(np.corrcoef(x[ok], y[ok])[0, 1] ** 2)


def _chi_sweep(run: RunFolder) -> dict:
    out: dict = {}
    for label in run.labels:
        m = re.search(r"chi=([0-9.eE+-]+)", label)
        if not m:
            continue
        method = run.by_label[label][0]["method"]
        for r in run.by_label[label]:
            rec = out.setdefault(method, {"chi": [], "demo": [], "auto": [], "share": []})
            rec["chi"].append(float(m.group(1)))
            rec["demo"].append(r["onpolicy_success"])
            rec["auto"].append(r["autonomous_success"])
            shares = [it["gate"]["share_above"] for it in r["iterations"] if it.get("gate")]
            rec["share"].append(float(np.mean(shares)) if shares else float("nan"))
    for rec in out.values():
        lc = np.log10(rec["chi"])
        rec["r2_demo"], rec["r2_auto"] = r_squared(lc, rec["demo"]), r_squared(lc, rec["auto"])
    return out


def quantile_table(sweep: dict) -> str:
    """Markdown: per method and fixed χ, the mean share of the training states whose risk exceeds χ
    (over seeds and iterations), i.e. which quantile of each method's own risk a χ value means."""
    chis = sorted({c for rec in sweep.values() for c in rec["chi"]})
    lines = ["| method | " + " | ".join(f"χ = {c:g}" for c in chis) + " |", "|---|" + "---|" * len(chis)]
    for method, rec in sweep.items():
        chi, share = np.asarray(rec["chi"]), np.asarray(rec["share"], float)
        cells = [f"{100 * np.nanmean(share[chi == c]):.1f} %" if np.any(chi == c) and np.isfinite(
            share[chi == c]).any() else "—" for c in chis]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    sweep = _chi_sweep(run)
    data: dict = {}
    if sweep:
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for method, rec in sweep.items():
            for a, key in zip(ax, ("demo", "auto"), strict=True):
                a.scatter(rec["chi"], np.asarray(rec[key], float) * 100,
                          label=f"{method} (r²={rec['r2_' + key]:.2f})")
        for a, t in zip(ax, ("on-policy demo success [%]", "robot-autonomous success [%]"), strict=True):
            a.set_xscale("log")
            a.set_xlabel("χ")
            a.set_ylabel(t)
            legend(a, fontsize=7)
        fig.suptitle("Figure 3.5 (b)")
        data["sweep"] = sweep
        data["quantiles"] = quantile_table(sweep)
        print(data["quantiles"])
        data["path"] = save(fig, run, "fig3_5b", args.out)
        return data
    ref = run.find("DP-OnIL_UCB")
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.4))
    onp = [lab for lab in run.labels if run.by_label[lab][0]["method"] != "BC"]
    vals = [[r["onpolicy_success"] * 100 for r in run.by_label[lab]] for lab in onp]
    a.boxplot(vals)
    a.set_xticks(range(1, len(onp) + 1), onp, rotation=45, ha="right")
    a.set_ylabel("on-policy demo success [%]")
    data["p_values"] = {}
    for i, lab in enumerate(onp):
        if ref and lab != ref:
            p = welch_p([r["onpolicy_success"] for r in run.by_label[lab]],
                        [r["onpolicy_success"] for r in run.by_label[ref]])
            data["p_values"][lab] = p
            if np.isfinite(p) and p < 5e-2:
                a.text(i + 1, 102, "***" if p < 5e-4 else "*", ha="center")
    for lab in run.labels:
        rs = run.by_label[lab]
        n = min(len(r["iterations"]) for r in rs)
        x = np.mean([[it["cumulative_expert_actions"] for it in r["iterations"][:n]] for r in rs], axis=0)
        y = np.array([[it["test"]["success_rate"] if it["test"] else np.nan for it in r["iterations"][:n]]
                      for r in rs]) * 100
        mean = np.nanmean(y, 0)
        lo, hi = bootstrap_interval(y)
        line = b.plot(x, mean, marker="o", label=lab, zorder=3)[0]
        b.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15, linewidth=0, zorder=2)
        per_seed_points(b, x, y, color=line.get_color())
        data[lab] = (x, mean)
    b.set_xlabel("number of expert actions")
    b.set_ylabel("robot-autonomous success [%]\n(mean, 95 % bootstrap band, seeds as dots)")
    b.set_ylim(-3, 103)
    a.set_ylim(-3, 108)
    legend(b, fontsize=7)
    panel_letters([a, b])
    fig.suptitle(f"Figure 3.5 (a) / 3.7 (the same two panels) — {run.cfg['name']}")
    data["path"] = save(fig, run, "fig3_5", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
