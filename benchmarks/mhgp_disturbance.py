"""The injected disturbance near a clearance and elsewhere: the SVI engine refit on a chapter-4 run folder's
demonstrations against what the folder's own fits injected.

For each seed and each injecting iteration ``k > 1`` of one (method, seed) pair, the registry's model of ``--method``
is fit afresh, with the engine ``--engine``, on the demonstrations of iterations ``1 … k-1`` (what the loop's fit of
iteration ``k-1`` saw), and its disturbance ``σ²(s)`` (the policy's ``variance``, Algorithm 4's next disturbance) is
evaluated at the states of iteration ``k``'s demonstrations. The folder holds, at the same states, the disturbance
its own fit injected (``iter{k}_injected_variance.npy``). Both are summarised as Figure 4.6 (d) and the κ sweep do:
the mean ``‖σ²(s)‖`` within ``--margin`` cm of an aperture (:func:`paper_figures._common.near_fn`) and elsewhere,
and their ratio. A folder run by the collapsed engine gives the collapsed fits' ratio beside the refit's.

    .venv/bin/python benchmarks/mhgp_disturbance.py studies/ch4_wall_complex_kappa --seeds 0 1 2 3 4 --last \\
        --json benchmarks/results/svi_disturbance_kappa.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def levels(variance: np.ndarray, near: np.ndarray) -> dict[str, float]:
    """Mean ``‖σ²‖`` near and away, and their ratio (``nan`` without states on either side)."""
    level = np.linalg.norm(np.asarray(variance, float), axis=1)
    n = float(level[near].mean()) if near.any() else float("nan")
    a = float(level[~near].mean()) if (~near).any() else float("nan")
    return {"near": n, "away": a, "ratio": n / a if a > 0 else float("nan")}


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit_seeds import method_name, run_demonstrations

    from bdi_ppl.data import Demonstrations
    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.run_folder import result_path
    from paper_figures._common import near_fn

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--method", default="MHGP-BDI", help="the run folder's method label")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--last", action="store_true", help="only the last injecting iteration of each seed")
    ap.add_argument("--engine", default="svi", choices=["svi", "collapsed"], help="the refit's engine")
    ap.add_argument("--fit-seed", type=int, default=0)
    ap.add_argument("--margin", type=float, default=1.0, help="'near': within this many cm of an aperture")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)

    task = json.loads((args.run / "config.json").read_text())["task"]
    near_of = near_fn(task, args.margin)
    if near_of is None:
        raise SystemExit(f"task {task!r} defines no 'near a clearance'")
    kw, thesis, assignments = split_gp_params(
        get_method("disturbance", method_name(args.method)).resolve({"engine": args.engine}))
    rows = []
    for seed in args.seeds:
        folder = result_path(args.run, args.method, seed).with_suffix("")
        injected = sorted((int(p.name[4:].split("_")[0]), p) for p in folder.glob("iter*_injected_variance.npy"))
        injected = [(k, p) for k, p in injected if k > 1]
        for k, path in injected[-1:] if args.last else injected:
            train, _ = run_demonstrations(args.run, args.method, seed, list(range(1, k)))
            states = Demonstrations.load(folder / f"iter{k}_demos.npz").states
            groups = fit_groups(assignments, train)
            t0 = time.perf_counter()
            model = (MHGP.thesis_defaults if thesis else MHGP)(seed=args.fit_seed, **kw)
            model.fit(train.states, train.actions, groups=groups)
            fit_s = time.perf_counter() - t0
            near = np.asarray(near_of(states), bool)
            refit = levels(model.as_policy().variance(states), near)
            folder_levels = levels(np.load(path), near)
            rows.append({"seed": seed, "iteration": k, "train_points": int(train.states.shape[0]),
                         "states": int(states.shape[0]), "near_states": int(near.sum()), "fit_s": fit_s,
                         "engine": args.engine, "refit": refit, "folder": folder_levels,
                         "ratio_change": refit["ratio"] / folder_levels["ratio"] - 1.0})
            print(f"seed {seed} iter {k}: N {rows[-1]['train_points']}  fit {fit_s:.0f} s  near/away "
                  f"{args.engine} {refit['ratio']:.2f}  folder {folder_levels['ratio']:.2f}  "
                  f"({100 * rows[-1]['ratio_change']:+.0f} %)", flush=True)
            if args.json:
                args.json.write_text(json.dumps({"argv": argv if argv is not None else None, "rows": rows},
                                                indent=1))
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    main(sys.argv[1:])
