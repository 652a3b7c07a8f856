"""Figure 4.6: (a) test trajectory of MHGP-BDI vs MGP-BC and (b) the predictive action variance along it
(norm of the xy variance); (c) a demonstration under state-dependent (MHGP-BDI) vs state-independent
(MGP-BDI) disturbance and (d) the injected level along it.

>>> # python -m paper_figures.fig4_6 runs/ch4_wall_complex --out fig4_6.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bdi_ppl.data import Demonstrations
from paper_figures._common import (
    RunFolder,
    draw_layout,
    has_layout,
    injected_demos,
    legend,
    near_fn,
    npz_list,
    panel_letters,
    parser,
    plt,
    save,
)


def _last_iteration_files(run: RunFolder, label: str, seed: int) -> tuple[Path, Path] | None:
    folder = run.artifact(label, seed, "")
    ks = sorted(int(p.stem[4:].split("_")[0]) for p in folder.glob("iter*_demos.npz"))
    # the last iteration that injected a disturbance (iteration 1 is always clean)
    for k in reversed(ks):
        v = folder / f"iter{k}_injected_variance.npy"
        if k > 1 and v.exists():
            return folder / f"iter{k}_demos.npz", v
    return None


def near_aperture_levels(run: RunFolder, margin: float = 1.0) -> dict[str, float]:
    """Per method: the mean injected level ``‖σ²(s)‖`` over every demonstrated state within ``margin`` cm
    of an aperture (2-D tasks), or, for other tasks, where the registry's ``near`` hook says the state is
    near a clearance; over all seeds and all iterations that injected (k > 1). Empty for a task with
    neither."""
    near = near_fn(run.cfg["task"], margin)
    if near is None:
        return {}
    out: dict[str, float] = {}
    for label in run.labels:
        levels = [np.linalg.norm(inj[near(states)], axis=1) for states, inj in injected_demos(run, label)]
        if levels and np.concatenate(levels).size:
            out[label] = float(np.concatenate(levels).mean())
    return out


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    data: dict = {"variance_along": {}, "injected": {}}
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    draw_layout(ax[0, 0], run.cfg["task"])
    draw_layout(ax[1, 0], run.cfg["task"])
    for label, color in ((run.find("MHGP-BDI"), "tab:red"), (run.find("MGP-BC"), "tab:gray")):
        if label is None:
            continue
        seed = run.first_seed_with(label, "test_trajectories.npz")
        if seed is None:
            continue
        traj = npz_list(run.artifact(label, seed, "test_trajectories.npz"))[0]
        var = npz_list(run.artifact(label, seed, "policy_variance.npz"))[0]
        ax[0, 0].plot(traj[:, 0], traj[:, 1], color=color, label=label)
        norm = np.linalg.norm(var, axis=1)
        data["variance_along"][label] = norm
        ax[0, 1].plot(norm, color=color, label=label)
    legend(ax[0, 0], fontsize=7)
    ax[0, 1].set_xlabel("time step")
    ax[0, 1].set_ylabel("‖σ²_*‖ (xy)")
    legend(ax[0, 1], fontsize=7)
    for label, color in ((run.find("MHGP-BDI"), "tab:red"), (run.find("MGP-BDI", "DART"), "tab:blue")):
        if label is None:
            continue
        for r in sorted(run.by_label[label], key=lambda r: r["seed"]):
            files = _last_iteration_files(run, label, r["seed"])
            if files is None:
                continue
            demos, injected = Demonstrations.load(files[0]), np.load(files[1])
            first = demos.episode == demos.episode[0]
            s = demos.states[first]
            ax[1, 0].plot(s[:, 0], s[:, 1], color=color, label=label)
            level = np.linalg.norm(injected[first], axis=1)
            data["injected"][label] = level
            ax[1, 1].plot(level, color=color, label=label)
            break
    data["near_aperture"] = near_aperture_levels(run)
    mh, mg = data["near_aperture"].get(run.find("MHGP-BDI")), data["near_aperture"].get(run.find("MGP-BDI"))
    if mh is not None and mg is not None and mg > 0:
        data["near_aperture_ratio"] = mh / mg
        where = "within 1 cm of an aperture" if has_layout(run.cfg["task"]) else "near a clearance"
        ax[1, 1].set_title(f"{where}: MHGP-BDI / MGP-BDI = {mh / mg:.0%}")
    legend(ax[1, 0], fontsize=7)
    ax[1, 1].set_xlabel("time step")
    ax[1, 1].set_ylabel("injected disturbance ‖σ²(s)‖ (xy)")
    legend(ax[1, 1], fontsize=7)
    panel_letters(ax)
    fig.suptitle(f"Figure 4.6 — {run.cfg['name']}")
    data["path"] = save(fig, run, "fig4_6", args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
