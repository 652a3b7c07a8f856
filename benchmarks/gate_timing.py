"""When DP-OnIL's gate (3.5) hands over on a constructed approach to a clearance, by ensemble size and fit seed.

Five demonstrations (:func:`bdi_ppl.envs.approach.approach_demos`) run along ``x`` from 0 to 10 at ``y ≈ 0``
(spread 0.05), 0.5 a step in the open and 0.08 a step from ``x = 7`` on (the approach; the clearance is ``x ≥ 8``),
with motor noise 10 % of the speed. The policy ensemble (:class:`~bdi_ppl.models.ensemble.EnsemblePolicy`, the
registry's networks) and the speed model (:class:`~bdi_ppl.models.precision.PrecisionEstimator`) are fitted to them
and ``χ`` is set at the 0.8 quantile of the training risk, as the registry's DP-OnIL_UCB does. The robot's path runs
``--offset`` beside the demonstrations; the table gives, per fit seed, the share of the path's states the gate hands
to the expert in the open (``x < 5``), on the approach and in the clearance, and where it first hands over beyond
``x = 5`` (:func:`bdi_ppl.envs.approach.gate_timing`); and, on the demonstrations' own line, the clearance-to-open
ratio of the precision, of ``σ²_θ`` and of their product:

    .venv/bin/python benchmarks/gate_timing.py --heads 5 25 --seeds 0 1 2 3 4 [--offset 0.03] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def gate_row(seed: int, heads: int, offset: float) -> dict:
    from bdi_ppl.envs.approach import CLEARANCE, END, OPEN, approach_demos, gate_timing
    from bdi_ppl.loops.gates import ThresholdGate
    from bdi_ppl.models.ensemble import EnsemblePolicy
    from bdi_ppl.models.precision import PrecisionEstimator
    from bdi_ppl.models.risk import CollisionRisk

    t0 = time.process_time()
    s, a, v = approach_demos(seed)
    policy = EnsemblePolicy(heads=heads, seed=seed).fit(s, a)
    precision = PrecisionEstimator(seed=seed).fit(s, v)
    gate = ThresholdGate(CollisionRisk(precision, policy, "ucb"), quantile=0.8).calibrate(s)
    timing = gate_timing(gate, offset)
    xs = np.linspace(0.0, END, 101)
    on_line = np.c_[xs, np.zeros_like(xs)]
    pre, var = precision.precision(on_line, kind="ucb"), policy.uncertainty(on_line)

    def ratio(f: np.ndarray) -> float:
        return float(f[xs >= CLEARANCE].mean() / f[xs < OPEN].mean())

    return {"seed": seed, "heads": heads, "offset": offset, **timing,
            "precision_ratio": ratio(pre), "variance_ratio": ratio(var), "risk_ratio": ratio(pre * var),
            "cpu_s": time.process_time() - t0}


def _first(row: dict) -> str:
    return "–" if row["first_beyond_open"] is None else f"{row['first_beyond_open']:.1f}"


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--heads", type=int, nargs="+", default=[5, 25])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--offset", type=float, default=0.03, help="the robot's path beside the demonstrations")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)
    rows = []
    print("| heads | fit seed | expert share: open | approach | clearance | first hand-over beyond x = 5 | "
          "on the line: Pre ratio | σ² ratio | risk ratio |\n|---|---|---|---|---|---|---|---|---|")
    for h in args.heads:
        for s in args.seeds:
            r = gate_row(s, h, args.offset)
            rows.append(r)
            print(f"| {h} | {s} | {100 * r['open']:.0f} % | {100 * r['approach']:.0f} % | "
                  f"{100 * r['clearance']:.0f} % | {_first(r)} | "
                  f"{r['precision_ratio']:.1f} | {r['variance_ratio']:.2f} | {r['risk_ratio']:.2f} |", flush=True)
            if args.json is not None:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps({"argv": vars(args) | {"json": str(args.json)}, "rows": rows},
                                                indent=1) + "\n")
    return rows


if __name__ == "__main__":
    main()
