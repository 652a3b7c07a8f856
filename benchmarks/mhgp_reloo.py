"""PSIS-LOO against ``az.reloo`` and exact leave-one-group-out for a grouped MHGP fit (the README's table under
"One assignment per demonstration, against NUTS").

    .venv/bin/python benchmarks/mhgp_reloo.py --n 60 --groups 6
"""

from __future__ import annotations

import argparse
import time
import warnings

import arviz as az
import numpy as np

from bdi_ppl.mhgp.diagnostics.compare import two_branch_data, two_branch_groups
from bdi_ppl.mhgp.diagnostics.reloo import MHGPSamplingWrapper
from bdi_ppl.models import MHGP


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="points of the two-branch toy data")
    ap.add_argument("--groups", type=int, default=6, help="groups (even; row mod G, each on one branch)")
    ap.add_argument("--components", type=int, default=2)
    ap.add_argument("--draws", type=int, default=500, help="draws per chain of each record")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    S, A = two_branch_data(args.n, seed=args.seed)
    m = MHGP(num_components=args.components, seed=args.seed).fit(S, A, groups=two_branch_groups(args.n, args.groups))
    w = MHGPSamplingWrapper(m, num_samples=args.draws, chains=args.chains, seed=args.seed)
    psis = az.loo(w.idata_orig, pointwise=True)
    print(f"PSIS-LOO   elpd {psis.elpd_loo:.1f} (se {psis.se:.1f}); pareto k {np.round(psis.pareto_k.values, 2)}")
    for name, k in (("reloo k>0.7", 0.7), ("exact LOO", -np.inf)):
        t = time.perf_counter()
        res = az.reloo(w, loo_orig=psis, k_thresh=k, verbose=False)
        print(f"{name:11s} elpd {res.elpd_loo:.1f} (se {res.se:.1f}) in {time.perf_counter() - t:.0f} s; "
              f"loo_i {np.round(res.loo_i.values, 1)}")


if __name__ == "__main__":
    main()
