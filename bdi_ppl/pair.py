"""One (method, seed) pair of a study: build its task, expert and method from the resolved config, run the loop
(Algorithm 1/2 or 3/4), and return its metrics (:func:`run_one`). The study runner (:mod:`bdi_ppl.study`) plans the
pairs and the executors (:mod:`bdi_ppl.executors`) run them, in this process or in workers."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

from bdi_ppl.config import run_sections
from bdi_ppl.methods import get_method

__all__ = ["run_one", "git_commit"]


def git_commit() -> str | None:
    """The checkout's commit (``None`` outside a git checkout)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def run_one(cfg: dict[str, Any], run: dict[str, Any], seed: int, artifact_dir: Path | None = None) -> dict:
    """One (method, seed) of a resolved config; returns its metrics (and saves artifacts if asked)."""
    from bdi_ppl.artifacts import ArtifactSaver
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.seeding import spawn

    sections = run_sections(cfg, run)
    env = make_task(cfg["task"], **sections["task_options"])
    rng_expert, = spawn(seed, 1)
    expert = make_expert(env, rng_expert, **sections["expert"])  # the env carries task_options overrides
    spec = get_method(cfg["loop"], run["method"])
    method = spec.build(run["hyperparameters"])
    saver = ArtifactSaver(artifact_dir, env, cfg["loop"]) if artifact_dir is not None else None
    start, cpu_start = time.perf_counter(), time.process_time()
    if cfg["loop"] == "disturbance":
        from bdi_ppl.loops.disturbance import DisturbanceLoopConfig, run_disturbance_loop

        result = run_disturbance_loop(env, expert, method, DisturbanceLoopConfig(**sections["loop_config"]), seed,
                                      callback=saver)
    else:
        from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig, run_onpolicy_loop

        result = run_onpolicy_loop(env, expert, method, OnPolicyLoopConfig(**sections["loop_config"]), seed,
                                   callback=saver)
    metrics = result.to_dict()
    metrics.update(label=run["label"], method=run["method"], seed=seed,
                   hyperparameters=spec.resolve(run["hyperparameters"]), wall_seconds=time.perf_counter() - start,
                   cpu_seconds=time.process_time() - cpu_start,  # the pair's own work, whatever else shares the cores
                   git_commit=git_commit())  # the code this pair ran (a folder's pairs may span several commits)
    if saver is not None:
        saver.finish(result)
    env.close()
    return metrics
