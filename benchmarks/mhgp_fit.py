"""MHGP speed benchmark: the grid of thesis Table C.1 (N ≈ 700 / 1400 × M ∈ {2, 5, 10}).

Synthetic wall-avoidance data (the env is written elsewhere): a 2-D agent (cm) goes from a start to a
goal through one of two apertures in a wall, with a P-controller that slows down near the aperture;
states are positions, actions the 2-D velocities (cm/step). Each cell runs in its own subprocess so
peak memory (max RSS) is per cell.

Per cell it prints: the time of one optimisation loop (one E-step run to convergence plus one
M-step, at the fitted state), the total fit time and loop count, peak RSS, the mean time of one
``predict`` of one state (all components) over a 10-step rollout, and the median ``as_policy().act``
latency, next to the thesis's numbers (Intel i9-9900K); then the largest Nyström rank in use and the
exact (dense) bound minus the low-rank bound at the fitted state (≥ 0: the low-rank bound is a lower
bound of the exact one).

    .venv/bin/python benchmarks/mhgp_fit.py            # full grid
    .venv/bin/python benchmarks/mhgp_fit.py --quick    # N ≈ 700 only
    .venv/bin/python benchmarks/mhgp_fit.py --n 3000 6000 --m 5   # beyond the thesis's grid
    .venv/bin/python benchmarks/mhgp_fit.py --optimizer adam --m-steps 5   # the Adam M-step (before 0620ef4)
    .venv/bin/python benchmarks/mhgp_fit.py --task wall_complex --n 2500 10000 --m 5   # a chapter-4 task's demos
    .venv/bin/python benchmarks/mhgp_fit.py --task wall_complex --n 2500 10000 20000 --m 5 --set max_rank=256
    .venv/bin/python benchmarks/mhgp_fit.py --task wall_complex --n 2500 10000 25000 100000 --m 5 --engine svi \
        --svi max_epochs=3 --svi min_epochs=3 --svi start_points=None    # SVI: cost per epoch against N

``--task``: clean expert demonstrations of a chapter-4 task (seeded, as many as it takes to reach the largest
N, evenly thinned to each N) instead of the synthetic data; the exact bound is only computed up to
``EXACT_MAX_N`` points (its dense algebra is O(N³)).
"""

from __future__ import annotations

import argparse
import ast
import json
import resource
import subprocess
import sys
import time

import numpy as np

THESIS = {  # (N, M): (optimisation loop [s], prediction [s])
    (713, 2): (2.3, 0.0055), (711, 5): (5.2, 0.013), (719, 10): (9.9, 0.022),
    (1409, 2): (12.3, 0.022), (1407, 5): (27.0, 0.053), (1415, 10): (49.2, 0.10),
}


def wall_demos(n_target: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Trajectories through two apertures (alternating), until ``n_target`` transitions."""
    rng = np.random.default_rng(seed)
    start, goal = np.array([0.0, 0.0]), np.array([60.0, 0.0])
    apertures = [np.array([30.0, 12.0]), np.array([30.0, -12.0])]
    S, A = [], []
    k = 0
    while sum(len(s) for s in S) < n_target:
        pos = start + rng.uniform(-0.05, 0.05, 2)
        wps = [apertures[k % 2] - np.array([4.0, 0.0]), apertures[k % 2] + np.array([4.0, 0.0]), goal]
        s_ep, a_ep = [], []
        for wp in wps:
            for _ in range(400):
                d = wp - pos
                if np.linalg.norm(d) < 0.5:
                    break
                near = np.linalg.norm(pos - apertures[k % 2])
                gain = 0.05 + 0.15 * np.tanh(near / 10.0)  # cautious near the aperture
                a = gain * d + 0.02 * rng.normal(size=2)
                s_ep.append(pos.copy())
                a_ep.append(a)
                pos = pos + a
        S.append(np.array(s_ep))
        A.append(np.array(a_ep))
        k += 1
    S, A = np.concatenate(S), np.concatenate(A)
    return S[:n_target], A[:n_target]


EXACT_MAX_N = 3000


def task_demos(task: str, n_target: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Clean expert demonstrations of ``task`` (40, or more until there are ``n_target`` transitions),
    evenly thinned to ``n_target`` rows."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect

    env = make_task(task)
    rng = np.random.default_rng(seed)
    expert = make_expert(env, rng)
    d = collect(env, expert, 40, rng)
    S, A = [d.states], [d.actions]
    while sum(len(s) for s in S) < n_target:
        more = collect(env, expert, 40, rng)
        S.append(more.states)
        A.append(more.actions)
    S, A = np.concatenate(S), np.concatenate(A)
    keep = np.unique(np.linspace(0, len(S) - 1, n_target).round().astype(int))
    return S[keep], A[keep]


def parse_overrides(items: list[str]) -> dict:
    """``["key=value", ...]`` (``--set``) as MHGP keywords, each value read as a Python literal."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects KEY=VALUE; got {item!r}")
        out[key] = ast.literal_eval(value)
    return out


def predict_latency(model, s0: np.ndarray, steps: int = 10) -> float:
    """Mean ``predict`` time of one state (all components) over a ``steps``-step rollout from ``s0``, in ms (on a
    fresh fit the first call builds the predictor's caches)."""
    x, ts = s0.copy(), []
    for _ in range(steps):
        t = time.perf_counter()
        p = model.predict(x[None])
        ts.append(time.perf_counter() - t)
        x = x + p.action[0]
    return 1e3 * float(np.mean(ts))


def latencies(model, s0: np.ndarray) -> tuple[float, float]:
    """:func:`predict_latency` over a 10-step rollout (the thesis's Table C.1 measure, the first call included), and
    the median ``as_policy().act`` time over a 200-step one, both in ms."""
    predict_ms = predict_latency(model, s0)
    pol, x, acts = model.as_policy(), s0.copy(), []
    for _ in range(200):
        t = time.perf_counter()
        a = pol.act(x)
        acts.append(time.perf_counter() - t)
        x = x + a
    return predict_ms, 1e3 * float(np.median(acts))


def run_svi_cell(S: np.ndarray, A: np.ndarray, M: int, seed: int, overrides: dict, svi: dict) -> dict:
    """One cell with the SVI engine (``--engine svi``): fit time split into the start, the epochs and the final
    pass, the time per epoch, prediction and action latency, peak RSS and the exact full-data bound."""
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.mhgp.svi import SVIEngine

    engine = SVIEngine(**svi)
    model = MHGP(M, seed=seed, engine=engine, **overrides)
    t0 = time.perf_counter()
    model.fit(S, A)
    fit_time = time.perf_counter() - t0
    t = engine.timings
    predict_ms, act_ms = latencies(model, S[0])
    warm_ms = predict_latency(model, S[0], steps=200)  # the predictor built: the time of a later call
    return {"N": int(S.shape[0]), "M": M, "engine": "svi", "predict_built_ms": warm_ms, "fit_s": fit_time,
            "start_s": t["start_s"],
            "epochs": t["epochs"], "epoch_s": t["epochs_s"] / max(t["epochs"], 1), "finish_s": t["finish_s"],
            "predict_ms": predict_ms, "act_ms": act_ms,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "elbo": model.elbo(),
            "used_components": int((model.posterior().resp.sum(0) >= 1).sum()), "svi": svi}


def run_cell(N: int, M: int, max_iter: int = 0, seed: int = 0, optimizer: str = "lbfgs", m_steps: int = 0,
             task: str | None = None, overrides: dict | None = None, svi: dict | None = None) -> dict:
    import torch

    from bdi_ppl.mhgp.collapsed.em import e_step, m_step, make_engine
    from bdi_ppl.mhgp.hyper import default_threads, torch_threads
    from bdi_ppl.mhgp.model import MHGP

    S, A = task_demos(task, N, seed) if task else wall_demos(N, seed)
    if svi is not None:
        return run_svi_cell(S, A, M, seed, overrides or {}, svi)
    kw: dict = {"optimizer": optimizer}
    if max_iter:
        kw["max_iter"] = max_iter
    if m_steps:
        kw["m_steps"] = m_steps
    kw.update(overrides or {})
    model = MHGP(M, seed=seed, **kw)
    t0 = time.perf_counter()
    model.fit(S, A)
    fit_time = time.perf_counter() - t0
    n_loops = len(model.history)
    # one extra optimisation loop at the converged state, timed on its own
    svi = make_engine(model)
    t0 = time.perf_counter()
    with torch_threads(default_threads(N)):
        e_step(model)
        m_step(model, svi)
    loop_time = time.perf_counter() - t0
    model._predictor = None
    t0 = time.perf_counter()
    model.predictor()
    cache_time = time.perf_counter() - t0
    predict_ms, act_ms = latencies(model, S[0])
    resp = model.posterior().resp
    lowrank_elbo = model.elbo()
    with torch.no_grad(), model._hyper_values():  # the Titsias trace terms ½ Σ_n w_n Δ_nn: what the split costs
        bv = model._bound()
        trace_nats = sum(0.5 * float((f.b * f.ny.resid).sum()) for f in bv.factors if hasattr(f, "ny"))
    ranks = model.ranks
    exact_elbo = float("nan")
    if N <= EXACT_MAX_N:
        with model.exact():  # the exact dense bound at the same factors and hyperparameters
            exact_elbo = model.elbo()
    return {
        "N": N, "M": M, "loop_s": loop_time, "fit_s": fit_time, "loops": n_loops, "ranks": ranks,
        "mean_loop_in_fit_s": fit_time / max(n_loops, 1), "cache_s": cache_time,
        "predict_ms": predict_ms, "act_ms": act_ms,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "used_components": int((resp.sum(0) >= 1).sum()), "elbo": lowrank_elbo, "exact_elbo": exact_elbo,
        "gap": exact_elbo - lowrank_elbo, "f_trace_nats": trace_nats,
        "max_rank": max([r for r in ranks["f"] + [ranks["g"]] if r is not None] or [0]),
    }



def collapsed_table(rows: list[dict]) -> str:
    """The markdown table of the collapsed engine's ``rows`` beside the thesis's Table C.1 (the docs' results page
    reads the committed rows through this)."""
    thesis = {(round(n, -2), m): v for (n, m), v in THESIS.items()}
    lines = ["| N | M | loop [s] | thesis loop [s] | speed-up | fit [s] (loops) | peak RSS [MB] "
             "| predict 1 state [ms] | thesis [ms] | act [ms] | comps used | max rank | exact − low-rank bound [nats] "
             "| bound |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tl, tp = thesis.get((r["N"], r["M"]), (float("nan"), float("nan")))  # other N: no thesis number
        lines.append(f"| {r['N']} | {r['M']} | {r['loop_s']:.3f} | {tl} | {tl / r['loop_s']:.1f}× | "
                     f"{r['fit_s']:.2f} ({r['loops']}) | {r['peak_rss_mb']:.0f} | {r['predict_ms']:.2f} | "
                     f"{1e3 * tp:.1f} | {r['act_ms']:.3f} | {r['used_components']} | {r['max_rank']} | "
                     f"{r['gap']:.1e} | {r['elbo']:.0f} |")
    return "\n".join(lines) + "\n"

def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="only N ≈ 700")
    ap.add_argument("--n", type=int, nargs="+", default=None, help="N values (default 700 1400)")
    ap.add_argument("--m", type=int, nargs="+", default=None, help="M values (default 2 5 10)")
    ap.add_argument("--max-iter", type=int, default=0, help="cap the fit's loops (0: model default)")
    ap.add_argument("--optimizer", default="lbfgs", choices=["lbfgs", "adam"], help="the M-step optimiser")
    ap.add_argument("--m-steps", type=int, default=0, help="iterations per M-step (0: model default)")
    ap.add_argument("--task", default=None, help="a chapter-4 task's expert demonstrations instead of synthetic data")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an MHGP keyword (a Python literal), e.g. --set max_rank=256 --set warm_start=True")
    ap.add_argument("--engine", default="collapsed", choices=["collapsed", "svi"],
                    help="the engine that fits each cell (svi: bdi_ppl.mhgp.svi.SVIEngine)")
    ap.add_argument("--svi", action="append", default=[], metavar="KEY=VALUE",
                    help="an SVIEngine setting (a Python literal), e.g. --svi batch_size=1024 --svi num_inducing=256")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--cell", nargs=3, type=int, metavar=("N", "M", "MAXIT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cell:
        svi = parse_overrides(args.svi) if args.engine == "svi" else None
        print(json.dumps(run_cell(*args.cell, optimizer=args.optimizer, m_steps=args.m_steps, task=args.task,
                                  overrides=parse_overrides(args.set), svi=svi)))
        return []
    ns = args.n or ((700,) if args.quick else (700, 1400))
    grid = [(n, m) for n in ns for m in (args.m or (2, 5, 10))]
    rows = []
    for N, M in grid:
        cmd = [sys.executable, __file__, "--cell", str(N), str(M), str(args.max_iter),
               "--optimizer", args.optimizer, "--m-steps", str(args.m_steps)]
        cmd += ["--task", args.task] if args.task else []
        cmd += [a for item in args.set for a in ("--set", item)]
        cmd += ["--engine", args.engine] + [a for item in args.svi for a in ("--svi", item)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            continue
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(f"done N={N} M={M}", file=sys.stderr)
    if args.engine == "svi":
        print("| N | M | fit [s] | start [s] | epochs | s / epoch | final pass [s] | peak RSS [MB] "
              "| predict 1 state [ms] | predict, built [ms] | act [ms] | comps used | bound |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['N']} | {r['M']} | {r['fit_s']:.1f} | {r['start_s']:.1f} | {r['epochs']} | "
                  f"{r['epoch_s']:.2f} | "
                  f"{r['finish_s']:.1f} | {r['peak_rss_mb']:.0f} | {r['predict_ms']:.2f} | "
                  f"{r.get('predict_built_ms', float('nan')):.2f} | {r['act_ms']:.3f} | "
                  f"{r['used_components']} | {r['elbo']:.0f} |")
    else:
        print(collapsed_table(rows), end="")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"argv": sys.argv[1:], "rows": rows}, fh, indent=1)
    return rows


if __name__ == "__main__":
    main()
