"""Figures 3.9 / 3.10 (robot tasks): the rendered scene and each on-policy method's on-policy demonstrations
(``iter*_episodes.npz``, every iteration of its first seed) coloured by mode — expert (the human has control) in
red, auto (the robot's policy) in blue — in a top and a side view of the task's position coordinates, with the
initial demonstrations in grey. The thesis's point: EnsembleDAgger stays in auto mode in the narrow places,
DP-OnIL hands control to the expert there.

With several subjects (``sweep.expert.subject``) each method is drawn for the first subject of the folder.

>>> # python -m paper_figures.fig3_9 runs/ur5e_ring_threading --out fig3_9.png
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from bdi_ppl.data import Demonstrations
from paper_figures._common import RunFolder, legend, parser, plt, save
from paper_figures._scene import draw_scene, label_axes, open_robot_run, scatter_kw
from paper_figures.handovers import _episodes
from paper_figures.subjects import method_key


def onpolicy_labels(run: RunFolder) -> list[str]:
    """One label per on-policy method (not BC: its episodes are the expert's own), the first run of each."""
    out, seen = [], set()
    for label in run.labels:
        key = method_key(label)
        if key not in seen and run.by_label[label][0]["method"] != "BC":
            seen.add(key)
            out.append(label)
    return out


def main(args) -> dict[str, Any]:
    run, task, dims, views = open_robot_run(args.run_folder, "onpolicy", "fig3_9")
    labels = onpolicy_labels(run)
    fig, axes = plt.subplots(len(views), len(labels) + 1, figsize=(3.6 * (len(labels) + 1), 3.3 * len(views)),
                             squeeze=False)
    draw_scene(axes[0, 0], task)
    for row in axes[1:, 0]:
        row.set_axis_off()
    data: dict[str, Any] = {"modes": {}}
    for col, label in enumerate(labels, start=1):
        seed = min(r["seed"] for r in run.by_label[label])
        init = run.artifact(label, seed, "iter0_demos.npz")
        init_pos = Demonstrations.load(init).states[:, dims] if init.exists() else np.zeros((0, len(dims)))
        eps = [d for _, d in _episodes(run, label, seed)]
        pos = np.vstack([d.states[:, dims] for d in eps]) if eps else np.zeros((0, len(dims)))
        mode = np.concatenate([d.expert_mode for d in eps]) if eps else np.zeros(0, bool)
        data["modes"][label] = {"expert": int(mode.sum()), "auto": int((~mode).sum())}
        for r, (i, j, title) in enumerate(views):
            ax = axes[r, col]
            ax.scatter(init_pos[:, i], init_pos[:, j], color="0.75", **scatter_kw(label="initial demos"))
            ax.scatter(pos[~mode, i], pos[~mode, j], color="tab:blue", **scatter_kw(label="auto"))
            ax.scatter(pos[mode, i], pos[mode, j], color="tab:red", **scatter_kw(label="expert"))
            ax.set_title(f"{label}: {title}", fontsize=8)
            label_axes(ax, task, i, j)
        legend(axes[0, col], fontsize=6, markerscale=3)
    fig.suptitle(f"Figures 3.9/3.10 analogue — {run.cfg['name']}: on-policy demonstrations by mode "
                 f"(seed {min(r['seed'] for rs in run.by_label.values() for r in rs)})", fontsize=10)
    data["path"] = save(fig, run, "fig3_9", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
