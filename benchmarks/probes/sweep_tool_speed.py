"""The table-sweep expert's speed ratio measured on the tool itself (the tcp's step length where the registry's
``near`` hook holds — the tool within 3 cm of a gear — over the mean elsewhere), next to the state-based
:func:`bdi_ppl.envs.metrics.task_speed_ratio` that ``benchmarks/arm_experts.py`` reports (which counts a pushed
gear's two coordinates as still; docs/tasks/, ``ur5e_table_sweep``).

    nice -n 10 .venv/bin/python benchmarks/probes/sweep_tool_speed.py            # 100 episodes, train and test friction

Same episodes as ``benchmarks/arm_experts.py``: expert ``default_rng(0)``, episode seeds from ``default_rng(1)``.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


def tool_speed_ratio(episodes: int, noise: str) -> float:
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.registry import near_clearance

    env = make_task("ur5e_table_sweep")
    expert, seeds = make_expert(env, np.random.default_rng(0)), np.random.default_rng(1)
    near, far = [], []
    for _ in range(episodes):
        obs, _ = env.reset(seed=int(seeds.integers(0, 2**31 - 1)), options={"noise": noise})
        expert.reset(obs)
        term = trunc = False
        while not (term or trunc):
            p, is_near = env.tcp_position(), bool(near_clearance("ur5e_table_sweep", obs[None])[0])
            obs, _, term, trunc, _ = env.step(expert.act(obs))
            (near if is_near else far).append(float(np.linalg.norm(env.tcp_position() - p)))
    return float(np.mean(near) / np.mean(far))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=100)
    args = p.parse_args(argv)
    for noise in ("train", "test"):
        print(f"ur5e_table_sweep ({noise} friction), {args.episodes} episodes: tool speed ratio "
              f"{tool_speed_ratio(args.episodes, noise):.3f}")


if __name__ == "__main__":
    main()
