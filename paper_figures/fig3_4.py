"""Figure 3.4: vector fields and test trajectories of the policies learned by BC and DP-OnIL.

>>> # python -m paper_figures.fig3_4 runs/ch3_aperture --out fig3_4.png
"""

from __future__ import annotations

import sys

import numpy as np

from paper_figures._common import RunFolder, draw_layout, npz_list, parser, plt, save


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    labels = [m for m in (run.find("BC"), run.find("DP-OnIL_UCB", "DP-OnIL_mu")) if m is not None]
    fig, ax = plt.subplots(1, max(1, len(labels)), figsize=(5.5 * max(1, len(labels)), 5), squeeze=False)
    data: dict = {}
    for a, label in zip(ax[0], labels, strict=False):
        draw_layout(a, run.cfg["task"])
        seed = run.first_seed_with(label, "vector_field.npz")
        if seed is None:
            continue
        with np.load(run.artifact(label, seed, "vector_field.npz")) as z:
            xs, ys, act = z["xs"], z["ys"], z["action"]
        X, Y = np.meshgrid(xs, ys)
        a.quiver(X, Y, act[:, 0].reshape(X.shape), act[:, 1].reshape(X.shape), color="tab:gray", width=0.003)
        data[label] = act
        tpath = run.artifact(label, seed, "test_trajectories.npz")
        if tpath.exists():
            for t in npz_list(tpath):
                a.plot(t[:, 0], t[:, 1], color="tab:red", lw=1)
        a.set_title(label)
    fig.suptitle("Figure 3.4")
    data["path"] = save(fig, run, "fig3_4", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
