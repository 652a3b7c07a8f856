"""Run methods × seeds on a task from a config into a run folder (CleanRL/robomimic style).

A run folder holds ``config.json`` (the resolved config), ``meta.json`` (package version, git commit,
seeds, library versions), ``results/<label>/seed<k>.json`` (per-(method, seed) metrics, written as each
finishes — a rerun skips what is done, so an interrupted study resumes), ``results/<label>/seed<k>/``
(arrays the figures need) and ``summary.md`` (the table that is also printed).

>>> # bdi-ppl run experiments/ch4_wall_wide.toml --quick      (shell)
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

import bdi_ppl
from bdi_ppl.config import load_config
from bdi_ppl.methods import get_method

__all__ = ["run_study", "run_one", "result_path", "load_results"]


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", label)


def result_path(folder: Path, label: str, seed: int) -> Path:
    return folder / "results" / _slug(label) / f"seed{seed}.json"


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=float))
    os.replace(tmp, path)  # atomic: a result file is either complete or absent


def _meta(cfg: dict[str, Any]) -> dict[str, Any]:
    import gpytorch
    import numpy
    import pyro
    import torch

    return {"package_version": bdi_ppl.__version__, "git_commit": _git_commit(), "seeds": cfg["seeds"],
            "python": platform.python_version(), "torch": torch.__version__, "pyro": pyro.__version__,
            "gpytorch": gpytorch.__version__, "numpy": numpy.__version__,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def run_one(cfg: dict[str, Any], run: dict[str, Any], seed: int, artifact_dir: Path | None = None) -> dict:
    """One (method, seed) of a resolved config; returns its metrics (and saves artifacts if asked)."""
    from bdi_ppl.artifacts import ArtifactSaver
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.seeding import spawn

    env = make_task(cfg["task"], **cfg["task_options"])
    rng_expert, = spawn(seed, 1)
    expert = make_expert(env, rng_expert, **cfg["expert"])  # the env carries task_options overrides
    spec = get_method(cfg["loop"], run["method"])
    method = spec.build(run["hyperparameters"])
    saver = ArtifactSaver(artifact_dir, env, cfg["loop"]) if artifact_dir is not None else None
    start = time.perf_counter()
    if cfg["loop"] == "disturbance":
        from bdi_ppl.loops.disturbance import DisturbanceLoopConfig, run_disturbance_loop

        result = run_disturbance_loop(env, expert, method, DisturbanceLoopConfig(**cfg["loop_config"]), seed,
                                      callback=saver)
    else:
        from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig, run_onpolicy_loop

        result = run_onpolicy_loop(env, expert, method, OnPolicyLoopConfig(**cfg["loop_config"]), seed,
                                   callback=saver)
    metrics = result.to_dict()
    metrics.update(label=run["label"], method=run["method"], seed=seed,
                   hyperparameters=spec.resolve(run["hyperparameters"]), wall_seconds=time.perf_counter() - start)
    if saver is not None:
        saver.finish(result)
    env.close()
    return metrics


def load_results(folder: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The resolved config and every finished (method, seed) result of a run folder."""
    folder = Path(folder)
    cfg_path = folder / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{folder} is not a run folder (no config.json)")
    cfg = json.loads(cfg_path.read_text())
    results = []
    for run in cfg["runs"]:
        for seed in cfg["seeds"]:
            p = result_path(folder, run["label"], seed)
            if p.exists():
                results.append(json.loads(p.read_text()))
    return cfg, results


def run_study(
    config: str | Path,
    *,
    out: str | Path | None = None,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    quick: bool = False,
    overrides: Sequence[str] | None = None,
    progress: bool = True,
    print_table: bool = True,
) -> Path:
    """Run every (method, seed) of ``config`` not yet done in ``out``; print and save the table.

    :param config: a TOML study config (``experiments/*.toml``).
    :param out: the run folder (default ``runs/<name>`` or ``runs/<name>-quick``).
    :param methods: restrict to these labels. :param seeds: restrict to these seeds.
    :param overrides: ``KEY=VALUE`` config overrides (``loop_config.test_episodes=20``); they are part
        of the resolved config written to the run folder.
    :param progress: show a progress bar. :param print_table: print the summary table (it is always
        written to ``summary.md``).
    :returns: the run folder.
    """
    from bdi_ppl.config import parse_overrides
    from bdi_ppl.report import summary_table

    cfg = load_config(config, quick=quick, overrides=parse_overrides(list(overrides or [])))
    folder = Path(out) if out is not None else Path("runs") / (cfg["name"] + ("-quick" if quick else ""))
    folder.mkdir(parents=True, exist_ok=True)
    cfg_path = folder / "config.json"
    stored = json.loads(cfg_path.read_text()) if cfg_path.exists() else None
    comparable = json.loads(json.dumps(cfg, default=float))
    if stored is not None and stored != comparable:
        raise ValueError(f"out folder {folder} holds a different config; use another --out or delete it")
    if stored is None:
        _write_json(cfg_path, cfg)
        _write_json(folder / "meta.json", _meta(cfg))
    labels = [r["label"] for r in cfg["runs"]]
    for name in methods or []:
        if name not in labels:
            raise ValueError(f"methods: {name!r} is not in the config; known: {labels}")
    for s in seeds or []:
        if s not in cfg["seeds"]:
            raise ValueError(f"seeds: {s} is not in the config's seeds {cfg['seeds']}")
    todo = [(run, seed) for run in cfg["runs"] if not methods or run["label"] in methods
            for seed in cfg["seeds"] if not seeds or seed in seeds]
    bar = tqdm(todo, desc=cfg["name"], disable=not progress, unit="run")
    for run, seed in bar:
        path = result_path(folder, run["label"], seed)
        if path.exists():
            continue
        bar.set_postfix_str(f"{run['label']} seed {seed}")
        metrics = run_one(cfg, run, seed, artifact_dir=path.with_suffix(""))
        _write_json(path, metrics)
    table = summary_table(*load_results(folder))
    (folder / "summary.md").write_text(table + "\n")
    if print_table:
        print(table)
    return folder
