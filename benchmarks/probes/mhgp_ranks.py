"""How many Nyström pivots an MHGP factor needs on a chapter-4 task's demonstrations, and why full-N fits
are slow there.

Fits the uni-modal model (``MHGP(1)``, what the registry's warm start fits first) on ``--fit-points``
evenly thinned transitions of 40 clean expert demonstrations, prints its hyperparameters, then counts
the pivots :func:`~bdi_ppl.mhgp.collapsed.lowrank.select_pivots` needs at its f-kernel to bring the
Titsias trace term within ``--tol`` nats at ``N`` points: for the uni-modal factor (every point at the
mean fitted precision) and for each component of ``M = 5`` with the initial k-means responsibilities.

    .venv/bin/python benchmarks/probes/mhgp_ranks.py --task wall_complex --n 2500 10000
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit import task_demos

    from bdi_ppl.mhgp.collapsed.lowrank import select_pivots
    from bdi_ppl.mhgp.initialise import init_resp
    from bdi_ppl.mhgp.model import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="wall_complex")
    ap.add_argument("--n", type=int, nargs="+", default=[2500, 10000])
    ap.add_argument("--fit-points", type=int, default=1000)
    ap.add_argument("--tol", type=float, default=1e-6, help="trace-term tolerance in nats (MHGP's rank_tol)")
    args = ap.parse_args(argv)
    S, A = task_demos(args.task, max(args.n), 0)
    keep = np.unique(np.linspace(0, len(S) - 1, args.fit_points).round().astype(int))
    t = time.perf_counter()
    uni = MHGP(1, seed=0).fit(S[keep], A[keep])
    k = uni.kernel_f[0]
    with torch.no_grad(), uni._hyper_values():
        e_inv = uni._qg().e_inv
        print(f"uni-modal fit on {len(keep)} points: {time.perf_counter() - t:.0f} s; f lengthscale "
              f"{float(k.base_kernel.lengthscale):.2f}, outputscale {float(k.outputscale):.3g}; noise std "
              f"{float(e_inv.max()) ** -0.5:.3g}–{float(e_inv.min()) ** -0.5:.3g}")
        w = float(e_inv.sum(1).mean())  # Σ_d E[e^{-g_nd}], the mean precision of a point
    rows = []
    for N in args.n:
        idx = np.unique(np.linspace(0, len(S) - 1, N).round().astype(int))
        St = torch.as_tensor(S[idx], dtype=torch.float64)
        with torch.no_grad():
            t = time.perf_counter()
            uni_rank = select_pivots(k, St, args.tol, len(idx), weights=torch.full((len(idx),), w, dtype=torch.float64),
                                     dense_fallback=False).numel()
            secs = time.perf_counter() - t
            r = torch.as_tensor(init_resp(S[idx], A[idx], 5, "kmeans", 0))
            comp = [select_pivots(k, St, args.tol, len(idx), weights=w * r[:, m], dense_fallback=False).numel()
                    for m in range(5)]
        rows.append({"N": len(idx), "uni_rank": uni_rank, "component_ranks": comp, "pivot_s": secs})
        print(f"N = {len(idx)}: uni-modal factor {uni_rank} pivots ({secs:.1f} s); components (k-means q(Z)) {comp}")
    return rows


if __name__ == "__main__":
    main()
