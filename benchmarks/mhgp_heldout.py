"""Held-out log predictive density of left-out demonstrations: the collapsed engine against the SVI engine on the same
training demonstrations of a chapter-4 run folder.

Every ``--every``-th demonstration of one (method, seed) pair is left out; the first demonstrations of the rest, as
many as hold ``--n`` points, are the training data. Both engines fit the registry's MHGP of ``--method`` (one
assignment per demonstration, as the registry fits it) with the same seed; each left-out demonstration's density is
the mixture over components of the product of its actions' predictive densities ((4.31), (4.32)),

    log p(a_{1:T} | s_{1:T}) = log Σ_m E[π_m] Π_t N(a_t; μ*_m(s_t), σ²*_m(s_t)),

reported per left-out point (nats), with each fit's time and bound.

    .venv/bin/python benchmarks/mhgp_heldout.py studies/ch4_wall_complex_kappa --seed 0 --n 2500
    .venv/bin/python benchmarks/mhgp_heldout.py studies/ch4_wall_complex_kappa --seed 0 --n 2500 --svi num_inducing=512
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.special import logsumexp


def heldout_density(model, demos) -> float:
    """Mean log predictive density per point of ``demos`` (a list of ``(S [T, Q], A [T, D])``) under ``model``."""
    from bdi_ppl.mhgp.predict import predictive_loglik

    pred = model.predictor()
    total, points = 0.0, 0
    for S, A in demos:
        mean, c2 = pred.components(S)
        g_mean, g_var = pred.disturbance(S)
        ll = predictive_loglik(mean, c2 + np.exp(g_mean + 0.5 * g_var)[None], A).sum(1)  # [M]
        total += float(logsumexp(ll + np.log(np.maximum(pred.weights, 1e-300))))
        points += S.shape[0]
    return total / points


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit import parse_overrides
    from mhgp_fit_seeds import run_demonstrations

    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.mhgp.svi import SVIEngine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a chapter-4 run folder")
    ap.add_argument("--method", default="MHGP-BDI")
    ap.add_argument("--seed", type=int, default=0, help="the run folder's seed")
    ap.add_argument("--fit-seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=2500, help="training points (whole demonstrations, at least this many)")
    ap.add_argument("--every", type=int, default=5, help="leave out every k-th demonstration")
    ap.add_argument("--svi", action="append", default=[], metavar="KEY=VALUE", help="an SVIEngine setting")
    ap.add_argument("--engines", nargs="+", default=["collapsed", "svi"], choices=["collapsed", "svi"])
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)

    demos, _ = run_demonstrations(args.run, args.method, args.seed)
    spec, _, assignments = split_gp_params(get_method("disturbance", args.method).resolve())
    episodes = np.unique(demos.episode)
    held = {int(e) for e in episodes[args.every - 1::args.every]}
    test = [(demos.states[demos.episode == e], demos.actions[demos.episode == e]) for e in sorted(held)]
    train_eps, count = [], 0
    for e in episodes:
        if int(e) in held:
            continue
        if count >= args.n:
            break
        train_eps.append(e)
        count += int((demos.episode == e).sum())
    keep = np.isin(demos.episode, train_eps)
    S, A = demos.states[keep], demos.actions[keep]
    groups = fit_groups(assignments, demos)[keep]
    rows = []
    for engine in args.engines:
        kw = dict(spec, seed=args.fit_seed)
        kw.pop("assignments", None)
        kw["engine"] = SVIEngine(**parse_overrides(args.svi)) if engine == "svi" else None
        t0 = time.perf_counter()
        m = MHGP(**kw).fit(S, A, groups=groups)
        fit_s = time.perf_counter() - t0
        rows.append({"engine": engine, "train_points": int(S.shape[0]), "train_demos": len(train_eps),
                     "test_points": int(sum(s.shape[0] for s, _ in test)), "test_demos": len(test),
                     "fit_s": fit_s, "bound": m.elbo(), "bound_per_point": m.elbo() / S.shape[0],
                     "heldout_lpd": heldout_density(m, test),
                     "mass": np.round(m.posterior().resp.sum(0)).astype(int).tolist(),
                     "svi": parse_overrides(args.svi) if engine == "svi" else None})
        r = rows[-1]
        print(f"{engine:9s} N {r['train_points']} ({r['train_demos']} demos)  fit {fit_s:.0f} s  bound/pt "
              f"{r['bound_per_point']:.3f}  held-out lpd/pt {r['heldout_lpd']:.3f} ({r['test_points']} points, "
              f"{r['test_demos']} demos)  mass {r['mass']}", flush=True)
        if args.json is not None:  # a finished fit is never lost
            args.json.write_text(json.dumps({"argv": argv, "rows": rows}, indent=1))
    if len(rows) == 2:
        print(f"svi - collapsed: {rows[1]['heldout_lpd'] - rows[0]['heldout_lpd']:+.3f} nats per held-out point")
    return rows


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
