"""How the robot-autonomous tests end, per method of a run folder (either loop): the final test's terminations
over all its episodes (``seed*.json``: the last iteration that tested), and, over the stored test trajectories
(``test_trajectories.npz``), where they ended:

* ``ended`` — before the time limit (a success or a collision), and of those how many ended near a clearance;
* ``timed out`` — and of those how many ended farther than ``--far`` from every position the policy was trained
  on (the initial demonstrations and every expert-mode step of the on-policy episodes, or every demonstration of
  the disturbance loop; the registry row's ``pos_dims``): a policy that flew off, not one that hesitated.

"Near a clearance" is the registry's ``near`` hook (a 2-D task: within ``--margin`` cm of an aperture). A stored
trajectory holds its states; one with more than the task's ``max_steps`` steps timed out.

Writes ``test_ends.md`` and returns the rows.

>>> # python -m paper_figures.test_ends studies/ur5e_shaft_reach_ch3_v1
"""

from __future__ import annotations

import sys
from collections import Counter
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
    npz_list,
    parser,
    write_table,
)


def _trained_positions(run: RunFolder, label: str, seed: int, dims: list[int]) -> np.ndarray | None:
    """Every position seed ``seed`` of ``label`` was trained on (see the module docstring); None if none stored."""
    folder = run.artifact(label, seed, "x").parent
    parts = []
    for p in sorted(folder.glob("iter*_*.npz")):
        if p.name.endswith("_demos.npz"):
            parts.append(Demonstrations.load(p).states[:, dims])
        elif p.name.endswith("_episodes.npz"):
            d = Demonstrations.load(p)
            parts.append(d.states[d.expert_mode][:, dims])
    return np.vstack(parts) if parts else None


def _max_steps(run: RunFolder, label: str) -> int:
    from bdi_ppl.envs import make_task

    spec = next(r for r in run.cfg["runs"] if r["label"] == label)
    env = make_task(run.cfg["task"], **spec.get("overrides", {}).get("task_options", {}))
    try:
        return int(env.unwrapped.max_steps)
    finally:
        env.close()


def method_row(run: RunFolder, label: str, margin: float, far: float) -> dict[str, Any] | None:
    from bdi_ppl.envs.registry import get_task

    task = run.cfg["task"]
    near_of = near_fn(task, margin)
    if near_of is None:
        raise ValueError(f"run_folder {run.path}: task {task!r} has neither a 2-D layout nor a near hook")
    dims = list(get_task(task).pos_dims)
    terminations: Counter[str] = Counter()
    kept = ended = ended_near = timed_out = timed_out_far = 0
    limit = None
    for r in run.by_label[label]:
        tested = [it["test"] for it in r.get("iterations", []) if it.get("test")]
        if tested:
            terminations.update(tested[-1]["terminations"])
        path = run.artifact(label, r["seed"], "test_trajectories.npz")
        if not path.exists():
            continue
        limit = _max_steps(run, label) if limit is None else limit
        trained = _trained_positions(run, label, r["seed"], dims)
        tree = cKDTree(trained) if trained is not None else None
        for traj in npz_list(path):
            t = np.asarray(traj)
            kept += 1
            if len(t) > limit:
                timed_out += 1
                timed_out_far += int(tree is not None and tree.query(t[-1, dims])[0] > far)
            else:
                ended += 1
                ended_near += int(near_of(t[-1][None])[0])
    if not terminations and not kept:
        return None
    return {"label": label, "terminations": dict(terminations), "kept": kept, "ended": ended,
            "ended_near": ended_near, "timed_out": timed_out, "timed_out_far": timed_out_far}


def main(args) -> list[dict[str, Any]]:
    from bdi_ppl.envs.registry import get_task

    run = RunFolder(args.run_folder)
    spec = get_task(run.cfg["task"])
    unit = spec.units
    far = far_distance(args, unit)
    rows = [row for label in run.labels if (row := method_row(run, label, args.margin, far)) is not None]
    near = near_label(run.cfg["task"], args.margin)
    lines = [f"| method | final test: terminations | stored tests | ended before the limit | … {near} | timed out | "
             f"… > {far:g} {unit} from every trained position |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        terms = ", ".join(f"{k} {v}" for k, v in sorted(r["terminations"].items(), key=lambda kv: -kv[1]))
        lines.append(f"| {r['label']} | {terms or '—'} | {r['kept']} | {r['ended']} | {r['ended_near']} | "
                     f"{r['timed_out']} | {r['timed_out_far']} |")
    write_table(run, "test_ends", lines, args.out)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    add_near_far_arguments(p, "trained positions")
    main(p.parse_args(sys.argv[1:]))
