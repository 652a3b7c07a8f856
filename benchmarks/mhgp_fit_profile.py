"""Where a full-N MHGP fit spends its time (issue 10, item 2), on one (GP method, seed) run's demonstrations.

Fits the method's registry model once on all the demonstrations that run collected and prints, per EM loop,
the bound, the ranks, the wall time and the cumulative number of M-step objective evaluations (uni-modal warm
start first, then the mixture); then, at the fitted state, each component's support (points with
``r_nm > 0``) and mass, the distribution of the responsibilities, and how many Nyström pivots each factor needs
without a rank budget at ``rank_tol`` of 1e-6 / 1e-4 / 1e-3 nats (the budget in use is ``max_rank``).

    .venv/bin/python benchmarks/mhgp_fit_profile.py runs/ch4_wall_complex_v6 --seed 0
    .venv/bin/python benchmarks/mhgp_fit_profile.py runs/ch4_wall_complex_v6 --seed 0 --set num_threads=2
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv: list[str] | None = None) -> dict:
    import torch
    from mhgp_fit import parse_overrides
    from mhgp_fit_seeds import add_run_folder_arguments, method_name, run_demonstrations

    from bdi_ppl.methods import fit_groups, get_method, split_gp_params
    from bdi_ppl.mhgp.collapsed import em as mhgp_em
    from bdi_ppl.mhgp.collapsed.lowrank import select_pivots
    from bdi_ppl.mhgp.model import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_folder_arguments(ap)
    args = ap.parse_args(argv)
    demos, _ = run_demonstrations(args.run, args.method, args.seed)
    kw, _, assignments = split_gp_params(
        get_method("disturbance", method_name(args.method)).resolve({"engine": "collapsed"}))
    groups = fit_groups(assignments, demos)
    kw.update(parse_overrides(args.set))

    evals, loops = [0], []
    loss, e_step = mhgp_em._loss, mhgp_em.e_step
    t0 = time.perf_counter()

    def counting_loss(model):
        evals[0] += 1
        return loss(model)

    def timed_e_step(model, *a, **k):
        bv, sweeps = e_step(model, *a, **k)
        loops.append({"M": model.num_components, "bound": float(bv.total), "sweeps": sweeps, "ranks": model.ranks,
                      "t": time.perf_counter() - t0, "evals": evals[0]})
        r = loops[-1]
        print(f"M={r['M']} bound {r['bound']:.1f} sweeps {sweeps} ranks {r['ranks']} t={r['t']:.0f} s "
              f"evals {r['evals']}", flush=True)
        return bv, sweeps

    mhgp_em._loss, mhgp_em.e_step = counting_loss, timed_e_step
    try:
        m = MHGP(seed=0, **kw).fit(demos.states, demos.actions, groups=groups)
    finally:
        mhgp_em._loss, mhgp_em.e_step = loss, e_step
    total = time.perf_counter() - t0
    r = m.r.numpy()
    rec = {"N": demos.num_transitions, "fit_s": total, "evals": evals[0], "loops": loops, "bound": m.elbo(),
           "support": (r > 0).sum(0).tolist(), "mass": r.sum(0).round(1).tolist(),
           "max_resp_quantiles": np.quantile(r.max(1), [0.1, 0.5, 0.9]).tolist(), "pivots_needed": {}}
    print(f"fit {total:.0f} s, {evals[0]} objective evaluations, N = {rec['N']}, bound {rec['bound']:.1f}")
    print(f"support per component {rec['support']}, mass {rec['mass']}, "
          f"max_m r_nm quantiles (10/50/90 %) {np.round(rec['max_resp_quantiles'], 2).tolist()}")
    with torch.no_grad(), m._hyper_values():
        b = m.r[:, :, None] * m._qg().e_inv[:, None, :]
        for tol in (1e-6, 1e-4, 1e-3):
            f = [int(select_pivots(m.kernel_f[k], m._S, tol, m._S.shape[0], weights=b[:, k].sum(-1),
                                   dense_fallback=False).numel()) for k in range(m.num_components)]
            g = (int(select_pivots(m.kernel_g, m._S, tol, m._S.shape[0], weights=m.Lambda.sum(1),
                                   dense_fallback=False).numel()) if m.heteroscedastic else None)
            rec["pivots_needed"][str(tol)] = {"f": f, "g": g}
            print(f"pivots needed at rank_tol {tol:g} nats: f {f}, g {g}")
    if args.json is not None:
        args.json.write_text(json.dumps(rec, indent=1))
    return rec


if __name__ == "__main__":
    main()
