"""Selection rules on the same fits: refit a (method, seed) run's demonstrations with the registry's settings and
several initialisation seeds, then test every fit's policy under each selection setting (``select``,
``select_k``, ``select_min_resp``; selection acts at prediction time only, so the fits are shared).

    .venv/bin/python benchmarks/probes/mhgp_select_variants.py runs/ch4_wall_complex_v5 --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on

VARIANTS = [("gated", 16, 0.1), ("gated", 16, 0.3), ("gated", 16, 0.5), ("gated", 48, 0.1),
            ("local", 16, 0.1), ("local", 48, 0.1), ("variance", 16, 0.1)]


def main(argv: list[str] | None = None) -> dict:
    from mhgp_fit_seeds import add_run_folder_arguments, method_name, run_demonstrations

    from bdi_ppl.envs import make_task
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.model import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_folder_arguments(ap, overrides=False)
    ap.add_argument("--fit-seeds", type=int, default=6)
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    demos, task = run_demonstrations(args.run, args.method, args.seed)
    env = make_task(task)
    spec, _, assignments = split_gp_params(
        get_method("disturbance", method_name(args.method)).resolve({"engine": "collapsed"}))
    groups = fit_groups(assignments, demos)
    res: dict[str, list[float]] = {f"{s}/{k}/{r}": [] for s, k, r in VARIANTS}
    for fs in range(args.fit_seeds):
        m = MHGP(**dict(spec, seed=fs)).fit(demos.states, demos.actions, groups=groups)
        for s, k, r in VARIANTS:
            m.select, m.select_k, m.select_min_resp = s, k, r
            m._predictor = None  # rebuilt with the new selection settings
            res[f"{s}/{k}/{r}"].append(evaluate_policy(env, m.as_policy(), args.episodes,
                                                       np.random.default_rng(0)).success_rate)
        print(f"fit seed {fs}: " + "  ".join(f"{name} {v[-1]:.2f}" for name, v in res.items()), flush=True)
    for name, v in res.items():
        print(f"{name}: {[round(100 * x) for x in v]} % (mean {100 * np.mean(v):.0f} %)")
    if args.json:
        args.json.write_text(json.dumps({"argv": argv, "results": res}, indent=1))
    return res


if __name__ == "__main__":
    main()
