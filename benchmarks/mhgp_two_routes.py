"""MHGP configurations on the two-route check task (:mod:`bdi_ppl.envs.two_routes`): how many fits go
round the wall, over demonstration seeds × fit seeds (3 starts each: the origin and ±0.02 off it; a fit
counts as a success if all three reach the goal).

    .venv/bin/python benchmarks/mhgp_two_routes.py                       # every configuration, 4 × 3 fits
    .venv/bin/python benchmarks/mhgp_two_routes.py --configs thesis default --demo-seeds 4 --fit-seeds 3
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

STARTS = [(0.0, 0.0), (0.0, 0.02), (0.0, -0.02)]


def configs() -> dict:
    from bdi_ppl.mhgp.model import MHGP

    t = MHGP.thesis_defaults
    return {
        "thesis": lambda m, s: t(num_components=m, seed=s),                          # (4.34), cold, unit RBF
        "thesis_gated": lambda m, s: t(num_components=m, seed=s, select="gated"),
        "thesis_warm_gated": lambda m, s: t(num_components=m, seed=s, select="gated", warm_start=True),
        "default": lambda m, s: MHGP(num_components=m, seed=s),                        # cold, gated, ScaleKernel
        "cold_variance": lambda m, s: MHGP(num_components=m, seed=s, select="variance"),
        "registry": lambda m, s: MHGP(num_components=m, seed=s, warm_start=True),      # warm, gated (methods._GP)
        "registry_c21_warm": lambda m, s: MHGP(num_components=m, seed=s, warm_start=True,  # the warm start from
                                               warm_lengthscales=(1.0,)),                 # C.2.1's lengthscale only
        "best_gated": lambda m, s: MHGP(num_components=m, seed=s, warm_start="best"),
        # one assignment per demonstration (fit(..., groups=)), with the registry's start or the bound-chosen
        # warm lengthscale (×1 or ×0.1)
        "registry_demo": lambda m, s: MHGP(num_components=m, seed=s, warm_start=True),
        "registry_demo_ls01": lambda m, s: MHGP(num_components=m, seed=s, warm_start=True,
                                                warm_lengthscales=(1.0, 0.1)),
        "thesis_demo": lambda m, s: t(num_components=m, seed=s),
        # the registry's (methods._GP): registry_demo_ls01 whose episodes keep to the components they started on
        "registry_gate": lambda m, s: MHGP(num_components=m, seed=s, warm_start=True, warm_lengthscales=(1.0, 0.1),
                                           episode_gate=True),
    }


#: configurations fitted with one assignment per demonstration
GROUPED = ("registry_demo", "registry_demo_ls01", "thesis_demo", "registry_gate")


def main(argv: list[str] | None = None) -> dict:
    from bdi_ppl.envs.two_routes import two_routes_demos, two_routes_outcome

    table = configs()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", default=list(table), choices=list(table))
    ap.add_argument("--components", type=int, default=3)
    ap.add_argument("--demo-seeds", type=int, default=4)
    ap.add_argument("--fit-seeds", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    out = {}
    for name in args.configs:
        rows = []
        for ds in range(args.demo_seeds):
            S, A, E = two_routes_demos(seed=ds, episodes=True)
            for fs in range(args.fit_seeds):
                t0 = time.perf_counter()
                m = table[name](args.components, fs).fit(S, A, groups=E if name in GROUPED else None)
                ends = [two_routes_outcome(m.as_policy().act, s) for s in STARTS]
                rows.append({"demo_seed": ds, "fit_seed": fs, "outcomes": ends, "elbo": m.elbo(),
                             "mass": np.round(m.posterior().resp.sum(0)).astype(int).tolist(),
                             "fit_s": time.perf_counter() - t0})
                print(f"{name} demo seed {ds} fit seed {fs}: {ends} bound {m.elbo():.1f} mass {rows[-1]['mass']}",
                      flush=True)
        wins = sum(all(e == "goal" for e in r["outcomes"]) for r in rows)
        print(f"{name}: {wins}/{len(rows)} fits go round the wall", flush=True)
        out[name] = {"wins": wins, "fits": len(rows), "rows": rows}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"argv": argv, "results": out}, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
