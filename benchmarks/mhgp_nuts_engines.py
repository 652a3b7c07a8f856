"""NUTS against each engine's variational posterior at small N: the collapsed engine and the SVI engine each fit
MHGP on the same two-branch data (:func:`~bdi_ppl.mhgp.diagnostics.compare.two_branch_data`), and NUTS samples the
same model at each fit's hyperparameters (:func:`~bdi_ppl.mhgp.diagnostics.compare.compare_vi_nuts`, whose
agreement rule gives each row's verdict: a mean within ``0.5·sd + 3·MCSE`` of NUTS's, a variance within a factor
0.8–1.25). Prints, per engine, the verdicts per quantity and the fit's bound; ``--out`` writes each engine's report
(tables, trace and rank plots) into a subfolder.

    .venv/bin/python benchmarks/mhgp_nuts_engines.py --n 60 --chains 2 --samples 400 \\
        --json benchmarks/results/nuts_engines_n60.json
    .venv/bin/python benchmarks/mhgp_nuts_engines.py --n 60 --chains 2 --samples 400 --svi "start='mixture'" \\
        --engines svi --json benchmarks/results/nuts_engines_n60_mixture.json
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> list[dict]:
    from mhgp_fit import parse_overrides

    from bdi_ppl.mhgp.diagnostics.compare import compare_vi_nuts, two_branch_data, write_report
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.mhgp.svi import SVIEngine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=60, help="points of the two-branch data")
    ap.add_argument("--components", type=int, default=2)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--samples", type=int, default=400, help="NUTS draws (and as many warm-up steps) a chain")
    ap.add_argument("--num-inducing", type=int, default=None, help="the SVI engine's (default: every point)")
    ap.add_argument("--svi", action="append", default=[], metavar="KEY=VALUE", help="an SVIEngine setting")
    ap.add_argument("--engines", nargs="+", default=["collapsed", "svi"], choices=["collapsed", "svi"])
    ap.add_argument("--out", type=Path, help="write each engine's report into OUT/<engine>")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)

    S, A = two_branch_data(args.n, seed=0)
    points = np.array([[0.5], [1.5], [2.5]])
    svi = {"num_inducing": args.num_inducing or args.n, **parse_overrides(args.svi)}
    engines = {"collapsed": None, "svi": SVIEngine(**svi)}
    rows = []
    for name, engine in ((k, v) for k, v in engines.items() if k in args.engines):
        t0 = time.perf_counter()
        m = MHGP(args.components, seed=0, engine=engine).fit(S, A)
        fit_s = time.perf_counter() - t0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cmp = compare_vi_nuts(m, points, num_chains=args.chains, num_samples=args.samples,
                                  warmup_steps=args.samples, vi_samples=1000, disable_progbar=True)
        if args.out:
            write_report(cmp, args.out / name)
        verdicts: dict[str, Counter] = {}
        for r in cmp.rows:
            verdicts.setdefault(r["quantity"], Counter())[r["verdict"]] += 1
        rows.append({"engine": name, "n": args.n, "svi": svi if engine is not None else None, "bound": m.elbo(),
                     "fit_s": fit_s, "nuts_s": cmp.nuts_seconds,
                     "verdicts": {q: dict(c) for q, c in verdicts.items()},
                     "agree": sum(c["agree"] for c in verdicts.values()),
                     "rows": len(cmp.rows), "table": cmp.rows})
        summary = "; ".join(f"{q}: {dict(c)}" for q, c in verdicts.items())
        print(f"{name}: bound {m.elbo():.2f}  fit {fit_s:.1f} s  NUTS {cmp.nuts_seconds:.0f} s  agree "
              f"{rows[-1]['agree']}/{len(cmp.rows)}  ({summary})", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"argv": argv, "rows": rows}, indent=1, default=float))
    return rows


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
