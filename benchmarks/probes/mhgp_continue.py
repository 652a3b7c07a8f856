"""Continued fits (``continue_fits``, ``MHGP.fit(init_from=...)``) against fresh ones, on a run folder's own
demonstrations (issue 10, item 2: study time is its fits).

Replays one (GP method, seed) pair of a chapter-4 run folder: for each iteration k it fits the method's registry
model on the demonstrations of iterations 1..k, once continued from the fit of iteration k − 1 (iteration 1 is a
fresh fit in both chains) and, with ``--fresh``, once from the registry's own start, and prints each fit's time,
EM loops, bound and, at the iterations in ``--test-at``, the policy's success over ``--episodes`` test episodes
(the task's test start noise, seeded). The demonstrations are the ones the pair collected with its own fresh fits,
so this measures the fits, not the loop.

    .venv/bin/python benchmarks/probes/mhgp_continue.py studies/ch4_demonstrator_calibration_v2 \\
        --method "MHGP-BDI noise_scale=0.4" --seed 0 --test-at 5 --json benchmarks/results/continue_k04_s0.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit import parse_overrides
    from mhgp_fit_seeds import add_run_folder_arguments, method_name, run_demonstrations

    from bdi_ppl.envs import make_task
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.run_folder import result_path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_folder_arguments(ap)
    ap.add_argument("--fresh", action="store_true", help="also refit every iteration from the registry's start")
    ap.add_argument("--test-at", type=int, nargs="*", default=[], help="iterations whose policies are tested")
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1; got {args.episodes}")
    folder = result_path(args.run, args.method, args.seed).with_suffix("")
    iterations = sorted(int(p.name[4:].split("_")[0]) for p in folder.glob("iter*_demos.npz"))
    if not iterations:
        raise SystemExit(f"no iter*_demos.npz in {folder}")
    kw, _, assignments = split_gp_params(
        get_method("disturbance", method_name(args.method)).resolve({"engine": "collapsed"}))
    kw.update(parse_overrides(args.set))
    task = json.loads((args.run / "config.json").read_text())["task"]
    env = make_task(task)
    fit_seed = int(np.random.SeedSequence(args.seed).generate_state(1)[0])
    rows, previous = [], None
    for k in iterations:
        demos, _ = run_demonstrations(args.run, args.method, args.seed, list(range(1, k + 1)))
        groups = fit_groups(assignments, demos)
        chains = [("continued", previous)] + ([("fresh", None)] if args.fresh and previous is not None else [])
        for name, start in chains:
            t0 = time.perf_counter()
            m = MHGP(seed=fit_seed, **kw).fit(demos.states, demos.actions, groups=groups, init_from=start)
            row = {"iteration": k, "chain": name if start is not None or k == iterations[0] else "fresh",
                   "N": demos.num_transitions, "fit_s": time.perf_counter() - t0, "loops": m.n_iter,
                   "bound": m.elbo(), "start": m.start_names}
            if k in args.test_at:
                res = evaluate_policy(env, m.as_policy(), args.episodes, np.random.default_rng(0))
                row.update(success=res.success_rate, terminations=res.terminations)
            rows.append(row)
            print(f"iteration {k} ({row['N']} rows) {name}: {row['fit_s']:.0f} s, {row['loops']} loops, "
                  f"bound {row['bound']:.1f}, start {row['start']}"
                  + (f", success {row['success']:.2f} {row['terminations']}" if "success" in row else ""), flush=True)
            if name == "continued":
                previous = m
        if args.json is not None:
            args.json.write_text(json.dumps({"argv": argv, "rows": rows}, indent=1))
    return rows


if __name__ == "__main__":
    main()
