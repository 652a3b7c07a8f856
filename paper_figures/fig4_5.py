"""Figure 4.5 (b)(c): predictive distribution of the x-action at the start state (bimodal for the mixture,
unimodal for one GP) and test trajectories of multi- vs uni-modal policies.

>>> # python -m paper_figures.fig4_5 runs/ch4_wall_wide --out fig4_5.png
"""

from __future__ import annotations

import sys

import numpy as np

from paper_figures._common import RunFolder, draw_layout, legend, npz_list, panel_letters, parser, plt, save


def mixture_density(x: np.ndarray, mean: np.ndarray, var: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``Σ_m w_m N(x | mean_m, var_m)`` over the x-action; ``mean``/``var`` are ``[M, D]``, ``weights [M]``."""
    m, v = mean[:, 0], var[:, 0]
    w = np.asarray(weights, float)[: len(m)]
    w = w / w.sum()
    return (w[:, None] * np.exp(-0.5 * (x[None, :] - m[:, None]) ** 2 / v[:, None])
            / np.sqrt(2 * np.pi * v[:, None])).sum(0)


def _seed_with_components(run: RunFolder, label: str) -> int | None:
    """The first seed whose saved start prediction holds every mixture component (older run folders
    saved only the selected one)."""
    for r in sorted(run.by_label[label], key=lambda r: r["seed"]):
        path = run.artifact(label, r["seed"], "start_prediction.npz")
        if path.exists():
            with np.load(path) as z:
                if z["mean"].shape[0] > 1:
                    return r["seed"]
    return None


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    multi = run.find("MHGP-BDI", "MGP-BDI", "MGP-BC")
    uni = run.find("UHGP-BDI", "UGP-BDI", "UGP-BC", "BC")
    data: dict = {}
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    x = None
    for label, style in ((multi, "-"), (uni, "--")):
        if label is None:
            continue
        seed = _seed_with_components(run, label) if label == multi else None
        seed = seed if seed is not None else run.first_seed_with(label, "start_prediction.npz")
        if seed is None:
            continue
        with np.load(run.artifact(label, seed, "start_prediction.npz")) as z:
            mean, var, w = z["mean"], np.maximum(z["var"], 1e-8), z["weights"]
        if x is None:
            span = np.abs(mean[..., 0]).max() + 4 * np.sqrt(var[..., 0].max())
            x = np.linspace(-span, span, 400)
        dens = mixture_density(x, mean, var, w)
        data[label] = dens
        a.plot(x, dens, style, label=label)
        tpath = run.artifact(label, seed, "test_trajectories.npz")
        if tpath.exists():
            for i, t in enumerate(npz_list(tpath)):
                b.plot(t[:, 0], t[:, 1], style, lw=1, color="tab:red" if label == multi else "tab:gray",
                       label=label if i == 0 else None)
    a.set_xlabel("x-action a* at the start state [cm/step]")
    a.set_ylabel("predictive density")
    legend(a)
    draw_layout(b, run.cfg["task"])
    legend(b, fontsize=7)
    b.set_title("test trajectories")
    panel_letters([a, b], start="b")  # the thesis's (b), (c); its (a) is the task's picture
    fig.suptitle("Figure 4.5 (b), (c)")
    data["path"] = save(fig, run, "fig4_5", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
