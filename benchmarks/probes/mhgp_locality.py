"""How much a locality-based (sparse) Nyström split could save at full N (issue 10, item 2, lever (a)).

The low-rank bound costs ``O(|support| r²)`` per factor (``U = K_NP L_PP⁻ᵀ``, ``Uᵀ diag(w) U``). A split that uses
the RBF kernel's locality would form ``K_PN W K_NP`` blockwise from each point's *neighbouring* pivots only (those
with ``k(x, p) > eps · k(x, x)``), at ``Σ_n k_n²`` instead of ``|support| r²``, but keep the ``r³`` solves.
This counts ``k_n`` on one (method, seed) pair's demonstrations of a chapter-4 run folder: the registry's model is
set up on all of them, every kernel's lengthscale is set to ``--lengthscale`` (the fits' own, e.g. 1.0–1.1 on
``wall_complex`` at κ = 0.4, printed by ``mhgp_fit_seeds.py``), one E-step is run, and each factor's pivots (every
component's on its pruned support, then q(g)'s on all points) are chosen **without** a rank budget (the exact
tolerance ``rank_tol``), as a bound within 1e-3 nats of the exact one needs.

    .venv/bin/python benchmarks/probes/mhgp_locality.py studies/ch4_wall_complex_kappa --method MHGP-BDI --seed 0 \\
        --lengthscale 1.05
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit_seeds import add_run_folder_arguments, replay_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_folder_arguments(ap, overrides=False)
    ap.add_argument("--lengthscale", type=float, default=1.05, help="every kernel's lengthscale")
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-16, 1e-20],
                    help="a pivot neighbours a point where k(x, p) > eps · k(x, x)")
    args = ap.parse_args(argv)
    if args.lengthscale <= 0:
        ap.error(f"--lengthscale must be > 0; got {args.lengthscale}")
    if any(not 0 < e < 1 for e in args.eps):
        ap.error(f"--eps values must be in (0, 1); got {args.eps}")
    torch.set_num_threads(1)
    m, _ = replay_model(args.run, args.method, args.seed, args.lengthscale, max_rank=None)  # the exact tolerance
    m.refresh_pivots()  # the next E-step's pivots: on the supports the first E-step pruned to
    S, rows = m._S, []
    with torch.no_grad():
        print(f"N = {S.shape[0]}, lengthscale {args.lengthscale}: ranks {m.ranks}")
        everyone = torch.arange(S.shape[0])
        factors = [(f"component {j}", piv, torch.nonzero(m.r[:, j] > 0).squeeze(-1)) for j, piv in enumerate(m._piv_f)]
        factors += [("q(g)", m._piv_g, everyone)] if m.heteroscedastic else []
        for name, piv, support in factors:
            if piv is None:
                print(f"{name}: dense path")
                continue
            d2 = torch.cdist(S[support], S[piv]) ** 2 / args.lengthscale**2
            for eps in args.eps:
                kn = (torch.exp(-0.5 * d2) > eps).sum(1).double()
                rec = {"factor": name, "rank": int(piv.numel()), "support": int(support.numel()), "eps": eps,
                       "neighbours_median": float(kn.median()), "neighbours_max": float(kn.max()),
                       "sparse_work": float((kn**2).sum()), "dense_work": float(support.numel() * piv.numel() ** 2)}
                rows.append(rec)
                print(f"{name}: rank {rec['rank']}, support {rec['support']}, eps {eps:g}: neighbouring "
                      f"pivots median {rec['neighbours_median']:.0f} (max {rec['neighbours_max']:.0f}); "
                      f"Σ k_n² / (|support| r²) = {rec['sparse_work'] / rec['dense_work']:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
