"""Where the on-policy gates hand control to the expert, and where their on-policy episodes fail
(issue 12, item 4: DP-OnIL_μ against DP-OnIL_UCB). For every method of an on-policy run folder, over
all seeds and iterations (``iter{k}_episodes.npz``):

* the share of steps in expert mode near a clearance and elsewhere;
* the failed episodes, how many of them were in auto mode at their last step, and how many ended
  near a clearance;
* the steps in auto mode whose position is farther than ``--far`` from every position demonstrated before that
  iteration (the initial demonstrations and earlier expert-mode steps): the states the gate let the
  robot drive into without data;
* the hand-overs (auto → expert switches, 3.2's "human stress"; an episode that starts in expert mode counts one)
  per episode, and the share of expert-mode stretches that last at most ``SHORT`` = 2 steps: a per-state gate
  (3.4.3's g(s_t; χ)) that chatters hands over often and briefly.

"Near a clearance" is, on a 2-D task, within ``--margin`` cm of an aperture; on any other task (UR5e, metaworld)
the registry's ``near`` hook (the task's own margin; ``--margin`` does not apply). Positions are the registry
row's ``pos_dims`` of the state (x, y on the 2-D tasks, also where the state holds the velocity); ``--far`` is in
the task's units (default 1 cm on the 2-D tasks, 0.01 m otherwise).

Writes ``handovers.md`` and returns the rows.

>>> # python -m paper_figures.handovers runs/ch3_aperture_v1
"""

from __future__ import annotations

import re
import sys
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from bdi_ppl.data import Demonstrations
from paper_figures._common import (
    RunFolder,
    add_near_far_arguments,
    far_distance,
    near_fn,
    near_label,
    parser,
    write_table,
)


def _episodes(run: RunFolder, label: str, seed: int) -> list[tuple[int, Demonstrations]]:
    folder = run.artifact(label, seed, "x").parent
    out = []
    for p in folder.glob("iter*_episodes.npz"):
        k = int(re.fullmatch(r"iter(\d+)_episodes\.npz", p.name).group(1))
        out.append((k, Demonstrations.load(p)))
    return sorted(out, key=lambda kv: kv[0])


SHORT = 2


def expert_stretches(mode: np.ndarray) -> np.ndarray:
    """The lengths (steps) of the runs of consecutive ``True`` in one episode's expert-mode flags ``mode [T]``."""
    m = np.r_[False, np.asarray(mode, bool), False].astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return edges[1::2] - edges[::2]


def method_row(run: RunFolder, label: str, margin: float, far: float) -> dict[str, Any] | None:
    from bdi_ppl.envs.registry import get_task

    task = run.cfg["task"]
    near_of = near_fn(task, margin)
    if near_of is None:
        raise ValueError(f"run_folder {run.path}: task {task!r} has neither a 2-D layout nor a near hook")
    dims = list(get_task(task).pos_dims)
    near_exp = near_all = far_exp = far_all = 0
    failed = failed_auto = failed_near = episodes = auto = auto_far = 0
    stretches: list[np.ndarray] = []
    for r in run.by_label[label]:
        init = run.artifact(label, r["seed"], "iter0_demos.npz")
        seen = [Demonstrations.load(init).states[:, dims]] if init.exists() else []
        for _, d in _episodes(run, label, r["seed"]):
            pos = d.states[:, dims]
            near = near_of(d.states)
            near_all += int(near.sum())
            near_exp += int((near & d.expert_mode).sum())
            far_all += int((~near).sum())
            far_exp += int((~near & d.expert_mode).sum())
            if seen:
                dist = cKDTree(np.vstack(seen)).query(pos[~d.expert_mode])[0]
                auto += len(dist)
                auto_far += int((dist > far).sum())
            for e in np.unique(d.episode):
                episodes += 1
                sel = np.flatnonzero(d.episode == e)
                stretches.append(expert_stretches(d.expert_mode[sel]))
                if d.success[e]:
                    continue
                failed += 1
                failed_auto += int(not d.expert_mode[sel[-1]])
                failed_near += int(near_of(d.next_states[sel[-1]][None])[0])
            seen.append(pos[d.expert_mode])
    if episodes == 0:
        return None
    return {"label": label, "episodes": episodes,
            "expert_share_near": near_exp / max(near_all, 1), "expert_share_elsewhere": far_exp / max(far_all, 1),
            "failed": failed, "failed_in_auto": failed_auto, "failed_near_aperture": failed_near,
            "auto_steps": auto, "auto_far_share": auto_far / auto if auto else float("nan"),
            "handovers_per_episode": sum(len(x) for x in stretches) / episodes,
            "short_stretch_share": float(np.mean(np.concatenate(stretches) <= SHORT))
            if any(len(x) for x in stretches) else float("nan")}


def main(args) -> list[dict[str, Any]]:
    from bdi_ppl.envs.registry import get_task

    run = RunFolder(args.run_folder)
    if run.cfg["loop"] != "onpolicy":
        raise ValueError(f"run_folder {run.path} is a {run.cfg['loop']} study; handovers needs an on-policy one")
    spec = get_task(run.cfg["task"])
    unit = spec.units
    far = far_distance(args, unit)
    rows = [row for label in run.labels if (row := method_row(run, label, args.margin, far)) is not None]
    near = near_label(run.cfg["task"], args.margin)
    lines = [f"| method | episodes | expert share {near} | elsewhere | failed episodes | "
             f"… last step in auto mode | … ended {near} | auto steps > {far:g} {unit} from the data | "
             f"hand-overs per episode | expert stretches ≤ {SHORT} steps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['episodes']} | {100 * r['expert_share_near']:.1f} % | "
                     f"{100 * r['expert_share_elsewhere']:.1f} % | {r['failed']} | {r['failed_in_auto']} | "
                     f"{r['failed_near_aperture']} | {100 * r['auto_far_share']:.1f} % | "
                     f"{r['handovers_per_episode']:.1f} | {100 * r['short_stretch_share']:.0f} % |")
    write_table(run, "handovers", lines, args.out)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    add_near_far_arguments(p, "demonstrated positions")
    main(p.parse_args(sys.argv[1:]))
