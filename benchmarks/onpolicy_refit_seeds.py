"""How much a chapter-3 policy's robot-autonomous success depends on the fit itself: refit the ensemble policy on
the training data one on-policy pair had after iteration ``k`` (its initial demonstrations and, of each later
iteration, the expert-mode pairs within the budget, as ``loops/onpolicy.py`` keeps them) with several seeds, and
test each fit autonomously.

The pair's folder must hold its per-iteration episodes (``iter<k>_episodes.npz``; the ring-sim study does not commit
them, so re-run the pair first, e.g. ``bdi-ppl run experiments/ur5e_ring_threading_sim.toml --methods DP-OnIL_UCB
--seeds 1 --out /tmp/ucb_s1``):

    .venv/bin/python benchmarks/onpolicy_refit_seeds.py /tmp/ucb_s1/results/DP-OnIL_UCB/seed1 --iter 3 \
        --fit-seeds 0 1 2 --test 30

Each fit's row also says how far its test actions leave the training actions (:func:`extrapolation`), in its failed
and its successful episodes, how many epochs it ran and, with held-out stopping (``--set validation=0.2``: each head
holds out whole episodes of the data), each head's best epoch and its held-out squared error there. ``--json PATH``
writes the run's arguments and rows to ``PATH`` after every fit (``benchmarks/results/refit_heldout/`` holds the
2026-12-25 runs).

With the method's ``continue_fits`` (``--set continue_fits=true``, or a pair that ran with it) a refit is the loop's
chain of fits: on the data after iterations 0, 1, …, ``k``, each fit starting from the last one's weights.

A swept run's pair (its folder is the run's label, e.g. ``results/BC_subject=subject_b/seed0``) is refit with that
run's method and hyperparameters; a single-network method (BC, DAgger, HG-DAgger) is refit as one network.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def training_data(folder: Path, k: int, budget: int):
    """The data the loop's fit after iteration ``k`` saw: ``iter0_demos`` and each later iteration's expert-mode
    pairs, cut at ``budget`` expert actions per iteration (``loops.onpolicy``)."""
    from bdi_ppl.data import Demonstrations
    from bdi_ppl.loops.onpolicy import _cut

    parts = [Demonstrations.load(folder / "iter0_demos.npz")]
    for j in range(1, k + 1):
        ep = Demonstrations.load(folder / f"iter{j}_episodes.npz")
        got = 0
        for e in np.unique(ep.episode):
            if got >= budget:
                break
            cut = _cut(ep.select(ep.episode == e), budget - got)
            if cut.expert_mode.any():
                parts.append(cut.expert_only())
                got += int(cut.expert_mode.sum())
    return Demonstrations.concatenate(parts)


def refit_setup(pair: Path, k: int, overrides: dict | None = None):
    """What a refit of ``pair`` (``results/<label>/seed<j>`` of a chapter-3 run folder) after iteration ``k`` needs:
    ``(row, data, kw, env)``: the run's record of the pair's method (``row["method"]``, its label and
    hyperparameters), its training data (:func:`training_data`), the ``EnsemblePolicy`` keywords of its method's
    hyperparameters with ``overrides`` on top (the seed left to the caller), and the run's task.

    :raises SystemExit: no run of the folder has its results in ``pair``.
    """
    from bdi_ppl.envs import make_task
    from bdi_ppl.methods import _nn, ensemble_heads, get_method
    from bdi_ppl.run_folder import result_path

    run = pair.parents[2]
    cfg = json.loads((run / "config.json").read_text())
    # the pair's own record names its method and label (a swept run's folder is its label, e.g. "BC_subject=...")
    row = next((r for r in cfg["runs"] if result_path(run, r["label"], 0).parent == pair.parent), None)
    if row is None:
        raise SystemExit(f"{pair}: no run of {run / 'config.json'} has its results in {pair.parent}")
    budget = int(cfg["loop_config"]["pairs_per_iteration"])
    data = training_data(pair, k, budget)
    params = get_method("onpolicy", row["method"]).resolve({**row.get("hyperparameters", {}), **(overrides or {})})
    # the method's policy: an ensemble of num_heads, or one network (BC, DAgger, HG-DAgger)
    kw = {**_nn(params, np.random.default_rng(0)), **ensemble_heads(params)}
    env = make_task(cfg["task"], **{**cfg.get("task_options", {}), **row.get("overrides", {}).get("task_options", {})})
    return {**row, "resolved": params, "budget": budget}, data, kw, env


def fit_policy(pair: Path, k: int, row: dict, data, kw: dict, seed: int):
    """One refit after iteration ``k`` (``row``, ``data``, ``kw``: :func:`refit_setup`'s): a fresh fit of ``data``
    from ``seed``, or, with the method's ``continue_fits``, the loop's chain of fits, on the data after iterations
    0, 1, …, ``k``, each starting from the last one's weights (``warm_start``)."""
    from bdi_ppl.models.ensemble import EnsemblePolicy

    if not row["resolved"].get("continue_fits", False):
        return EnsemblePolicy(**{**kw, "seed": seed}).fit(data.states, data.actions, groups=data.episode)
    pi = EnsemblePolicy(**{**kw, "seed": seed})
    for j in range(k + 1):
        d = data if j == k else training_data(pair, j, row["budget"])
        pi.seed = seed * 1_000 + j  # each fit its own draws, as the loop's fits take theirs from one generator
        pi.fit(d.states, d.actions, groups=d.episode)
        pi.warm_start = True
    return pi


def extrapolation(policy, ev, train_actions: np.ndarray) -> dict:
    """How far the policy's test actions leave its training actions: the share of test steps (of the failed and of
    the successful episodes) at which some action dimension lies outside the training range by more than a tenth of
    that range, and the largest test action norm against the largest training one."""
    lo, hi = train_actions.min(axis=0), train_actions.max(axis=0)
    margin = 0.1 * np.maximum(hi - lo, 1e-12)
    out: dict = {"train_max_norm": float(np.linalg.norm(train_actions, axis=1).max())}
    for name, want in (("failed", False), ("succeeded", True)):
        acts = [np.array([policy.act(x) for x in tr[:-1]]) for tr, ok in zip(ev.trajectories, ev.outcomes, strict=True)
                if ok == want]
        if not acts:
            out[f"out_of_range_{name}"] = out[f"max_norm_{name}"] = None
            continue
        a = np.vstack(acts)
        out[f"out_of_range_{name}"] = float(np.mean(np.any((a < lo - margin) | (a > hi + margin), axis=1)))
        out[f"max_norm_{name}"] = float(np.linalg.norm(a, axis=1).max())
    return out


def main(argv: list[str] | None = None) -> list[dict]:
    from bdi_ppl.config import parse_overrides
    from bdi_ppl.loops.common import evaluate_policy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pair", type=Path, help="a chapter-3 pair's folder, results/<method>/seed<k>")
    ap.add_argument("--iter", type=int, required=True, help="refit on the data after this iteration")
    ap.add_argument("--fit-seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--test", type=int, default=30, help="autonomous test episodes per fit")
    ap.add_argument("--test-seed", type=int, default=123)
    ap.add_argument("--constant-actions", choices=["exact", "fit"], default=None,
                    help="override the registry's constant_actions (BatchedPolicy)")
    ap.add_argument("--binary-actions", choices=["threshold", "fit"], default=None,
                    help="override the registry's binary_actions (BatchedPolicy)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one of the method's hyperparameters (a TOML literal), e.g. lr=1e-2; repeatable")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH",
                    help="also write the run (its arguments and every finished fit's row) to PATH, after each fit")
    args = ap.parse_args(argv)
    flags = {k: v for k, v in (("constant_actions", args.constant_actions), ("binary_actions", args.binary_actions))
             if v is not None}
    # parse_overrides' values and the flags are checked by resolve (an unknown hyperparameter raises)
    row, data, kw, env = refit_setup(args.pair, args.iter, {**parse_overrides(args.set), **flags})
    method = row["method"]
    rows = []
    for s in args.fit_seeds:
        t0 = time.process_time()
        pi = fit_policy(args.pair, args.iter, row, data, kw, s)
        fit_cpu = time.process_time() - t0
        ev = evaluate_policy(env, pi, args.test, np.random.default_rng(args.test_seed), keep_trajectories=args.test)
        rep = pi.fit_report
        rows.append({"fit_seed": s, "success": ev.success_rate, "terminations": ev.terminations,
                     **extrapolation(pi, ev, data.actions), "epochs": rep.epochs, "best_epochs": rep.best_epochs,
                     "held_out_mse": None if rep.validation_losses is None  # each head's best (standardised units)
                     else np.min(rep.validation_losses, axis=0).tolist(),
                     "fit_cpu_s": fit_cpu, "cpu_s": time.process_time() - t0})
        print(json.dumps(rows[-1]), flush=True)
        if args.json is not None:  # rewritten after every fit: a stopped run keeps its finished fits
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"pair": str(args.pair), "method": method, "iter": args.iter,
                                             "test": args.test, "test_seed": args.test_seed, "set": args.set,
                                             "hyperparameters": {k: v for k, v in kw.items() if k != "seed"},
                                             "transitions": data.num_transitions, "rows": rows}, indent=1) + "\n")
    print(f"{method} iteration {args.iter} ({data.num_transitions} transitions, constant_actions="
          f"{kw['constant_actions']}, binary_actions={kw['binary_actions']}, lr={kw['lr']}, "
          f"weight_decay={kw['weight_decay']}, validation={kw.get('validation', 0.0)}): success per fit seed "
          f"{[r['success'] for r in rows]}")
    return rows


if __name__ == "__main__":
    main()
