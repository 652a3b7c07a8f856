"""Task-difficulty calibration on a baseline (issue 12's protocol): for each variant of a sweep study
(``experiments/ch3_aperture_calibration.toml`` with ``--set sweep.task_options.NAME=[...]`` or
``sweep.expert.NAME=[...]``), the baseline's final robot-autonomous success over seeds, how its final
test episodes ended, and the unperturbed expert's own success on that variant (measured here, from
the test-noise starts); also the baseline's success after every iteration (its learning curve over
the expert-action budget) and how far its final test states strayed from the demonstrated ones
(:func:`test_distance`). Writes ``calibration.md`` (the table) and ``calibration.png`` beside the
figures of the run folder and returns the rows.

>>> # python -m paper_figures.calibration runs/cal_inertia --expert-episodes 200
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from paper_figures._common import RunFolder, legend, parser, plt, save


def _variant(run: dict[str, Any]) -> str:
    over = run.get("overrides", {})
    parts = [f"{name}={value}" for section in ("task_options", "expert", "loop_config")
             for name, value in sorted(over.get(section, {}).items())]
    return ", ".join(parts) or "(as configured)"


def expert_success(cfg: dict[str, Any], run: dict[str, Any], episodes: int, seed: int = 0) -> dict[str, float]:
    """The expert's success rate and mean length on ``run``'s variant of the task (test-noise starts,
    seeded: episode seeds from ``seed``, the expert's generator from ``seed + 1``)."""
    from bdi_ppl.config import run_sections
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect

    sec = run_sections(cfg, run)
    env = make_task(cfg["task"], **sec["task_options"])
    demos = collect(env, make_expert(env, np.random.default_rng(seed + 1), **sec["expert"]), episodes,
                    np.random.default_rng(seed), noise="test")
    return {"success": float(demos.success.mean()), "mean_length": demos.num_transitions / episodes}


def test_distance(run: RunFolder, label: str, seed: int) -> float | None:
    """Median over the kept final test episodes of the largest distance (cm) from a test position to the
    nearest demonstrated position (the initial demonstrations and every expert-mode step), or None when
    the artifacts are missing. The position is the task's ``pos_dims`` (the registry row: ``(0, 1)`` on the
    2-D tasks, in cm; the tcp ``(6, 7, 8)`` of the 12-D UR5e chapter-3 states, in m, reported in cm)."""
    from scipy.spatial import cKDTree

    from bdi_ppl.data import Demonstrations
    from bdi_ppl.envs.registry import get_task
    from paper_figures._common import npz_list

    init, tests = run.artifact(label, seed, "iter0_demos.npz"), run.artifact(label, seed, "test_trajectories.npz")
    if not (init.exists() and tests.exists()):
        return None
    spec = get_task(run.cfg["task"])
    dims, to_cm = list(spec.pos_dims), (100.0 if spec.units == "m" else 1.0)
    states = [Demonstrations.load(init).states[:, dims]]
    for p in init.parent.glob("iter*_episodes.npz"):
        d = Demonstrations.load(p)
        states.append(d.states[d.expert_mode][:, dims])
    tree = cKDTree(np.vstack(states))
    return float(to_cm * np.median([tree.query(t[:, dims])[0].max() for t in npz_list(tests)]))


def main(args) -> list[dict[str, Any]]:
    if args.expert_episodes < 1:
        raise ValueError(f"--expert-episodes must be >= 1; got {args.expert_episodes}")
    run = RunFolder(args.run_folder)
    rows: list[dict[str, Any]] = []
    for spec in run.cfg["runs"]:
        results = sorted(run.by_label.get(spec["label"], []), key=lambda r: r["seed"])
        if not results:
            continue
        auto = np.array([r["autonomous_success"] for r in results], float)
        ends: dict[str, int] = {}
        for r in results:
            for k, n in r["iterations"][-1].get("test", {}).get("terminations", {}).items():
                ends[k] = ends.get(k, 0) + n
        ex = expert_success(run.cfg, spec, args.expert_episodes)
        dist = [d for r in results if (d := test_distance(run, spec["label"], r["seed"])) is not None]
        curve = np.array([[it["test"]["success_rate"] for it in r["iterations"] if it.get("test")]
                          for r in results], float)
        rows.append({"label": spec["label"], "method": spec["method"], "variant": _variant(spec),
                     "seeds": len(results), "autonomous_mean": float(auto.mean()),
                     "autonomous_std": float(auto.std(ddof=1)) if len(auto) > 1 else 0.0,
                     "terminations": ends, "expert_success": ex["success"],
                     "expert_length": ex["mean_length"], "expert_actions": float(np.mean(
                         [r["expert_actions"] for r in results])),
                     "test_distance": float(np.median(dist)) if dist else float("nan"),
                     "curve": curve.mean(axis=0).tolist()})
    if not rows:
        raise ValueError(f"{run.path} has no finished results")
    lines = [f"| variant | {rows[0]['method']} robot-autonomous % | … after each iteration (mean over seeds) | "
             "its final test episodes ended | test-state distance from the data (cm) | "
             f"expert success % ({args.expert_episodes} episodes) | expert length (steps) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        ends = ", ".join(f"{k} {v}" for k, v in sorted(r["terminations"].items(), key=lambda kv: -kv[1]))
        curve = " ".join(f"{100 * c:.0f}" for c in r["curve"])
        lines.append(f"| {r['variant']} | {100 * r['autonomous_mean']:.1f} ± {100 * r['autonomous_std']:.1f} "
                     f"({r['seeds']} seeds) | {curve} | {ends} | {r['test_distance']:.2f} | "
                     f"{100 * r['expert_success']:.1f} | {r['expert_length']:.1f} |")
    table = "\n".join(lines) + "\n"
    md = Path(args.out).with_suffix(".md") if args.out else run.path / "figures" / "calibration.md"
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(table)
    print(table)
    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(rows)), 4))
    x = np.arange(len(rows))
    ax.errorbar(x, [100 * r["autonomous_mean"] for r in rows], yerr=[100 * r["autonomous_std"] for r in rows],
                fmt="o", capsize=3, label=f"{rows[0]['method']} robot-autonomous")
    ax.plot(x, [100 * r["expert_success"] for r in rows], "k^", label="expert")
    ax.axhspan(10, 40, color="tab:green", alpha=0.1, label="target band 10–40 %")
    ax.set_xticks(x, [r["variant"] for r in rows], rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("success %")
    ax.set_ylim(-5, 105)
    legend(ax, fontsize=7)
    ax.set_title(run.cfg["name"])
    path = save(fig, run, "calibration", args.out)
    for r in rows:
        r["path"] = str(path)
    return rows


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("--expert-episodes", type=int, default=200, help="expert episodes per variant")
    main(p.parse_args(sys.argv[1:]))
