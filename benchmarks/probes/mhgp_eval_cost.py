"""What one M-step objective evaluation and one E-step pivot refresh cost at full N (issue 10, item 2).

Sets up the method's registry model on all the demonstrations one (method, seed) pair of a chapter-4 run folder
collected, sets every kernel's lengthscale to ``--lengthscale`` (the fitted ones are ≈ 0.5 on the wall tasks, so
every factor needs the full rank budget), runs one E-step (which prunes the responsibilities to each component's
support), then times the objective's forward and backward pass (``mhgp_em._loss``) and ``refresh_pivots``,
``--repeat`` times each, and prints the medians. The E-step cost of a fit is one refresh per EM loop; the M-step
cost is about 14 evaluations per loop (L-BFGS, ``m_steps = 10``, strong-Wolfe line search).

    .venv/bin/python benchmarks/probes/mhgp_eval_cost.py studies/ch4_demonstrator_calibration_v2 \\
        --method "MHGP-BDI noise_scale=0.4" --seed 0
    .venv/bin/python benchmarks/probes/mhgp_eval_cost.py RUN --components 1      # a warm start's uni-modal fit
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the maintained benchmarks it builds on


def _median_time(fn, repeat: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> dict:
    from mhgp_fit import parse_overrides
    from mhgp_fit_seeds import add_run_folder_arguments, replay_model

    from bdi_ppl.mhgp.collapsed import em as mhgp_em
    from bdi_ppl.mhgp.hyper import torch_threads

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_folder_arguments(ap)
    ap.add_argument("--components", type=int, help="override num_components (1: a warm start's uni-modal fit)")
    ap.add_argument("--lengthscale", type=float, default=0.3, help="every kernel's lengthscale")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1; got {args.repeat}")
    if args.lengthscale <= 0:
        ap.error(f"--lengthscale must be > 0; got {args.lengthscale}")
    overrides = parse_overrides(args.set)
    if args.components is not None:
        overrides["num_components"] = args.components
    m, demos = replay_model(args.run, args.method, args.seed, args.lengthscale, **overrides)
    params = mhgp_em.m_step_parameters(m)
    parts: dict[str, float] = {}

    def evaluation():
        for p in params:
            p.grad = None
        t = time.perf_counter()
        loss = mhgp_em._loss(m)
        parts["forward"] = time.perf_counter() - t
        loss.backward()

    with torch_threads(m.num_threads):
        total = _median_time(evaluation, args.repeat)
        refresh = _median_time(m.refresh_pivots, args.repeat)
    rec = {"N": demos.num_transitions, "M": m.num_components, "ranks": m.ranks,
           "support": (m.r > 0).sum(0).tolist(), "threads": m.num_threads, "evaluation_s": total,
           "forward_s": parts["forward"], "refresh_pivots_s": refresh}
    print(f"N = {rec['N']}, M = {rec['M']}, ranks {rec['ranks']}, support {rec['support']}, "
          f"{rec['threads']} thread(s)")
    print(f"objective forward + backward {total:.3f} s (forward {parts['forward']:.3f} s), "
          f"pivot refresh {refresh:.3f} s")
    if args.json is not None:
        args.json.write_text(json.dumps(rec, indent=1))
    return rec


if __name__ == "__main__":
    main()
