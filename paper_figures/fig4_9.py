"""Figures 4.8 / 4.9 (robot tasks): the rendered scene, and the learned disturbance level injected along a
demonstration — state-dependent (MHGP-BDI, UHGP-BDI) against state-independent (MGP-BDI, UGP-BDI, DART) — from
the last iteration that injected one (``iter{k}_demos.npz``, ``iter{k}_injected_variance.npy``, k > 1; first
seed, first episode). Top row: the demonstration in a top view of the task's position coordinates, coloured by the
injected std ``sqrt(mean_d σ²_d(s))`` (action units); bottom: that std along the time step, the steps the
registry's ``near`` hook calls near a clearance shaded. The thesis's point (Figure 4.9 c/d): a state-independent
disturbance is as large at the hole as in open space, MHGP-BDI's is small there.

With several subjects (``sweep.expert.subject``) each method is drawn for the first subject of the folder.

>>> # python -m paper_figures.fig4_9 runs/ur5e_shaft_insertion --out fig4_9.png
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from bdi_ppl.data import Demonstrations
from paper_figures._common import RunFolder, near_fn, parser, plt, save
from paper_figures._scene import draw_scene, label_axes, open_robot_run, scatter_kw
from paper_figures.fig4_6 import _last_iteration_files

#: the methods drawn, with whether their disturbance depends on the state
METHODS = (("MHGP-BDI", True), ("UHGP-BDI", True), ("MGP-BDI", False), ("UGP-BDI", False), ("DART", False))


def injected_along(run: RunFolder, label: str) -> tuple[np.ndarray, np.ndarray] | None:
    """``(states [T, Q], injected std [T])`` of the first episode of ``label``'s last injected iteration (its
    first seed that has one), or None."""
    for r in sorted(run.by_label[label], key=lambda r: r["seed"]):
        files = _last_iteration_files(run, label, r["seed"])
        if files is not None:
            demos, var = Demonstrations.load(files[0]), np.load(files[1])
            first = demos.episode == demos.episode[0]
            return demos.states[first], np.sqrt(np.asarray(var, float)[first].mean(axis=1))
    return None


def main(args) -> dict[str, Any]:
    run, task, dims, views = open_robot_run(args.run_folder, "disturbance", "fig4_9")
    i, j, title = views[0]
    near = near_fn(task)
    found = [(lab, dep, along) for m, dep in METHODS if (lab := run.find(m)) is not None
             and (along := injected_along(run, lab)) is not None]
    fig, axes = plt.subplots(2, len(found) + 1, figsize=(3.8 * (len(found) + 1), 6.4), squeeze=False)
    draw_scene(axes[0, 0], task)
    axes[1, 0].set_axis_off()
    data: dict[str, Any] = {"levels": {}, "near_mean": {}, "far_mean": {}}
    vmax = max([float(a[1].max()) for _, _, a in found] + [1e-12])
    for col, (label, dependent, (states, std)) in enumerate(found, start=1):
        kind = "state-dependent" if dependent else "state-independent"
        pos = states[:, dims]
        ax = axes[0, col]
        sc = ax.scatter(pos[:, i], pos[:, j], c=std, cmap="viridis", vmin=0.0, vmax=vmax, **scatter_kw(s=6))
        ax.set_title(f"{label} ({kind}): {title}", fontsize=8)
        label_axes(ax, task, i, j)
        fig.colorbar(sc, ax=ax, fraction=0.046, label="injected std")
        ax = axes[1, col]
        ax.plot(std, color="tab:red" if dependent else "tab:blue")
        is_near = near(states) if near is not None else np.zeros(len(states), bool)
        ax.fill_between(np.arange(len(std)), 0, 1.05 * vmax, where=is_near, color="0.85", lw=0, step="mid")
        ax.set_xlabel("time step (shaded: near a clearance)", fontsize=7)
        ax.set_ylabel("injected std (action units)", fontsize=7)
        ax.set_ylim(0, 1.05 * vmax)
        ax.set_title(f"{label}: along the demonstration", fontsize=8)
        data["levels"][label] = std
        if is_near.any():
            data["near_mean"][label] = float(std[is_near].mean())
        if (~is_near).any():
            data["far_mean"][label] = float(std[~is_near].mean())
    if not found:
        axes[0, 0].set_title(f"{task}: no injected demonstrations of {[m for m, _ in METHODS]}", fontsize=8)
    fig.suptitle(f"Figures 4.8/4.9 analogue — {run.cfg['name']}: learned disturbance along a demonstration",
                 fontsize=10)
    data["path"] = save(fig, run, "fig4_9", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
