"""Why BC succeeds on the chapter-3 UR5e tasks (issue 14), measured from a BC run folder, and the expert's own
success per task variant.

    python benchmarks/probes/ch3_bc_test_states.py runs/cal_ring                      # per (variant, subject) row
    python benchmarks/probes/ch3_bc_test_states.py --expert ur5e_ring_threading --episodes 100 \\
        --task-option clearance=0.001 --subjects subject_a subject_b subject_c subject_d

Per result of a run folder (its ``iter0_demos.npz``, ``iter*_episodes.npz`` and ``test_trajectories.npz``: run
the study with ``loop_config.keep_test_trajectories`` = its test episodes): the largest distance (cm) from a kept
test tcp position to the nearest demonstrated one (median and max over the test episodes), the minimum clearance
(mm) to the obstacles along each initial demonstration and along each test episode (shaft reach: the gripper
boxes to the blocks and the table; ring threading: the ring to the pegs, at the run's ring ``clearance``), and
the test episodes' mean / max length. ``--expert``: ``--episodes`` unperturbed episodes per subject of the
task's expert (generator ``default_rng(1)``, episode seeds from ``default_rng(0)``, test start noise); starts
the env rejects as in collision are skipped and counted (``ur5e_ring_threading``'s start box has a corner where
the palm touches the neighbouring peg).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from bdi_ppl.data import Demonstrations
from bdi_ppl.run_folder import result_path
from paper_figures._common import npz_list


def _clearance_fn(task: str, options: dict):
    if task.startswith("ur5e_shaft_reach"):
        from bdi_ppl.envs.arm.shaft_scene import gripper_clearance
        return lambda s: gripper_clearance(s[:, 6:9])
    from bdi_ppl.envs.arm.ring_scene import PEG_RADIUS, RING_INNER, RING_OFFSET, ring_clearance
    inner = PEG_RADIUS + options.get("clearance", RING_INNER - PEG_RADIUS)
    return lambda s: ring_clearance(s[:, 6:9] + RING_OFFSET, inner=inner)


def run_rows(folder: Path) -> list[str]:
    cfg = json.loads((folder / "config.json").read_text())
    rows = ["| run | max test distance from the data, cm (median / max) | min clearance, mm: demos (min..max) | "
            "tests (median / min) | test length (mean / max) | final BC success |", "|---|---|---|---|---|---|"]
    for spec in cfg["runs"]:
        over = spec.get("overrides", {})
        res = result_path(folder, spec["label"], 0).parent
        for sub in sorted(res.glob("seed*")):
            if not sub.is_dir() or not (sub / "test_trajectories.npz").exists():
                continue
            clr = _clearance_fn(cfg["task"], over.get("task_options", {}))
            init = Demonstrations.load(sub / "iter0_demos.npz")
            states = [init.states]
            for p in sub.glob("iter*_episodes.npz"):
                d = Demonstrations.load(p)
                states.append(d.states[d.expert_mode])
            tree = cKDTree(np.vstack(states)[:, 6:9])
            tests = npz_list(sub / "test_trajectories.npz")
            dmax = [100 * tree.query(t[:, 6:9])[0].max() for t in tests]
            dmin = [1000 * clr(init.states[init.episode == e]).min() for e in np.unique(init.episode)]
            tmin = [1000 * clr(t).min() for t in tests]
            lens = [len(t) for t in tests]
            r = json.loads(sub.with_suffix(".json").read_text())
            rows.append(f"| {spec['label']} {sub.name} | {np.median(dmax):.2f} / {np.max(dmax):.2f} | "
                        f"{np.min(dmin):.2f}..{np.max(dmin):.2f} | {np.median(tmin):.2f} / {np.min(tmin):.2f} | "
                        f"{np.mean(lens):.0f} / {np.max(lens)} | {100 * r['autonomous_success']:.1f} % |")
    return rows


def expert_rows(task: str, episodes: int, options: dict, subjects: list[str]) -> list[str]:
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import run_episode

    rows = [f"| {task} {options} subject | expert success | mean / max length | starts skipped |", "|---|---|---|---|"]
    for subject in subjects:
        env = make_task(task, **options)
        ex = make_expert(env, np.random.default_rng(1), subject=subject)
        rng, ok, lens, skipped = np.random.default_rng(0), [], [], 0
        while len(ok) < episodes:
            try:
                d, _ = run_episode(env, ex, seed=int(rng.integers(0, 2**31 - 1)), noise="test")
            except ValueError:
                skipped += 1
                continue
            ok.append(bool(d.success.all()))
            lens.append(d.num_transitions)
        rows.append(f"| {subject} | {100 * np.mean(ok):.1f} % | {np.mean(lens):.1f} / {np.max(lens)} | {skipped} |")
    return rows


def main(argv: list[str]) -> list[str]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_folder", nargs="?")
    p.add_argument("--expert", metavar="TASK")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--task-option", action="append", default=[], metavar="NAME=FLOAT")
    p.add_argument("--subjects", nargs="+", default=["subject_a", "subject_b", "subject_c", "subject_d"])
    a = p.parse_args(argv)
    if (a.run_folder is None) == (a.expert is None):
        p.error("give a run folder or --expert TASK")
    if a.expert:
        opts = {k: float(v) for k, v in (o.split("=", 1) for o in a.task_option)}
        rows = expert_rows(a.expert, a.episodes, opts, a.subjects)
    else:
        rows = run_rows(Path(a.run_folder))
    print("\n".join(rows))
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
