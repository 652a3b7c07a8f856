"""Figure 4.7: demonstration success (bars, final iteration) and task performance vs number of trajectories.

>>> # python -m paper_figures.fig4_7 runs/ch4_wall_wide --out fig4_7.png
"""

from __future__ import annotations

import sys

import numpy as np

from bdi_ppl.report import welch_p
from paper_figures._common import RunFolder, bootstrap_interval, legend, panel_letters, parser, plt, save


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    ref = run.find("MHGP-BDI")
    data: dict = {"demo_success": {}, "curves": {}, "seed_curves": {}, "p_values": {}}
    for label in run.labels:
        rs = run.by_label[label]
        data["demo_success"][label] = [r["final_demo_success"] for r in rs]
        ok = [r for r in rs if not r["learning_failure"]]
        curves = [[(it["num_trajectories"], it["test"]["success_rate"]) for it in r["iterations"] if it["test"]]
                  for r in ok]
        if curves and all(curves):
            n = min(len(c) for c in curves)
            arr = np.array([[p[1] for p in c[:n]] for c in curves])
            data["curves"][label] = (np.array([p[0] for p in curves[0][:n]]), arr.mean(0), arr.std(0))
            data["seed_curves"][label] = arr
    for label in run.labels:
        if ref and label != ref:
            data["p_values"][label] = welch_p(data["demo_success"][label], data["demo_success"][ref])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    labels = list(data["demo_success"])
    finals = [np.asarray(data["demo_success"][lab], float) for lab in labels]  # nan: a seed that never learned
    vals = [float(np.nanmean(v)) * 100 if np.isfinite(v).any() else 0.0 for v in finals]
    a.bar(range(len(labels)), np.nan_to_num(vals), color="tab:blue", alpha=0.8)
    for i, final in enumerate(finals):  # each seed as a dot, the bootstrap interval of the mean as a bar
        v = final * 100
        if v.size:
            lo, hi = bootstrap_interval(v)
            a.plot([i, i], [lo[0], hi[0]], color="k", lw=1.5)
            a.scatter(np.full(v.size, i), v, s=8, color="0.3", zorder=3)
    for i, lab in enumerate(labels):
        p = data["p_values"].get(lab, np.nan)
        if np.isfinite(p) and p < 5e-3:
            a.text(i, 102, "***" if p < 5e-4 else "**", ha="center")
    a.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    a.set_ylabel("demo success at final iteration [%]")
    a.set_ylim(0, 110)
    for lab, (x, m, _s) in data["curves"].items():
        line = b.plot(x, m * 100, marker="o", label=lab, zorder=3)[0]
        lo, hi = bootstrap_interval(np.asarray(data["seed_curves"][lab]) * 100)
        b.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12, linewidth=0)
    b.set_xlabel("number of trajectories")
    b.set_ylabel("task performance [%]")
    b.set_ylim(-5, 105)
    legend(b, fontsize=7)
    a.set_ylabel("demo success at final iteration [%]\n(mean; seeds as dots, 95 % bootstrap interval)")
    panel_letters([a, b])
    fig.suptitle(f"Figure 4.7 — {run.cfg['name']}")
    data["path"] = save(fig, run, "fig4_7", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
