"""Which route each stored test episode took (a chapter-4 run folder): per method, over all seeds, the number
of stored final test trajectories (``test_trajectories.npz``) that took each route. On a 2-D task a route is the
sequence of apertures passed (an aperture counts when the agent's centre is inside its box at some step); on a
task without a 2-D layout it is what the registry's ``route`` hook says (the UR5e shaft reach and insertion: the
target the episode ended within 3 cm of, or ``neither``). A uni-modal policy that averages routes collides before
any aperture (``none``) or ends between the targets (``neither``); one that follows a route per episode spreads
over them.

Writes ``routes.md`` and returns ``{label: {route: count}}``.

>>> # python -m paper_figures.routes runs/ch4_wall_complex_v6
"""

from __future__ import annotations

import sys
from collections import Counter

import numpy as np

from paper_figures._common import RunFolder, has_layout, npz_list, parser, write_table


def _route_of(task: str):
    """``f(states [T, Q]) -> str`` for ``task``: its apertures passed, or its registry ``route`` hook."""
    from bdi_ppl.envs import get_layout
    from bdi_ppl.envs.registry import get_task

    if has_layout(task):
        lay = get_layout(task)

        def apertures(traj: np.ndarray) -> str:
            pos = np.asarray(traj)[:, :2]
            inside = [a.name for a in lay.apertures
                      if np.any(np.all((pos >= [a.box.xmin, a.box.ymin]) & (pos <= [a.box.xmax, a.box.ymax]), 1))]
            return " → ".join(inside) or "none"

        return apertures
    hook = get_task(task).route_fn()
    if hook is None:
        raise ValueError(f"task {task!r} has neither a 2-D layout nor a route hook to count routes on")
    return lambda traj: hook(task, np.asarray(traj))


def routes(run: RunFolder) -> dict[str, dict[str, int]]:
    route_of = _route_of(run.cfg["task"])
    out: dict[str, dict[str, int]] = {}
    for label in run.labels:
        count: Counter[str] = Counter()
        for r in run.by_label[label]:
            path = run.artifact(label, r["seed"], "test_trajectories.npz")
            if not path.exists():
                continue
            for traj in npz_list(path):
                count[route_of(traj)] += 1
        if count:
            out[label] = dict(sorted(count.items(), key=lambda kv: -kv[1]))
    return out


def main(args) -> dict[str, dict[str, int]]:
    run = RunFolder(args.run_folder)
    try:
        data = routes(run)
    except ValueError as e:
        raise ValueError(f"run_folder {run.path}: {e}") from None
    what = "apertures passed" if has_layout(run.cfg["task"]) else "the task's route hook"
    lines = [f"| method | stored test episodes | routes ({what}: count) |", "|---|---|---|"]
    for label, count in data.items():
        lines.append(f"| {label} | {sum(count.values())} | " + "; ".join(f"{k}: {v}" for k, v in count.items()) + " |")
    write_table(run, "routes", lines, args.out)
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
