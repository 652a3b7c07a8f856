"""Demonstration feasibility against the demonstrator's motor noise (issue 11; thesis 4.4.1, Fig 4.7 c,
Table 4.4): for each variant of a disturbance-injection sweep study (``experiments/ch4_demonstrator_calibration.toml``:
``sweep.expert.noise_scale``, the expert's signal-dependent motor noise κ), per method over seeds:

* demonstration success at the last iteration and over all iterations (disturbed demonstrations that reach the
  goal), and the learning failures (more than ``max_failures`` failed demonstrations in an iteration);
* task performance (the final policy's success over the test episodes);
* the injected level ``‖σ²(s)‖`` at the demonstrated states within ``--margin`` cm of an aperture and elsewhere
  (iterations k > 1, which inject), and its near / elsewhere ratio;
* the unperturbed expert's own success on that variant (``--expert-episodes`` test-noise episodes).

Writes ``kappa_sweep.md`` and ``kappa_sweep.png`` (demonstration success and the near-aperture level against κ,
one line per method) and returns the rows.

>>> # python -m paper_figures.kappa_sweep runs/ch4_demonstrator_calibration --expert-episodes 200
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from paper_figures._common import RunFolder, injected_demos, legend, near_fn, parser, plt, save
from paper_figures.calibration import expert_success


def _swept(spec: dict[str, Any]) -> tuple[str, float] | None:
    """The (single) swept expert value of a run spec, e.g. ``("noise_scale", 0.3)``."""
    expert = spec.get("overrides", {}).get("expert", {})
    return next(iter(sorted(expert.items()))) if len(expert) == 1 else None


def injected_levels(run: RunFolder, label: str, margin: float) -> tuple[float, float]:
    """Mean ``‖σ²(s)‖`` over the demonstrated states of the injecting iterations (k > 1), near a clearance
    (within ``margin`` cm of an aperture on a 2-D task; :func:`paper_figures._common.near_fn`) and elsewhere
    (``nan`` where there are none, or where the task defines no "near")."""
    near_of = near_fn(run.cfg["task"], margin)
    near, away = [], []
    for states, inj in injected_demos(run, label) if near_of is not None else ():
        level, mask = np.linalg.norm(inj, axis=1), near_of(states)
        near.append(level[mask])
        away.append(level[~mask])
    mean = lambda xs: float(np.concatenate(xs).mean()) if xs and np.concatenate(xs).size else float("nan")  # noqa: E731
    return mean(near), mean(away)


def main(args) -> list[dict[str, Any]]:
    if args.expert_episodes < 1:
        raise ValueError(f"--expert-episodes must be >= 1; got {args.expert_episodes}")
    run = RunFolder(args.run_folder)
    if run.cfg["loop"] != "disturbance":
        raise ValueError(f"run_folder {run.path} is a {run.cfg['loop']} study; kappa_sweep needs a disturbance one")
    rows: list[dict[str, Any]] = []
    experts: dict[tuple[str, float], dict[str, float]] = {}
    for spec in run.cfg["runs"]:
        results = run.by_label.get(spec["label"], [])
        swept = _swept(spec)
        if not results or swept is None:
            continue
        if swept not in experts:
            experts[swept] = expert_success(run.cfg, spec, args.expert_episodes)
        final = np.array([r["final_demo_success"] for r in results], float)
        every = np.array([np.mean([it["demo_success"] for it in r["iterations"]]) for r in results], float)
        perf = np.array([r["test_performance"] for r in results], float)
        done = ~np.isnan(perf)  # a learning failure has neither a final demonstration success nor a test
        near, away = injected_levels(run, spec["label"], args.margin)
        rows.append({"label": spec["label"], "method": spec["method"], "key": swept[0], "value": float(swept[1]),
                     "seeds": len(results), "learned": int(done.sum()),
                     "demo_final": float(final[done].mean()) if done.any() else float("nan"),
                     "demo_all": float(every.mean()),
                     "demo_all_std": float(every.std(ddof=1)) if len(every) > 1 else 0.0,
                     "learning_failures": int(sum(bool(r["learning_failure"]) for r in results)),
                     "performance": float(perf[done].mean()) if done.any() else float("nan"),
                     "performance_std": float(perf[done].std(ddof=1)) if done.sum() > 1 else 0.0,
                     "near_level": near, "away_level": away,
                     "near_over_away": near / away if away > 0 else float("nan"),
                     "expert_success": experts[swept]["success"]})
    if not rows:
        raise ValueError(f"{run.path} has no finished results of a swept expert value")
    rows.sort(key=lambda r: (r["method"], r["value"]))
    key = rows[0]["key"]
    lines = [f"| method | {key} | seeds | demo success % (final; seeds that learned) | "
             f"demo success % (all iterations) | learning failures | task performance % (seeds that learned) | "
             f"injected ‖σ²‖ ≤ {args.margin:g} cm of an aperture | "
             f"elsewhere | near / elsewhere | expert success % ({args.expert_episodes} episodes) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        learned = r["learned"] > 0
        final = f"{100 * r['demo_final']:.1f}" if learned else "—"
        perf = f"{100 * r['performance']:.1f} ± {100 * r['performance_std']:.1f}" if learned else "— (none learned)"
        lines.append(f"| {r['method']} | {r['value']:g} | {r['seeds']} | {final} | "
                     f"{100 * r['demo_all']:.1f} ± {100 * r['demo_all_std']:.1f} | {r['learning_failures']} | "
                     f"{perf} | {r['near_level']:.2e} | "
                     f"{r['away_level']:.2e} | {r['near_over_away']:.2f} | {100 * r['expert_success']:.1f} |")
    table = "\n".join(lines) + "\n"
    md = Path(args.out).with_suffix(".md") if args.out else run.path / "figures" / "kappa_sweep.md"
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(table)
    print(table)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        x = [r["value"] for r in rs]
        ax[0].errorbar(x, [100 * r["demo_all"] for r in rs], yerr=[100 * r["demo_all_std"] for r in rs],
                       marker="o", capsize=3, label=method)
        ax[1].plot(x, [r["near_level"] for r in rs], marker="o", label=method)
    xs = sorted({r["value"] for r in rows})
    ax[0].plot(xs, [100 * experts[(key, v)]["success"] for v in xs], "k^--", label="expert, unperturbed")
    ax[0].axhspan(60, 72, color="tab:green", alpha=0.1, label="≈ a third lost (thesis)")
    ax[0].set_xlabel(f"expert motor noise κ ({key})")
    ax[0].set_ylabel("demonstration success % (all iterations)")
    ax[0].set_ylim(-5, 105)
    legend(ax[0], fontsize=7)
    ax[1].set_xlabel(f"expert motor noise κ ({key})")
    ax[1].set_ylabel(f"injected ‖σ²‖ ≤ {args.margin:g} cm of an aperture")
    ax[1].set_yscale("log")
    legend(ax[1], fontsize=7)
    fig.suptitle(f"{run.cfg['name']} ({run.cfg['task']})")
    path = save(fig, run, "kappa_sweep", args.out)
    for r in rows:
        r["path"] = str(path)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("--expert-episodes", type=int, default=200, help="unperturbed expert episodes per κ")
    p.add_argument("--margin", type=float, default=1.0, help="cm from an aperture box that counts as near it")
    main(p.parse_args(sys.argv[1:]))
