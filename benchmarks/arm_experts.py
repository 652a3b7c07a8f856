"""The UR5e tasks' scripted experts, measured: success over seeded episodes, episode length, the speed ratio
near clearance, and success under constant injected disturbances (the table ``make demo`` prints for the 2-D
tasks).

    nice -n 10 .venv/bin/python benchmarks/arm_experts.py                  # 100 episodes per task and level
    .venv/bin/python benchmarks/arm_experts.py --episodes 20 --tasks ur5e_shaft_reach ur5e_table_sweep:test

Per task (a registry name): ``episodes`` episodes of ``make_expert(env, default_rng(0))`` (its default route
choice) with episode seeds drawn from ``default_rng(1)`` (``bdi_ppl.envs.rollout.collect``), train start
noise; ``task:test`` runs the task's ``"test"`` noise mode instead (``ur5e_table_sweep:test``: the test
friction). The speed ratio is :func:`bdi_ppl.envs.metrics.task_speed_ratio` (mean step length of the
state's position coordinates where the task's ``near`` hook holds — shaft reach: the gripper within 3 cm of a
block or the table; table sweep: the tool within 3 cm of a gear; ring threading: the ring within 2 cm of a
peg; shaft insertion: the shaft tip within 3 cm of a hole mouth or in a hole — over the mean elsewhere).
Disturbance: the expert's actions are executed with ``ε ~ N(0, std² I)`` (one std per action dimension) added
(``DisturbanceInjection``, a constant level), ``std`` in the action's units: m/s for the UR5e tasks (0.01 m/s =
0.5 mm per 20 Hz step), metaworld's action units for ``assembly`` / ``peg_insert_side`` (1 = 1 cm per step, so
0.05 = 0.5 mm per step). Any registered task with a ``near`` hook can be named (``assembly``: the ring within 3 cm
of the peg's top).
``--subjects subject_a subject_b ...`` measures each task's expert as each simulated demonstrator
(:mod:`bdi_ppl.envs.subjects`; one row per task and subject, same seeds); ``--stds`` with no value skips the
disturbance columns:

    nice -n 10 .venv/bin/python benchmarks/arm_experts.py --stds --subjects subject_a subject_b subject_c subject_d \
        --tasks ur5e_shaft_reach ur5e_shaft_reach_ch3 ur5e_table_sweep ur5e_ring_threading ur5e_ring_threading_sim \
        ur5e_shaft_insertion --out benchmarks/results/arm_subjects.md

Prints a markdown table and, with ``--out``, writes it to a file.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

STDS = (0.01, 0.02, 0.05)  # m/s per action dimension
TASKS = ("ur5e_shaft_reach", "ur5e_shaft_reach_ch3", "ur5e_table_sweep", "ur5e_table_sweep:test", "ur5e_ring_threading",
         "ur5e_ring_threading_sim", "ur5e_shaft_insertion")


def measure(task: str, episodes: int, stds: tuple[float, ...], subject: str | None = None) -> list:
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.metrics import task_speed_ratio
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.envs.wrappers import DisturbanceInjection

    label = task
    task, _, noise = task.partition(":")
    noise = noise or "train"
    kw = {} if subject is None else {"subject": subject}
    env = make_task(task)
    expert = make_expert(env, np.random.default_rng(0), **kw)
    t0 = time.perf_counter()
    demos = collect(env, expert, episodes, np.random.default_rng(1), noise=noise)
    seconds = time.perf_counter() - t0
    lengths = [e["length"] for e in demos.metadata["episodes"]]
    terms = sorted({e["termination"] for e in demos.metadata["episodes"]})
    row = [label] + ([] if subject is None else [subject, expert.config.noise_scale])
    row += [episodes, f"{int(demos.success.sum())}/{episodes}", f"{np.mean(lengths):.1f}", max(lengths),
            f"{task_speed_ratio(demos, task):.3f}", ", ".join(terms)]
    for std in stds:
        noisy = DisturbanceInjection(make_task(task), std**2, np.random.default_rng(2))
        d = collect(noisy, make_expert(noisy, np.random.default_rng(0), **kw), episodes, np.random.default_rng(1),
                    noise=noise)
        row.append(f"{int(d.success.sum())}/{episodes}")
    row.append(f"{seconds:.1f}")
    return row


def main(argv: list[str] | None = None) -> str:
    from bdi_ppl.demo import markdown_table

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--stds", nargs="*", type=float, default=list(STDS), help="disturbance stds (m/s); none: skip")
    p.add_argument("--subjects", nargs="*", default=None, help="simulated demonstrators (bdi_ppl.envs.subjects)")
    p.add_argument("--out", default=None, help="also write the table to this file")
    args = p.parse_args(argv)
    stds = tuple(args.stds)
    subjects = args.subjects or [None]
    header = ["task"] + (["subject", "κ"] if args.subjects else [])
    header += ["episodes", "success", "mean length", "max length", "speed ratio", "ends"]
    header += [f"success, std {s}" for s in stds] + ["s (clean episodes)"]
    table = markdown_table(header, [measure(t, args.episodes, stds, s) for t in args.tasks for s in subjects])
    print(table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")
    return table


if __name__ == "__main__":
    main()
