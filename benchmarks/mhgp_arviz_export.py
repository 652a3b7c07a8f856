"""Time and memory of :func:`bdi_ppl.mhgp.diagnostics.arviz.to_inference_data` (issue 15, item 1) at N points.

The model is ``MHGP(M)`` on two noisy branches of a 2-D trajectory (``Q = 2``, ``D = 2``), set up with one
E-step (``max_iter=1``: the Nyström pivots and factors of a fit, without M-steps, so large N stays quick);
then one timed export of ``chains × draws`` (ArviZ imported beforehand), and a second, identical export under
``tracemalloc`` for the peak of numpy memory allocated during an export (torch's own buffers are not counted;
tracing slows it down, so it is not timed). ``idata_MB`` is the groups' nominal size (the point-valued
variables and ``z_prob`` are broadcast views, so they take less memory than that). One line per N.

    PYTHONPATH=. .venv/bin/python benchmarks/mhgp_arviz_export.py --n 1000 10000
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np


def data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n // 2)
    s = np.c_[t, np.sin(3 * t)]
    S = np.concatenate([s, s]) + 0.01 * rng.normal(size=(2 * (n // 2), 2))
    A = np.concatenate([np.c_[np.cos(2 * t), t], np.c_[-np.cos(2 * t), -t]]) + 0.05 * rng.normal(size=S.shape)
    return S, A


def main(argv: list[str] | None = None) -> list[dict]:
    import bdi_ppl.mhgp.diagnostics.arviz  # noqa: F401 (import ArviZ before timing)
    from bdi_ppl.mhgp.model import MHGP

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[1000])
    ap.add_argument("--components", type=int, default=5)
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--no-f", action="store_true", help="store_f=False")
    args = ap.parse_args(argv)
    rows = []
    for n in args.n:
        S, A = data(n)
        t0 = time.perf_counter()
        m = MHGP(args.components, seed=0, max_iter=1).fit(S, A)
        t_fit = time.perf_counter() - t0
        kw = dict(num_samples=args.draws, chains=args.chains, store_f=not args.no_f)
        t0 = time.perf_counter()
        idata = m.to_inference_data(**kw)
        t_exp = time.perf_counter() - t0
        del idata
        tracemalloc.start()
        idata = m.to_inference_data(**kw)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        size = sum(ds.nbytes for ds in (idata[g] for g in idata.groups()))
        row = {"N": S.shape[0], "M": args.components, "draws": args.draws, "chains": args.chains,
               "ranks": m.ranks, "fit_s": round(t_fit, 2), "export_s": round(t_exp, 2),
               "peak_numpy_MB": round(peak / 2**20, 1), "idata_MB": round(size / 2**20, 1)}
        print(row, flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    main()
