"""Which state coordinates the precision estimator reads (issue 12): on each seed's initial demonstrations
(``iter0_demos.npz``) of an on-policy run folder, fit ``V_λ(v | s)`` with the method's registry settings on
the full state and, if the state has more than two columns, on the position ``(x, y)`` only; then compare
``log Pre^UCB`` at the demonstrated states with the same states after shuffling (across states) either the
non-position coordinates (the velocity on ``aperture-v1``) or the position.

A model that reads the speed back from the velocity keeps its map under a position shuffle and loses it under
a velocity shuffle; a position model is unchanged by the velocity shuffle by construction.

Writes ``precision_inputs.md`` (correlation of ``log Pre`` before/after each shuffle and the median absolute
change in ``log Pre``, mean over seeds) and returns the rows.

>>> # python -m paper_figures.precision_inputs runs/ch3_aperture_v1
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from bdi_ppl.data import Demonstrations
from bdi_ppl.methods import get_method
from bdi_ppl.models.precision import PrecisionEstimator
from paper_figures._common import RunFolder, parser, write_table


def _shuffle_effect(pe: PrecisionEstimator, S: np.ndarray, cols: list[int], seed: int) -> tuple[float, float]:
    """``(corr(log Pre, log Pre'), median |log Pre' − log Pre|)`` with columns ``cols`` permuted across rows."""
    base = np.log(pe.precision(S))
    X = S.copy()
    X[:, cols] = S[np.random.default_rng(seed).permutation(len(S))][:, cols]
    moved = np.log(pe.precision(X))
    corr = float(np.corrcoef(base, moved)[0, 1]) if np.std(moved) > 0 else float("nan")
    return corr, float(np.median(np.abs(moved - base)))


def seed_rows(demos: Demonstrations, seed: int, method: str = "DP-OnIL_UCB") -> list[dict[str, Any]]:
    spec = get_method("onpolicy", method).resolve()
    S = demos.states
    other = list(range(2, S.shape[1]))
    rows = []
    for name, dims in [("full state", None), ("position (x, y)", (0, 1))]:
        if dims is not None and not other:
            continue
        pe = PrecisionEstimator(lr=spec["precision_lr"], weight_decay=spec["precision_weight_decay"],
                                max_epochs=spec["precision_max_epochs"], seed=seed, input_dims=dims)
        pe.fit(S, demos.speeds)
        row: dict[str, Any] = {"inputs": name, "seed": seed}
        row["pos_corr"], row["pos_change"] = _shuffle_effect(pe, S, [0, 1], seed)
        if other:
            row["vel_corr"], row["vel_change"] = _shuffle_effect(pe, S, other, seed)
        rows.append(row)
    return rows


def main(args) -> list[dict[str, Any]]:
    run = RunFolder(args.run_folder)
    if run.cfg["loop"] != "onpolicy":
        raise ValueError(f"run_folder {run.path} is a {run.cfg['loop']} study; precision_inputs needs an on-policy one")
    label = run.labels[0]
    rows = []
    for seed in run.cfg["seeds"][: args.seeds]:
        path = run.artifact(label, seed, "iter0_demos.npz")
        if path.exists():
            rows += seed_rows(Demonstrations.load(path), seed)
    if not rows:
        raise ValueError(f"run_folder {run.path} has no iter0_demos.npz for {label}")
    lines = ["| V_λ inputs | seeds | corr after position shuffle | median abs Δ log Pre | "
             "corr after velocity shuffle | median abs Δ log Pre |", "|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["inputs"] for r in rows):
        rs = [r for r in rows if r["inputs"] == name]
        cells = [np.mean([r[k] for r in rs]) if k in rs[0] else float("nan")
                 for k in ("pos_corr", "pos_change", "vel_corr", "vel_change")]
        lines.append(f"| {name} | {len(rs)} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")
    write_table(run, "precision_inputs", lines, args.out)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("--seeds", type=int, default=10, help="use the first this many seeds of the run")
    main(p.parse_args(sys.argv[1:]))
