"""Sensitivity of an MHGP-BDI policy to the fit's initialisation seed, on a run folder's demonstrations
or on freshly generated clean expert demonstrations.

Loads the demonstrations that one (GP method, seed) run of a chapter-4 study collected (all iterations),
or (``--task``) collects ``--demos`` clean expert demonstrations of a task with ``--demo-seed``, refits
that method's model with the registry's settings (or ``--config thesis``: ``MHGP.thesis_defaults()``)
and several initialisation seeds, and prints each fit's bound, its f-kernel lengthscales and its
policy's success over test episodes (the task's test noise; ``--test-noise train``: its training one).
``--set key=value`` overrides any MHGP keyword (values are read as Python literals); ``--kernel rbf|scale``
chooses the f/g kernels.

    .venv/bin/python benchmarks/mhgp_fit_seeds.py --task wall_complex --demos 40 --config thesis --max-points 500
    .venv/bin/python benchmarks/mhgp_fit_seeds.py --task wall_complex --demos 40 --set select="'local'"

    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --fit-seeds 6
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --adam-dense  # the old defaults
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --seed 0 --restarts 3
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_wide_v2 --method UHGP-BDI --fit-seeds 1
    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_wall_complex_v2 --fit-seeds 2 --trace
    .venv/bin/python benchmarks/mhgp_fit_seeds.py studies/ch4_wall_complex_kappa --seed 0 --svi batch_size=1024

``--noise`` also reports, near a clearance (the registry's ``near`` hook) and elsewhere, the learned noise
``exp(μ_g)``, the squared residual of the responsibility-weighted mean, and (with ``--kappa κ``, the
demonstrator's motor-noise coefficient) the true signal-dependent variance ``(κ‖a*‖)²`` per action dimension:

    .venv/bin/python benchmarks/mhgp_fit_seeds.py runs/ch4_demonstrator_calibration \
        --method "DART noise_scale=0.4" --fit-model MHGP-BDI --iterations 1 --fit-seeds 1 --episodes 0 \
        --noise --kappa 0.4 [--set num_components=1] [--set "warm_lengthscales=(1.0, 0.1)"]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit import parse_overrides

    from bdi_ppl.envs import make_task
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.methods import fit_groups, get_method, split_gp_params

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, nargs="?", help="a chapter-4 run folder (or use --task)")
    ap.add_argument("--task", help="generate clean expert demonstrations of this task instead of a run folder")
    ap.add_argument("--demos", type=int, default=40, help="with --task: number of successful demonstrations")
    ap.add_argument("--demo-seed", type=int, default=0, help="with --task: seed of the demonstrations")
    ap.add_argument("--config", choices=("registry", "thesis"), default="registry",
                    help="registry: the method's registry settings; thesis: MHGP.thesis_defaults() (C.2.1)")
    ap.add_argument("--kernel", choices=("rbf", "scale"), help="f and g kernels: unit-variance RBF or ScaleKernel(RBF)")
    ap.add_argument("--max-points", type=int, default=-1, help="thin to this many points (0: all; -1: config's)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override an MHGP keyword")
    ap.add_argument("--ls-prior", type=float, default=0.0,
                    help="if > 0: a LogNormal(log(value), 1) prior (cm) on every f lengthscale through PyroSample")
    ap.add_argument("--json", type=Path,
                    help="write the rows here, after every fit; rerunning the same command resumes from it")
    ap.add_argument("--method", default="MHGP-BDI", help="whose demonstrations (a run label)")
    ap.add_argument("--fit-model", default=None, help="the GP method whose registry settings fit (default --method)")
    ap.add_argument("--iterations", type=int, nargs="+", default=None, help="only these iterations' demonstrations")
    ap.add_argument("--noise", action="store_true", help="report the learned noise near a clearance and elsewhere")
    ap.add_argument("--kappa", type=float, default=None, help="with --noise: the demonstrator's κ (true noise)")
    ap.add_argument("--seed", type=int, default=0, help="which study seed's demonstrations")
    ap.add_argument("--fit-seeds", type=int, default=6)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--test-noise", choices=("test", "train"), default="test",
                    help="the test episodes' noise mode: 'test' (the study's), or 'train' (e.g. the table sweep's "
                         "training friction)")
    ap.add_argument("--restarts", type=int, default=None, help="MHGP restarts per fit (best bound kept)")
    ap.add_argument("--trace", action="store_true",
                    help="per fit, roll one test episode: selected-component runs, farthest distance from the data")
    ap.add_argument("--adam-dense", action="store_true", help="Adam M-step and exact dense path (before 0620ef4)")
    ap.add_argument("--svi", action="append", default=None, metavar="KEY=VALUE",
                    help="fit with the SVI engine (bdi_ppl.mhgp.svi.SVIEngine) and this setting (--svi '': defaults)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    if args.task is not None:
        task = args.task
        demos = expert_demonstrations(task, args.demos, args.demo_seed)
    else:
        if args.run is None:
            raise SystemExit("pass a run folder or --task")
        demos, task = run_demonstrations(args.run, args.method, args.seed, args.iterations)
    env = make_task(task)
    fit_method = get_method("disturbance", method_name(args.fit_model or args.method))
    spec, _, assignments = split_gp_params(fit_method.resolve())
    spec["assignments"] = assignments
    if args.config == "thesis":
        kw = {k: spec[k] for k in ("num_components", "heteroscedastic")}
    else:
        kw = spec
    if args.adam_dense:
        kw.update(optimizer="adam", m_steps=5, rank_tol=0.0)
    if args.restarts is not None:
        kw["restarts"] = args.restarts
    if args.max_points >= 0:
        kw["max_points"] = args.max_points or None
    kw.update(parse_overrides(args.set))
    if args.svi is not None:
        from bdi_ppl.mhgp.svi import SVIEngine

        kw["engine"] = SVIEngine(**parse_overrides([item for item in args.svi if item]))
    else:  # the collapsed engine (the registry's own, SVI, only with --svi)
        kw["engine"] = None
    groups = fit_groups(kw.pop("assignments", "transition"), demos)
    rows = _resumed_rows(args.json, argv)
    for s in range(args.fit_seeds):
        done = [r for r in rows if r["fit_seed"] == s]
        if done:
            print(f"fit seed {s}: done in {args.json} (success {done[0]['success']})", flush=True)
            continue
        t0 = time.perf_counter()
        m = _build(args, kw, s).fit(demos.states, demos.actions, groups=groups)
        fit_s = time.perf_counter() - t0
        res = (evaluate_policy(env, m.as_policy(), args.episodes, np.random.default_rng(0), noise=args.test_noise)
               if args.episodes > 0 else None)
        hyper = m.posterior().hyper
        ls = [float(np.ravel(v)[0]) for k, v in hyper.items() if k.startswith("kernel_f") and "lengthscale" in k]
        mass = m.posterior().resp.sum(0)
        starts = dict(zip(m.start_names, m.restart_bounds, strict=False))
        rows.append({"fit_seed": s, "elbo": m.elbo(), "success": res.success_rate if res else None,
                     "f_lengthscales": ls, "mass": mass.tolist(), "terminations": res.terminations if res else None,
                     "start_bounds": starts, "warm_bounds": dict(m.warm_bounds),
                     "loops": m.n_iter, "fit_s": fit_s, "ranks": m.ranks,
                     "last_gain": m.history[-1] - m.history[-2] if len(m.history) > 1 else None})
        print(f"fit seed {s}: bound {m.elbo():.1f}  loops {m.n_iter} (last gain {rows[-1]['last_gain'] or 0:.1f}, "
              f"{fit_s:.0f} s, ranks {m.ranks})  "
              f"starts {({k: round(v, 1) for k, v in starts.items()})}  "
              f"success {res.success_rate if res else float('nan'):.2f}  "
              f"f lengthscales {np.round(ls, 2).tolist()}  mass {np.round(mass).astype(int).tolist()}  "
              f"{res.terminations if res else ''}", flush=True)
        if args.noise:
            rows[-1]["noise"] = _noise_report(m, task, demos, args.kappa)
        if args.trace:
            _trace(m, env, demos)
        if args.json is not None:  # a long run never loses a finished fit
            args.json.write_text(json.dumps({"argv": argv, "rows": rows}, indent=1))
    if args.episodes > 0:
        print(f"mean success {np.mean([r['success'] for r in rows]):.3f} over {len(rows)} fit seeds "
              f"({demos.num_transitions} transitions, task {task}); per seed "
              f"{[round(100 * r['success']) for r in rows]} %")
    return rows


def _without_fit_seeds(argv: list[str]) -> list[str]:
    out, skip = [], False
    for a in argv:
        if skip or a == "--fit-seeds":
            skip = not skip
            continue
        out.append(a)
    return out


def _resumed_rows(path: Path | None, argv: list[str]) -> list[dict]:
    """The rows of an earlier run of the same command (``--json`` written by it; ``--fit-seeds`` may differ:
    more seeds extend it), or none."""
    if path is None or not path.exists():
        return []
    record = json.loads(path.read_text())
    if _without_fit_seeds(record.get("argv") or []) != _without_fit_seeds(argv):
        raise SystemExit(f"--json {path} holds another command's rows ({record.get('argv')}); use another path")
    return sorted(record["rows"], key=lambda r: r["fit_seed"])


def _noise_report(m, task: str, demos, kappa: float | None) -> dict:
    """Per-dimension means near a clearance and elsewhere: learned ``exp(μ_g)`` at the training states, the
    squared residual of ``Σ_m r_nm f_m``, and (``kappa``) the true ``(κ‖a*‖)²``; also g's kernel values."""
    from bdi_ppl.envs.registry import near_clearance

    post = m.posterior()
    near = np.asarray(near_clearance(task, demos.states), bool)
    fbar = np.einsum("nm,mnd->nd", post.resp, post.f_mean)
    columns = {"exp(g)": np.exp(post.g_mean).mean(1), "residual^2": ((demos.actions - fbar) ** 2).mean(1)}
    if kappa is not None:
        columns["true (κ‖a*‖)^2"] = (kappa * np.linalg.norm(demos.actions, axis=1)) ** 2
    out = {name: {"near": float(v[near].mean()), "away": float(v[~near].mean())} for name, v in columns.items()}
    out["g_kernel"] = {k: float(np.ravel(v)[0]) for k, v in post.hyper.items() if k.startswith("kernel_g")}
    levels = "  ".join(f"{name}: near {v['near']:.2e} away {v['away']:.2e}" for name, v in out.items()
                       if name != "g_kernel")
    print(f"    {levels}  g kernel {({k: round(v, 3) for k, v in out['g_kernel'].items()})}")
    return out


def add_run_folder_arguments(ap, overrides: bool = True) -> None:
    """The arguments of the benchmarks that replay one (method, seed) pair of a chapter-4 run folder: ``run``,
    ``--method`` (the folder's label), ``--seed``, ``--set KEY=VALUE`` (MHGP keywords) and ``--json``."""
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--method", default="MHGP-BDI", help="the run folder's method label")
    ap.add_argument("--seed", type=int, default=0, help="which study seed's demonstrations")
    if overrides:
        ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override an MHGP keyword")
    ap.add_argument("--json", type=Path, help="write the record here")


def method_name(label: str) -> str:
    """The registry name of a run folder's method label (``"MHGP-BDI noise_scale=0.4"`` -> ``"MHGP-BDI"``)."""
    return label.split()[0]


def run_demonstrations(run: Path, label: str, seed: int, iterations: list[int] | None = None):
    """``(Demonstrations, task)``: the demonstrations one (label, seed) pair of a chapter-4 run folder collected,
    all iterations or only ``iterations``, in iteration order."""
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.run_folder import result_path

    folder = result_path(run, label, seed).with_suffix("")
    files = sorted(folder.glob("iter*_demos.npz"), key=lambda p: int(p.name[4:].split("_")[0]))
    files = [f for f in files if iterations is None or int(f.name[4:].split("_")[0]) in iterations]
    if not files:
        raise SystemExit(f"no matching iter*_demos.npz in {folder}")
    demos = Demonstrations.concatenate([Demonstrations.load(f) for f in files])
    return demos, json.loads((run / "config.json").read_text())["task"]


def replay_model(run: Path, label: str, seed: int, lengthscale: float, **overrides):
    """``(model, demos)``: the registry's model of ``label`` set up on every demonstration its (label, seed) pair
    of a chapter-4 run folder collected, with MHGP keyword ``overrides``, every kernel's lengthscale set to
    ``lengthscale``, after one E-step (which prunes each component's responsibilities to its support)."""
    import torch

    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.collapsed import em as mhgp_em
    from bdi_ppl.mhgp.model import MHGP

    demos, _ = run_demonstrations(run, label, seed)
    kw, _, assignments = split_gp_params(get_method("disturbance", method_name(label)).resolve())
    kw.update(overrides)
    kw["engine"] = None  # the collapsed engine's E-step below
    kw.setdefault("num_threads", 1)
    m = MHGP(seed=0, **kw).setup(demos.states, demos.actions, groups=fit_groups(assignments, demos))
    with torch.no_grad():
        for k in [*m.kernel_f, *([m.kernel_g] if m.heteroscedastic else [])]:
            k.base_kernel.lengthscale = lengthscale
    mhgp_em.e_step(m)
    return m, demos


def expert_demonstrations(task: str, num: int, seed: int):
    """``num`` successful clean (no injected disturbance) expert demonstrations of ``task``, seeded."""
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.loops.disturbance import collect_demonstrations

    env = make_task(task)
    rng = np.random.default_rng(seed)
    kept, _, _, _ = collect_demonstrations(env, make_expert(env, rng), None, num, rng)
    return Demonstrations.concatenate(kept)


def _build(args, kw: dict, seed: int):
    import gpytorch
    import pyro.distributions as dist
    import torch
    from pyro.nn import PyroSample

    from bdi_ppl.mhgp.model import MHGP

    kw = dict(kw, seed=seed)
    if args.kernel == "rbf":
        kw.setdefault("kernel", MHGP.unit_rbf())
        kw.setdefault("noise_kernel", MHGP.unit_rbf())
    elif args.kernel == "scale":
        kw.setdefault("kernel", None)
        kw.setdefault("noise_kernel", None)
    m = MHGP.thesis_defaults(**kw) if args.config == "thesis" else MHGP(**kw)
    if args.ls_prior > 0:
        for k in m.kernel_f:
            base = k.base_kernel if isinstance(k, gpytorch.kernels.ScaleKernel) else k
            base.raw_lengthscale = PyroSample(dist.Normal(
                torch.full((1, 1), float(np.log(args.ls_prior)), dtype=torch.float64), 1.0).to_event(2))
    return m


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
