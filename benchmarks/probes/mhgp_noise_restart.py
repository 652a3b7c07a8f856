"""Does the noise GP leave its flat optimum once the mixture's components are fitted? Fits the registry's MHGP on a
run folder's demonstrations, then restarts only g's lengthscale at ``--factor × |max S − min S|`` and continues EM;
prints the bound, the component masses, ``exp(g)`` near a clearance and elsewhere, g's lengthscale and the policy's
success over ``--episodes`` test episodes, before and after (README, "the demonstrator's motor noise κ").

    .venv/bin/python benchmarks/probes/mhgp_noise_restart.py studies/ch4_demonstrator_calibration \\
        --label "DART noise_scale=0.4" --seed 0 --iterations 1 --factor 0.1
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def main(argv: list[str] | None = None) -> list[dict]:
    import torch
    from mhgp_fit_seeds import run_demonstrations

    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.registry import near_clearance
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.collapsed.em import run_em
    from bdi_ppl.mhgp.model import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--label", required=True, help="whose demonstrations (a run label)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, nargs="+", default=None, help="only these iterations' demonstrations")
    ap.add_argument("--method", default="MHGP-BDI", help="the GP method whose registry settings fit")
    ap.add_argument("--factor", type=float, default=0.1, help="g's restarted lengthscale / |max S − min S|")
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if not args.factor > 0:
        raise SystemExit(f"--factor must be > 0; got {args.factor}")
    demos, task = run_demonstrations(args.run, args.label, args.seed, args.iterations)
    env, near = make_task(task), np.asarray(near_clearance(task, demos.states), bool)
    kw, _, assignments = split_gp_params(get_method("disturbance", args.method).resolve({"engine": "collapsed"}))
    groups = fit_groups(assignments, demos)
    m = MHGP(seed=0, **kw).fit(demos.states, demos.actions, groups=groups)
    rows = []

    def report(stage: str) -> None:
        post = m.posterior()
        g = np.exp(post.g_mean).mean(1)
        res = evaluate_policy(env, m.as_policy(), args.episodes, np.random.default_rng(0))
        row = {"stage": stage, "bound": float(m.elbo()), "mass": post.resp.sum(0).round().astype(int).tolist(),
               "exp_g_near": float(g[near].mean()), "exp_g_away": float(g[~near].mean()),
               "g_lengthscale": float(m.kernel_g.base_kernel.lengthscale.detach()), "success": res.success_rate}
        rows.append(row)
        print(f"{stage}: bound {row['bound']:.1f}  mass {row['mass']}  exp(g) near {row['exp_g_near']:.2e} "
              f"away {row['exp_g_away']:.2e}  g lengthscale {row['g_lengthscale']:.2f}  success {row['success']:.2f}",
              flush=True)

    report("registry fit")
    span = float(abs(demos.states.max() - demos.states.min()))
    with torch.no_grad():
        m.kernel_g.base_kernel.lengthscale = args.factor * span
    t0 = time.perf_counter()
    m.history = []
    m.refresh_pivots()
    run_em(m)
    print(f"continued EM: {time.perf_counter() - t0:.0f} s")
    report(f"g lengthscale restarted at x{args.factor:g}, EM continued")
    return rows


if __name__ == "__main__":
    main()
