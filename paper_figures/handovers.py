"""Where the on-policy gates hand control to the expert, and where their on-policy episodes fail
(issue 12, item 4: DP-OnIL_μ against DP-OnIL_UCB). For every method of an on-policy run folder, over
all seeds and iterations (``iter{k}_episodes.npz``):

* the share of steps in expert mode near a clearance and elsewhere;
* the failed episodes, how many of them were in auto mode at their last step, and how many ended
  near a clearance;
* the steps in auto mode whose position is farther than ``--far`` from every position demonstrated before that
  iteration (the initial demonstrations and earlier expert-mode steps): the states the gate let the
  robot drive into without data.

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
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from bdi_ppl.data import Demonstrations
from paper_figures._common import RunFolder, near_fn, parser


def _episodes(run: RunFolder, label: str, seed: int) -> list[tuple[int, Demonstrations]]:
    folder = run.artifact(label, seed, "x").parent
    out = []
    for p in folder.glob("iter*_episodes.npz"):
        k = int(re.fullmatch(r"iter(\d+)_episodes\.npz", p.name).group(1))
        out.append((k, Demonstrations.load(p)))
    return sorted(out, key=lambda kv: kv[0])


def method_row(run: RunFolder, label: str, margin: float, far: float) -> dict[str, Any] | None:
    from bdi_ppl.envs.registry import get_task

    task = run.cfg["task"]
    near_of = near_fn(task, margin)
    if near_of is None:
        raise ValueError(f"run_folder {run.path}: task {task!r} has neither a 2-D layout nor a near hook")
    dims = list(get_task(task).pos_dims)
    near_exp = near_all = far_exp = far_all = 0
    failed = failed_auto = failed_near = episodes = auto = auto_far = 0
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
                if d.success[e]:
                    continue
                sel = np.flatnonzero(d.episode == e)
                failed += 1
                failed_auto += int(not d.expert_mode[sel[-1]])
                failed_near += int(near_of(d.next_states[sel[-1]][None])[0])
            seen.append(pos[d.expert_mode])
    if episodes == 0:
        return None
    return {"label": label, "episodes": episodes,
            "expert_share_near": near_exp / max(near_all, 1), "expert_share_elsewhere": far_exp / max(far_all, 1),
            "failed": failed, "failed_in_auto": failed_auto, "failed_near_aperture": failed_near,
            "auto_steps": auto, "auto_far_share": auto_far / auto if auto else float("nan")}


def main(args) -> list[dict[str, Any]]:
    from bdi_ppl.envs.registry import get_task

    run = RunFolder(args.run_folder)
    if run.cfg["loop"] != "onpolicy":
        raise ValueError(f"run_folder {run.path} is a {run.cfg['loop']} study; handovers needs an on-policy one")
    spec = get_task(run.cfg["task"])
    unit = spec.units
    far = getattr(args, "far", None)
    far = (1.0 if unit == "cm" else 0.01) if far is None else float(far)
    if not np.isfinite(far) or far <= 0:
        raise ValueError(f"far must be a positive distance in {unit}; got {far!r}")
    rows = [row for label in run.labels if (row := method_row(run, label, args.margin, far)) is not None]
    near = f"≤ {args.margin:g} cm of an aperture" if spec.layout else "near a clearance (the task's near hook)"
    lines = [f"| method | episodes | expert share {near} | elsewhere | failed episodes | "
             f"… last step in auto mode | … ended {near} | auto steps > {far:g} {unit} from the data |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['episodes']} | {100 * r['expert_share_near']:.1f} % | "
                     f"{100 * r['expert_share_elsewhere']:.1f} % | {r['failed']} | {r['failed_in_auto']} | "
                     f"{r['failed_near_aperture']} | {100 * r['auto_far_share']:.1f} % |")
    table = "\n".join(lines) + "\n"
    out = Path(args.out) if args.out else run.path / "figures" / "handovers.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(table)
    print(table)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("--margin", type=float, default=1.0,
                   help="cm from an aperture box that counts as near it (2-D tasks; others use their near hook)")
    p.add_argument("--far", type=float, default=None,
                   help="distance from the demonstrated positions that counts as far, in the task's units "
                        "(default 1 cm / 0.01 m)")
    main(p.parse_args(sys.argv[1:]))
