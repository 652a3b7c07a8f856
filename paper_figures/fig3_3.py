"""Figure 3.3: normalised policy uncertainty and precision maps from the initial policy, and on-policy
trajectories of DAgger, EnsembleDAgger and DP-OnIL with expert (red) / auto (blue) mode.

>>> # python -m paper_figures.fig3_3 runs/ch3_aperture --out fig3_3.png
"""

from __future__ import annotations

import sys

import numpy as np

from bdi_ppl.data import Demonstrations
from paper_figures._common import RunFolder, draw_layout, parser, plt, save


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    dp = run.find("DP-OnIL_UCB", "DP-OnIL_mu")
    methods = [m for m in (run.find("DAgger"), run.find("EnsembleDAgger"), dp) if m is not None]
    fig, ax = plt.subplots(1, 2 + len(methods), figsize=(4.2 * (2 + len(methods)), 4))
    data: dict = {}
    seed = run.first_seed_with(dp, "maps.npz") if dp else None
    if seed is not None:
        with np.load(run.artifact(dp, seed, "maps.npz")) as z:
            xs, ys = z["xs"], z["ys"]
            for a, key in zip(ax[:2], ("uncertainty", "precision"), strict=True):
                if key in z:
                    grid = z[key].reshape(len(ys), len(xs))
                    data[key] = grid
                    im = a.pcolormesh(xs, ys, grid, shading="auto", cmap="viridis")
                    fig.colorbar(im, ax=a, fraction=0.046)
                a.set_title(f"normalised {key}")
                draw_layout(a, run.cfg["task"])
    for a, label in zip(ax[2:], methods, strict=True):
        draw_layout(a, run.cfg["task"])
        s = run.first_seed_with(label, "iter1_episodes.npz")
        if s is not None:
            d = Demonstrations.load(run.artifact(label, s, "iter1_episodes.npz"))
            for e in np.unique(d.episode)[:3]:
                sel = d.episode == e
                a.plot(d.states[sel, 0], d.states[sel, 1], color="k", lw=0.5)
                a.scatter(*d.states[sel & d.expert_mode].T, s=6, c="tab:red")
                a.scatter(*d.states[sel & ~d.expert_mode].T, s=6, c="tab:blue")
            data[label] = float(d.expert_mode.mean())
        a.set_title(f"{label} (on-policy, iter 1)")
    fig.suptitle("Figure 3.3")
    data["path"] = save(fig, run, "fig3_3", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
