"""Does the learned precision track collision risk? (issue 15, item 5; thesis 3.4.1: the demonstrator slows
down where the clearance is small, so ``Pre(s)`` should be high there.) Per 2-D task: ``--demos`` clean expert
demonstrations (seeded), the DP-OnIL speed model ``V_λ(v | s)`` fitted on them with the registry's settings, and
at every demonstrated state the precision ``Pre^μ``, ``Pre^UCB`` against the true footprint–wall clearance
(``Layout.clearance``, cm). Reports Spearman's rank correlation (negative: precision rises as the clearance
shrinks), the median precision within 0.5 cm of a wall over the median beyond 2 cm, and the same for the
demonstrator's own speed; on a task whose state holds the velocity (``aperture_v1``) also the position-only model
(``precision_dims = [0, 1]``). Writes ``precision_clearance.md`` and ``.png`` (log precision against clearance).

>>> # python -m paper_figures.precision_clearance --out docs/figures/precision_clearance.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from paper_figures._common import plt

TASKS = ("aperture", "aperture_v1", "wall_wide", "wall_complex")


def task_rows(task: str, demos: int, seed: int, near: float = 0.5, far: float = 2.0) -> list[dict[str, Any]]:
    """One row per precision model fitted on ``demos`` clean expert demonstrations of ``task``."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.methods import get_method
    from bdi_ppl.models.precision import PrecisionEstimator

    env = make_task(task)
    rng = np.random.default_rng(seed)
    d = collect(env, make_expert(env, rng.spawn(1)[0]), demos, rng)
    clear = env.layout.clearance(d.states[:, :2])
    spec = get_method("onpolicy", "DP-OnIL_UCB").resolve()
    variants = [("full state", None)] + ([("position (x, y)", (0, 1))] if d.states.shape[1] > 2 else [])
    is_near, is_far = clear <= near, clear > far
    ratio = lambda x: float(np.median(x[is_near]) / np.median(x[is_far])) if is_near.any() and is_far.any() \
        else float("nan")  # noqa: E731
    rows = []
    for name, dims in variants:
        pe = PrecisionEstimator(lr=spec["precision_lr"], weight_decay=spec["precision_weight_decay"],
                                max_epochs=spec["precision_max_epochs"], seed=seed, input_dims=dims)
        pe.fit(d.states, d.speeds)
        row: dict[str, Any] = {"task": task, "inputs": name, "points": d.num_transitions,
                               "clearance": clear, "speed_rho": float(spearmanr(d.speeds, clear)[0]),
                               "speed_ratio": ratio(d.speeds)}
        for kind in ("mu", "ucb"):
            pre = pe.precision(d.states, kind=kind)
            row[f"{kind}_rho"] = float(spearmanr(pre, clear)[0])
            row[f"{kind}_ratio"] = ratio(pre)
            row[kind] = pre
        rows.append(row)
    return rows


def main(args) -> list[dict[str, Any]]:
    if args.demos < 1:
        raise ValueError(f"--demos must be >= 1; got {args.demos}")
    unknown = set(args.tasks) - set(TASKS)
    if unknown:
        raise ValueError(f"--tasks must be among {TASKS}; got {sorted(unknown)}")
    rows = [r for task in args.tasks for r in task_rows(task, args.demos, args.seed)]
    lines = ["| task | V_λ inputs | states | Spearman ρ(Pre^μ, clearance) | ρ(Pre^UCB, clearance) | "
             "ρ(speed, clearance) | Pre^UCB ≤ 0.5 cm / > 2 cm (medians) | speed ≤ 0.5 cm / > 2 cm |",
             "|---|---|---|---|---|---|---|---|"]
    fmt = lambda x: "— (no state that near)" if np.isnan(x) else f"{x:.2f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['task']} | {r['inputs']} | {r['points']} | {r['mu_rho']:.2f} | {r['ucb_rho']:.2f} | "
                     f"{r['speed_rho']:.2f} | {fmt(r['ucb_ratio'])} | {fmt(r['speed_ratio'])} |")
    table = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(table)
    print(table)
    fig, axes = plt.subplots(1, len(rows), figsize=(3.2 * len(rows), 3.2), squeeze=False)
    for ax, r in zip(axes[0], rows, strict=True):
        ax.scatter(r["clearance"], r["ucb"], s=2, alpha=0.3)
        ax.set_yscale("log")
        ax.set_xlabel("footprint–wall clearance (cm)")
        ax.set_title(f"{r['task']}, {r['inputs']}\nρ = {r['ucb_rho']:.2f}", fontsize=8)
    axes[0, 0].set_ylabel("Pre^UCB(s)")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return rows


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--demos", type=int, default=10, help="clean expert demonstrations per task")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="precision_clearance.png", help="output PNG (the table goes beside it)")
    main(p.parse_args(sys.argv[1:]))
