"""Replay one chapter-4 (GP method, seed) pair's fits as its loop made them, iteration by iteration, each fit
continued from the previous one (``continue_fits``, ``GPMethod.fit``), and test the final policy.

Per iteration it prints which component each demonstration is assigned to (the argmax of its q(z)), the sign of
each demonstration's first action per dimension (on the table sweep the sign of the y velocity tells which gear
goes first) and the bound; then the final policy's success over ``--episodes`` test episodes on each of
``--test-noise``. ``--set KEY=VALUE`` overrides a registry hyperparameter of the row (values are Python literals),
e.g. the settings before 2026-12-22:

    cd benchmarks && python probes/mhgp_continued_fit.py ../studies/ch4_robot/ur5e_table_sweep --seed 0 \
        --set continue_resp="'uniform'" --set episode_gate=False
    cd benchmarks && python probes/mhgp_continued_fit.py ../studies/ch4_robot/ur5e_table_sweep --seed 0  # registry's

The demonstrations are the run folder's own (``iter<k>_demos.npz``), so the fits see exactly the data the loop's
fits saw; the fit seed is the pair's seed (the loop draws its own, so a bound can differ from the study's).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def main(argv: list[str] | None = None) -> dict:
    from mhgp_fit import parse_overrides
    from mhgp_fit_seeds import method_name

    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs import make_task
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import GPMethod, get_method
    from bdi_ppl.run_folder import result_path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--method", default="MHGP-BDI", help="the run folder's method label (a GP row)")
    ap.add_argument("--seed", type=int, default=0, help="which study seed's demonstrations")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a row hyperparameter")
    ap.add_argument("--episodes", type=int, default=20, help="test episodes per noise mode (0: no test)")
    ap.add_argument("--test-noise", nargs="+", default=["train", "test"], choices=("train", "test"))
    ap.add_argument("--json", type=Path, help="write the record here")
    ap.add_argument("--trace", action="store_true",
                    help="print each used component's f lengthscale and outputscale, and for each failed test where it "
                         "ended (the task's position coordinates), its speed over its last 20 steps and its distance "
                         "from the nearest demonstrated state")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)

    folder = result_path(args.run, args.method, args.seed).with_suffix("")
    files = sorted(folder.glob("iter*_demos.npz"), key=lambda p: int(p.name[4:].split("_")[0]))
    if not files:
        raise SystemExit(f"no iter*_demos.npz in {folder}")
    task = json.loads((args.run / "config.json").read_text())["task"]
    params = get_method("disturbance", method_name(args.method)).resolve({"engine": "collapsed"})
    unknown = set(parse_overrides(args.set)) - set(params)
    if unknown:
        raise SystemExit(f"--set names no hyperparameter of {args.method}: {sorted(unknown)}")
    params.update(parse_overrides(args.set))
    method = GPMethod(params)
    demos, record = None, {"argv": argv, "params": {k: repr(v) for k, v in params.items()}, "iterations": []}
    for f in files:
        new = Demonstrations.load(f)
        demos = new if demos is None else Demonstrations.concatenate([demos, new])
        t0 = time.perf_counter()
        policy = method.fit(demos, np.random.default_rng(args.seed))
        resp = method.model.posterior().resp
        episodes = np.unique(demos.episode)
        comp = [int(resp[demos.episode == e].mean(0).argmax()) for e in episodes]
        signs = ["".join("+" if v > 0 else "-" for v in demos.actions[demos.episode == e][:20].mean(0))
                 for e in episodes]
        row = {"file": f.name, "components": comp, "first_action_signs": signs, "elbo": method.model.elbo(),
               "fit_s": time.perf_counter() - t0}
        record["iterations"].append(row)
        print(f"{f.name}: demonstration -> component {comp}, first-action signs {signs}, bound {row['elbo']:.1f} "
              f"({row['fit_s']:.0f} s)", flush=True)
    env = make_task(task)
    if args.trace:
        record["components"] = component_scales(method.model)
    for noise in args.test_noise if args.episodes > 0 else []:
        res = evaluate_policy(env, policy, args.episodes, np.random.default_rng(0), noise=noise,
                              keep_trajectories=args.episodes if args.trace else 0)
        record[f"success_{noise}"] = res.success_rate
        print(f"final policy, {noise} noise: success {res.success_rate:.2f} {res.terminations}", flush=True)
        if args.trace:
            record[f"failures_{noise}"] = trace_failures(task, demos, res)
    if args.json is not None:
        args.json.write_text(json.dumps(record, indent=1))
    return record


def component_scales(model) -> list[dict]:
    """Each component holding data: its mass ``Σ_n r_nm``, f lengthscale(s) and outputscale (default kernels)."""
    import torch

    mass = model.posterior().resp.sum(0)
    rows = []
    with torch.no_grad():
        for m, k in enumerate(model.kernel_f):
            if mass[m] < 1.0:
                continue
            base = getattr(k, "base_kernel", k)
            row = {"component": m, "mass": float(mass[m]),
                   "lengthscale": [float(v) for v in base.lengthscale.reshape(-1)],
                   "outputscale": float(getattr(k, "outputscale", float("nan")))}
            rows.append(row)
            print(f"component {m}: mass {row['mass']:.0f}, f lengthscale {np.round(row['lengthscale'], 4).tolist()}, "
                  f"outputscale {row['outputscale']:.3g}", flush=True)
    return rows


def trace_failures(task: str, demos, res) -> list[dict]:
    """For each failed test of ``res``: its end, its position coordinates there, its mean speed (per step) over the
    last 20 steps, and the distance from there to the nearest demonstrated state (all in the task's units)."""
    from bdi_ppl.envs import get_task

    pos = list(get_task(task).pos_dims)
    train = demos.states[:, pos]
    rows = []
    for i, (traj, ok) in enumerate(zip(res.trajectories, res.outcomes, strict=True)):
        if ok:
            continue
        end = traj[-1, pos]
        speed = float(np.linalg.norm(np.diff(traj[-21:, pos], axis=0), axis=1).mean())
        off = float(np.min(np.linalg.norm(train - end[None], axis=1)))
        rows.append({"episode": i, "length": len(traj) - 1, "end": end.tolist(), "speed_per_step": speed,
                     "off_demos": off})
        print(f"  failed test {i}: {len(traj) - 1} steps, ends at {np.round(end, 3).tolist()}, "
              f"{speed:.2g} per step over the last 20, {off:.3g} from the nearest demonstrated state", flush=True)
    return rows


if __name__ == "__main__":
    main()
