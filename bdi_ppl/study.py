"""Run methods × seeds on a task from a config into a run folder (CleanRL/robomimic style).

A run folder holds ``config.json`` (the resolved config), ``meta.json`` (package version, git commit,
seeds, library versions), ``results/<label>/seed<k>.json`` (per-(method, seed) metrics, written as each
finishes — a rerun skips what is done, so an interrupted study resumes), ``results/<label>/seed<k>/``
(arrays the figures need) and ``summary.md`` (the table that is also printed); the layout, failures and
running markers are in :mod:`bdi_ppl.run_folder`. Pairs run in this process, a local process pool or on
Ray (:mod:`bdi_ppl.executors`); the driver alone writes the folder.

>>> # bdi-ppl run experiments/ch4_wall_wide.toml --quick      (shell)
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

import bdi_ppl
from bdi_ppl.config import load_config
from bdi_ppl.methods import ADDED_LATER, get_method
from bdi_ppl.pair import git_commit as _git_commit
from bdi_ppl.pair import run_one
from bdi_ppl.run_folder import clear_marker, read_result, record_outcome, result_path, write_json

__all__ = ["run_study", "plan_study", "prepare_study", "create_run_folder", "execute_plan", "execute_plans",
           "summarise", "StudyPlan", "run_one", "result_path", "load_results"]


def _meta(cfg: dict[str, Any]) -> dict[str, Any]:
    import gpytorch
    import numpy
    import pyro
    import torch

    return {"package_version": bdi_ppl.__version__, "git_commit": _git_commit(), "seeds": cfg["seeds"],
            "python": platform.python_version(), "torch": torch.__version__, "pyro": pyro.__version__,
            "gpytorch": gpytorch.__version__, "numpy": numpy.__version__,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def load_results(folder: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The resolved config and every finished (method, seed) result of a run folder."""
    from bdi_ppl.run_folder import read_run_config

    folder = Path(folder)
    cfg = read_run_config(folder)
    results = []
    for run in cfg["runs"]:
        for seed in cfg["seeds"]:
            p = result_path(folder, run["label"], seed)
            if p.exists():
                results.append(read_result(p))
    return cfg, results


@dataclass
class StudyPlan:
    """A resolved config, its run folder and the pairs still to run (:func:`plan_study`); ``done``: the pairs
    already finished there, ``new``: the folder holds no config yet (:func:`create_run_folder` writes it)."""

    cfg: dict[str, Any]
    folder: Path
    todo: list[tuple[dict[str, Any], int]]
    done: set[tuple[str, int]] = field(default_factory=set)
    new: bool = False


def _selects(name: str, label: str) -> bool:
    """Whether ``--methods name`` picks the run ``label``: its exact label, or every sweep point of a method
    (``"DART"`` picks ``"DART noise_scale=0.1"``, ``"DART noise_scale=0.2"``, ...)."""
    return label == name or label.startswith(name + " ")


def _check_registry_unchanged(cfg: dict[str, Any], folder: Path) -> None:
    """A run folder stores the study config, not the registry's defaults: before resuming, every run with a
    finished pair must still resolve to the hyperparameters that pair recorded, or the folder would mix two
    versions of a method. Raises ``ValueError`` naming the run and the keys that changed."""
    for run in cfg["runs"]:
        done = [result_path(folder, run["label"], s) for s in cfg["seeds"]]
        done = [p for p in done if p.exists()]
        if not done:
            continue
        recorded = read_result(done[0]).get("hyperparameters")
        spec = get_method(cfg["loop"], run["method"])
        now = json.loads(json.dumps(spec.resolve(run["hyperparameters"]), default=float))
        if recorded is not None:  # a key the registry gained later ran at its behaviour-keeping value
            recorded = {**{k: v for k, v in ADDED_LATER.items() if k in now}, **recorded}
        if recorded is not None and recorded != now:
            keys = sorted(k for k in set(recorded) | set(now) if recorded.get(k) != now.get(k))
            raise ValueError(f"out folder {folder}: run {run['label']!r} was run with other registry "
                             f"hyperparameters (changed: {keys}); use another --out or delete it")


def prepare_study(
    config: str | Path,
    *,
    out: str | Path | None = None,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    quick: bool = False,
    overrides: Sequence[str] | None = None,
    out_dir: str | Path = "runs",
) -> StudyPlan:
    """:func:`plan_study` without writing anything: resolve ``config``, check every value it will use
    (:func:`bdi_ppl.study_checks.check_study_values`), check the run folder, list the pairs not yet done.
    :func:`create_run_folder` then creates the folder. Arguments and errors as :func:`plan_study`."""
    from bdi_ppl.config import parse_overrides
    from bdi_ppl.run_folder import read_json
    from bdi_ppl.study_checks import check_study_values

    cfg = load_config(config, quick=quick, overrides=parse_overrides(list(overrides or [])))
    folder = Path(out) if out is not None else Path(out_dir) / (cfg["name"] + ("-quick" if quick else ""))
    labels = [r["label"] for r in cfg["runs"]]
    for name in methods or []:
        if not any(_selects(name, label) for label in labels):
            raise ValueError(f"methods: {name!r} is not in the config; known: {labels}")
    for s in seeds or []:
        if s not in cfg["seeds"]:
            raise ValueError(f"seeds: {s} is not in the config's seeds {cfg['seeds']}")
    check_study_values(cfg)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"out folder {folder} is a file, not a folder; use another --out")
    cfg_path = folder / "config.json"
    stored = read_json(cfg_path, "a run folder's config.json") if cfg_path.exists() else None
    comparable = json.loads(json.dumps(cfg, default=float))
    if stored is not None and stored != comparable:
        raise ValueError(f"out folder {folder} holds a different config; use another --out or delete it")
    _check_registry_unchanged(cfg, folder)
    done = {(run["label"], seed) for run in cfg["runs"] for seed in cfg["seeds"]
            if result_path(folder, run["label"], seed).exists()}
    todo = [(run, seed) for run in cfg["runs"] if not methods or any(_selects(m, run["label"]) for m in methods)
            for seed in cfg["seeds"] if not seeds or seed in seeds if (run["label"], seed) not in done]
    return StudyPlan(cfg, folder, todo, done, new=stored is None)


def create_run_folder(plan: StudyPlan) -> StudyPlan:
    """Create the run folder of a :func:`prepare_study` plan (``config.json`` and ``meta.json`` if it is new) and
    clear the running markers of its finished pairs; returns ``plan``."""
    plan.folder.mkdir(parents=True, exist_ok=True)
    if plan.new:
        write_json(plan.folder / "config.json", plan.cfg)
        write_json(plan.folder / "meta.json", _meta(plan.cfg))
        plan.new = False
    for label, seed in plan.done:  # a driver killed between a pair's result and clearing its marker leaves the marker
        clear_marker(plan.folder, label, seed)
    return plan


def plan_study(
    config: str | Path,
    *,
    out: str | Path | None = None,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    quick: bool = False,
    overrides: Sequence[str] | None = None,
    out_dir: str | Path = "runs",
) -> StudyPlan:
    """Resolve ``config``, create or check the run folder, and list the pairs not yet done.

    Every user error (a missing config, malformed TOML, an unknown key, method or seed, a value that its method,
    loop, task or expert refuses, a folder that holds another config) is raised here, before anything is written
    or any work starts (:func:`prepare_study`, then :func:`create_run_folder`). Arguments as :func:`run_study`;
    ``out_dir`` is the parent of the default folder ``<name>`` or ``<name>-quick`` when ``out`` is not given.
    """
    return create_run_folder(prepare_study(config, out=out, methods=methods, seeds=seeds, quick=quick,
                                           overrides=overrides, out_dir=out_dir))


def execute_plan(plan: StudyPlan, *, workers: int = 1, backend: str = "process", address: str | None = None,
                 progress: bool = True) -> list[dict[str, Any]]:
    """Run the plan's pairs on a backend (:mod:`bdi_ppl.executors`), recording each outcome as it
    arrives; returns the failed outcomes. Ctrl-C leaves finished results in place (rerun to resume)."""
    return execute_plans([plan], workers=workers, backend=backend, address=address, progress=progress)[0]


def check_distinct_folders(plans: Sequence[StudyPlan]) -> None:
    """:raises ValueError: two plans write the same run folder (a suite's configs share a ``name``)."""
    folders = [p.folder.resolve() for p in plans]
    dup = sorted({str(f) for f in folders if folders.count(f) > 1})
    if dup:
        raise ValueError(f"config: two configs write the same run folder {dup}; give them different names")


def execute_plans(plans: Sequence[StudyPlan], *, workers: int = 1, backend: str = "process",
                  address: str | None = None, progress: bool = True) -> list[list[dict[str, Any]]]:
    """Run the pairs of several studies through **one** backend (a suite: ``bdi-ppl run A.toml B.toml …``),
    in plan order, each outcome recorded in its own run folder as it arrives, so every core stays busy
    until the last pair of the last study; returns each plan's failed outcomes. A pair's numbers do not
    depend on which studies share the pool (each pair is seeded by its own seed and runs single-threaded).
    Ctrl-C leaves finished results in place (rerun to resume).

    :raises ValueError: two plans write the same run folder."""
    from bdi_ppl.executors import make_backend, run_pairs

    check_distinct_folders(plans)
    failures: list[list[dict[str, Any]]] = [[] for _ in plans]
    jobs = [(plan.folder, plan.cfg, run, seed) for plan in plans for run, seed in plan.todo]
    if not jobs:
        return failures
    runner = make_backend(workers, backend, address)
    for plan in plans:
        write_json(plan.folder / "runner.json", {"backend": runner.name, "workers": runner.capacity,
                                                 "address": address, "started": time.time(), "pid": os.getpid(),
                                                 "pairs": len(plan.todo),
                                                 "todo": [[run["label"], seed] for run, seed in plan.todo]})
    index = {plan.folder: k for k, plan in enumerate(plans)}
    desc = plans[0].cfg["name"] if len(plans) == 1 else f"{len(plans)} studies"
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress, unit="pair")

    def on_outcome(job, outcome: dict[str, Any]) -> None:
        folder = job[0]
        record_outcome(folder, outcome)
        name = "" if len(plans) == 1 else f"{plans[index[folder]].cfg['name']}: "
        if not outcome["ok"]:
            failures[index[folder]].append(outcome)
            tqdm.write(f"failed: {name}{outcome['label']} seed {outcome['seed']}: "
                       f"{outcome['traceback'].strip().splitlines()[-1]}")
        n_failed = sum(map(len, failures))
        bar.set_postfix_str(f"{name}{outcome['label']} seed {outcome['seed']}"
                            + (f", {n_failed} failed" if n_failed else ""))
        bar.update()

    try:
        run_pairs(runner, jobs, on_outcome)
    finally:
        bar.close()
        for folder, _, run, seed in jobs:  # pairs cut short by Ctrl-C are not running any more
            if not result_path(folder, run["label"], seed).exists():
                clear_marker(folder, run["label"], seed)
    return failures


def run_study(
    config: str | Path,
    *,
    out: str | Path | None = None,
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    quick: bool = False,
    overrides: Sequence[str] | None = None,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    progress: bool = True,
    print_table: bool = True,
) -> Path:
    """Run every (method, seed) of ``config`` not yet done in ``out``; print and save the table.

    :param config: a TOML study config (``experiments/*.toml``).
    :param out: the run folder (default ``runs/<name>`` or ``runs/<name>-quick``).
    :param methods: restrict to these labels. :param seeds: restrict to these seeds.
    :param overrides: ``KEY=VALUE`` config overrides (``loop_config.test_episodes=20``); they are part
        of the resolved config written to the run folder.
    :param workers: pairs run at once (1: one after another in this process).
    :param backend: ``"process"`` (a local pool) or ``"ray"`` (see :mod:`bdi_ppl.executors`).
    :param address: a Ray cluster's address (``"auto"``); ``None`` starts a local instance.
    :param progress: show a progress bar. :param print_table: print the summary table (it is always
        written to ``summary.md``).
    :returns: the run folder. A pair that raises is recorded as failed (``bdi-ppl status``) and does
        not stop the others.
    """
    plan = plan_study(config, out=out, methods=methods, seeds=seeds, quick=quick, overrides=overrides)
    failures = execute_plan(plan, workers=workers, backend=backend, address=address, progress=progress)
    summarise(plan, failures, print_table=print_table)
    return plan.folder


def summarise(plan: StudyPlan, failures: list[dict[str, Any]], *, print_table: bool = True) -> str:
    """Write (and print) the run folder's summary table, naming any failed pairs."""
    from bdi_ppl.report import summary_table

    table = summary_table(*load_results(plan.folder))
    if failures:
        table += "\n\nfailed pairs (tracebacks: `bdi-ppl status`): " + ", ".join(
            f"{f['label']} seed {f['seed']}" for f in failures)
    (plan.folder / "summary.md").write_text(table + "\n")
    if print_table:
        print(table)
    return table
