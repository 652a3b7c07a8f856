"""Whether a chapter-3 ensemble's closed-loop outcome is its heads' or their mean's: fit ``--heads`` heads once on
the training data of one on-policy pair after iteration ``k`` (as ``onpolicy_refit_seeds.py`` does), then test
robot-autonomously every head alone, random subsets of five heads (an ensemble of Table A.1's size, acting on their
mean) and all heads together; each fit's training squared error per head (standardised actions) is reported beside.

    .venv/bin/python benchmarks/refit_heads.py \\
        "studies/ur5e_shaft_reach_ch3_v2_lbfgs/results/DP-OnIL_UCB_subject=subject_a/seed0" --iter 2 --heads 20 \\
        --set 'optimizer="lbfgs"' --set max_epochs=2000 --json benchmarks/results/refit_heads/shaft_ucb_a0_lbfgs.json

``--set`` overrides one of the method's hyperparameters (a TOML literal), as in ``onpolicy_refit_seeds.py``;
``--no-bootstrap`` fits every head on all the rows (its own initialisation and, with Adam, minibatch order).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from onpolicy_refit_seeds import refit_setup  # noqa: E402


class Heads:
    """The fitted ensemble ``policy`` acting on the mean of the heads ``idx`` (thresholding as its own ``act``)."""

    def __init__(self, policy, idx) -> None:
        self.policy, self.idx = policy, np.asarray(idx)

    def reset(self, rng=None) -> None:
        pass

    def act(self, state: np.ndarray) -> np.ndarray:
        _, _, ym, ys, _, _ = self.policy._act_cache
        return self.policy._snap(self.policy._heads_one(state)[self.idx].mean(axis=0) * ys + ym)


def main(argv: list[str] | None = None) -> dict:
    from bdi_ppl.config import parse_overrides
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.models.ensemble import EnsemblePolicy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pair", type=Path, help="a chapter-3 pair's folder, results/<method>/seed<k>")
    ap.add_argument("--iter", type=int, required=True, help="fit on the data after this iteration")
    ap.add_argument("--heads", type=int, default=20)
    ap.add_argument("--subsets", type=int, default=8, help="random five-head subsets to test")
    ap.add_argument("--fit-seed", type=int, default=0)
    ap.add_argument("--test", type=int, default=30, help="autonomous test episodes per head or subset")
    ap.add_argument("--test-seed", type=int, default=123)
    ap.add_argument("--no-bootstrap", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH")
    args = ap.parse_args(argv)
    if args.heads < 5:
        ap.error(f"--heads must be at least 5 (five-head subsets are tested); got {args.heads}")
    row, data, kw, env = refit_setup(args.pair, args.iter, parse_overrides(args.set))
    kw = {**kw, "heads": args.heads, "act_heads": None, "seed": args.fit_seed}
    if args.no_bootstrap:
        kw["bootstrap"] = False
    pi = EnsemblePolicy(**kw).fit(data.states, data.actions, groups=data.episode)
    scale = np.maximum(data.actions.std(axis=0), 1e-12)
    mse = (((pi.heads_predict(data.states) - data.actions[None]) / scale) ** 2).mean(axis=(1, 2))

    def success(idx) -> float:
        return evaluate_policy(env, Heads(pi, idx), args.test, np.random.default_rng(args.test_seed)).success_rate

    out = {"pair": str(args.pair), "method": row["method"], "iter": args.iter, "set": args.set,
           "bootstrap": not args.no_bootstrap, "fit_seed": args.fit_seed, "test": args.test,
           "heads": [], "subsets": []}
    for h in range(args.heads):
        out["heads"].append({"head": h, "success": success([h]), "train_mse": float(mse[h])})
        print(json.dumps(out["heads"][-1]), flush=True)
    rng = np.random.default_rng(0)
    for _ in range(args.subsets):
        idx = sorted(rng.choice(args.heads, 5, replace=False).tolist())
        out["subsets"].append({"heads": idx, "success": success(idx)})
        print(json.dumps(out["subsets"][-1]), flush=True)
    out["all"] = success(list(range(args.heads)))
    print(f"{row['method']}: {args.heads} heads alone {[round(r['success'], 2) for r in out['heads']]}; five-head "
          f"subsets {[round(r['success'], 2) for r in out['subsets']]}; all {out['all']:.2f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
