"""Which state columns the chapter-3 networks' input-scale floor touches: per registered task, the spread (std) of
every state column over the task expert's episodes, and the varying columns whose spread is below the floor
(``input_std_floor``, state units; README, "Chapter 3 on the simulated robot tasks", "With an input-scale floor").

    MUJOCO_GL=egl .venv/bin/python benchmarks/probes/state_spreads.py                # the chapter-3 tasks, 10 episodes
    .venv/bin/python benchmarks/probes/state_spreads.py --tasks ur5e_ring_threading_v1 --episodes 30 --floor 0.01

Episodes: ``bdi_ppl.envs.rollout.collect`` of ``make_expert(env, default_rng(0))`` with episode seeds from
``default_rng(1)``, train start noise. A column is constant (not scaled at all) below ``CONSTANT_STD`` = 1e-8.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

CH3_TASKS = ("aperture", "aperture_v1", "assembly", "assembly_v1", "ur5e_shaft_reach_ch3", "ur5e_shaft_reach_ch3_v1",
             "ur5e_ring_threading", "ur5e_ring_threading_v1", "ur5e_ring_threading_sim")


def spreads(task: str, episodes: int) -> np.ndarray:
    """The std of each state column over ``episodes`` expert episodes of ``task``."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.registry import make_expert
    from bdi_ppl.envs.rollout import collect

    env = make_task(task)
    return collect(env, make_expert(env, np.random.default_rng(0)), episodes, np.random.default_rng(1)).states.std(0)


def main(argv: list[str] | None = None) -> list[dict]:
    from bdi_ppl.models.nets import CONSTANT_STD, std_floor

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=list(CH3_TASKS))
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--floor", type=float, default=0.01, help="input_std_floor (state units)")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1; got {args.episodes}")
    floor = std_floor(args.floor)
    rows = []
    print(f"| task | state dim | columns below the floor {floor:g} (their spread) | smallest spread above it |")
    print("|---|---|---|---|")
    for task in args.tasks:
        sd = spreads(task, args.episodes)
        vary = sd >= CONSTANT_STD
        below = np.flatnonzero(vary & (sd < floor))
        above = sd[vary & (sd >= floor)]
        rows.append({"task": task, "below": below.tolist(), "spreads": sd[below].tolist(),
                     "next": float(above.min()) if above.size else None})
        cells = ", ".join(f"{i} ({sd[i]:.2g})" for i in below) or "none"
        nxt = f"{rows[-1]['next']:.3g}" if above.size else "—"
        print(f"| {task} | {sd.size} | {cells} | {nxt} |", flush=True)
    return rows


if __name__ == "__main__":
    main()
