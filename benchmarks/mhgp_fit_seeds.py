"""Sensitivity of an MHGP-BDI policy to the fit's initialisation seed, on a run folder's demonstrations.

Loads the demonstrations that one (GP method, seed) run of a chapter-4 study collected (all iterations),
refits that method's model with the registry's settings and several initialisation seeds, and prints
each fit's bound, its f-kernel lengthscales and its policy's success over test episodes (the study's
task, test start noise).

    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --fit-seeds 6
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --adam-dense  # the old defaults
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --restarts 3
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_wide_v2 --method UHGP-BDI --fit-seeds 1
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --fit-seeds 2 --trace
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> list[dict]:
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs import make_task
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import get_method
    from bdi_ppl.models.mixture_gp import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--method", default="MHGP-BDI")
    ap.add_argument("--seed", type=int, default=0, help="which study seed's demonstrations")
    ap.add_argument("--fit-seeds", type=int, default=6)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--restarts", type=int, default=1, help="MHGP restarts per fit (best bound kept)")
    ap.add_argument("--trace", action="store_true",
                    help="per fit, roll one test episode: selected-component runs, farthest distance from the data")
    ap.add_argument("--adam-dense", action="store_true", help="Adam M-step and exact dense path (before 0620ef4)")
    args = ap.parse_args(argv)
    folder = args.run / "results" / args.method / f"seed{args.seed}"
    files = sorted(folder.glob("iter*_demos.npz"), key=lambda p: int(p.name[4:].split("_")[0]))
    if not files:
        raise SystemExit(f"no iter*_demos.npz in {folder}")
    demos = Demonstrations.concatenate([Demonstrations.load(f) for f in files])
    task = json.loads((args.run / "config.json").read_text())["task"]
    env = make_task(task)
    kw = {k: v for k, v in get_method("disturbance", args.method).resolve().items() if k != "inject"}
    if args.adam_dense:
        kw.update(optimizer="adam", m_steps=5, rank_tol=0.0)
    kw["restarts"] = args.restarts
    rows = []
    for s in range(args.fit_seeds):
        m = MHGP(**{**kw, "seed": s}).fit(demos.states, demos.actions)
        res = evaluate_policy(env, m.as_policy(), args.episodes, np.random.default_rng(0))
        hyper = m.posterior().hyper
        ls = [float(np.ravel(v)[0]) for k, v in hyper.items() if k.startswith("kernel_f") and "lengthscale" in k]
        rows.append({"fit_seed": s, "elbo": m.elbo(), "success": res.success_rate, "f_lengthscales": ls})
        print(f"fit seed {s}: bound {m.elbo():.1f}  success {res.success_rate:.2f}  "
              f"f lengthscales {np.round(ls, 2).tolist()}", flush=True)
        if args.trace:
            _trace(m, env, demos)
    print(f"mean success {np.mean([r['success'] for r in rows]):.3f} over {len(rows)} fit seeds "
          f"({demos.num_transitions} transitions, task {task})")
    return rows


def _trace(m, env, demos) -> None:
    """One test episode of the fitted policy: which component (4.34) acts for how many steps, and how far the
    agent gets from the nearest demonstrated position."""
    from bdi_ppl.envs.rollout import run_episode

    ep, summary = run_episode(env, m.as_policy(), seed=123, noise="test")
    sel = m.predict(ep.states).selected
    cut = np.flatnonzero(np.diff(sel)) + 1
    runs = [(int(sel[i]), int(j - i)) for i, j in zip(np.r_[0, cut], np.r_[cut, len(sel)], strict=True)]
    dist = np.sqrt(((ep.states[:, None, :2] - demos.states[None, :, :2]) ** 2).sum(-1)).min(1)
    print(f"    episode: {summary['termination']} after {len(sel)} steps; (component, steps) {runs[:12]}"
          f"{' ...' if len(runs) > 12 else ''}; farthest from the data {dist.max():.2f} at step {int(dist.argmax())}")


if __name__ == "__main__":
    main()
