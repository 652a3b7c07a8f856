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
  (3.4.3's g(s_t; χ)) that chatters hands over often and briefly;
* the timing of the failures (3.5's "cede control where the risk is high" is in time only if the expert gets the
  clearance): of a failure in auto mode, the steps the robot drove near a clearance without handing over before it
  (a gate that missed the clearance has a long run); of a failure in expert mode, the steps the expert had had control
  (a hand-over too late to recover has a short one). Medians over the failures (:func:`failure_timing`).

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


def failure_timing(mode: np.ndarray, near: np.ndarray) -> tuple[bool, int]:
    """Of a failed episode's expert-mode flags ``mode [T]`` and near-a-clearance flags ``near [T]`` of its states:
    ``(in_auto, steps)``. In auto mode at its last step, ``steps`` counts the consecutive auto-mode states near a
    clearance that end it (the gate judged none of them risky enough to hand over; 0: it failed away from any
    clearance); in expert mode, the consecutive expert-mode steps that end it (how long the expert had)."""
    mode, near = np.asarray(mode, bool), np.asarray(near, bool)
    if mode.ndim != 1 or mode.size == 0 or near.shape != mode.shape:
        raise ValueError(f"mode and near must be one flag per state of one episode, of one shape; got "
                         f"{mode.shape} and {near.shape}")
    in_auto = not mode[-1]
    run = (~mode & near) if in_auto else mode
    breaks = np.flatnonzero(~run[::-1])
    return in_auto, int(breaks[0]) if breaks.size else int(run.size)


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
    auto_near_runs: list[int] = []
    expert_runs: list[int] = []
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
                end_near = near_of(d.next_states[sel[-1]][None])[0]
                in_auto, steps = failure_timing(d.expert_mode[sel], near[sel])
                (auto_near_runs if in_auto else expert_runs).append(steps)
                failed_auto += int(in_auto)
                failed_near += int(end_near)
            seen.append(pos[d.expert_mode])
    if episodes == 0:
        return None
    return {"label": label, "episodes": episodes,
            "expert_share_near": near_exp / max(near_all, 1), "expert_share_elsewhere": far_exp / max(far_all, 1),
            "failed": failed, "failed_in_auto": failed_auto, "failed_near_aperture": failed_near,
            "auto_steps": auto, "auto_far_share": auto_far / auto if auto else float("nan"),
            "auto_near_steps_before_failure": float(np.median(auto_near_runs)) if auto_near_runs else float("nan"),
            "expert_steps_before_failure": float(np.median(expert_runs)) if expert_runs else float("nan"),
            "handovers_per_episode": sum(len(x) for x in stretches) / episodes,
            "short_stretch_share": float(np.mean(np.concatenate(stretches) <= SHORT))
            if any(len(x) for x in stretches) else float("nan")}


def _median(x: float) -> str:
    return "–" if np.isnan(x) else f"{x:g}"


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
             f"… last step in auto mode | … ended {near} | … in auto: auto steps {near} before it | "
             f"… in expert mode: expert steps before it | auto steps > {far:g} {unit} from the data | "
             f"hand-overs per episode | expert stretches ≤ {SHORT} steps |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['episodes']} | {100 * r['expert_share_near']:.1f} % | "
                     f"{100 * r['expert_share_elsewhere']:.1f} % | {r['failed']} | {r['failed_in_auto']} | "
                     f"{r['failed_near_aperture']} | {_median(r['auto_near_steps_before_failure'])} | "
                     f"{_median(r['expert_steps_before_failure'])} | {100 * r['auto_far_share']:.1f} % | "
                     f"{r['handovers_per_episode']:.1f} | {100 * r['short_stretch_share']:.0f} % |")
    write_table(run, "handovers", lines, args.out)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    add_near_far_arguments(p, "demonstrated positions")
    main(p.parse_args(sys.argv[1:]))
