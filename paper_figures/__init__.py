"""One script per thesis figure; :func:`draw_all` draws every figure that applies to a run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["draw_all", "FIGURES", "ROBOT_FIGURES", "figure_names"]

#: figures per loop: module names in this package
FIGURES = {"disturbance": ["fig4_7", "fig4_5", "fig4_6"], "onpolicy": ["fig3_5", "fig3_3", "fig3_4"]}
#: figures per loop for robot tasks (no 2-D layout: a rendered scene)
ROBOT_FIGURES = {"disturbance": ["fig4_9"], "onpolicy": ["fig3_9"]}


def figure_names(cfg: dict) -> list[str]:
    """The figure modules :func:`draw_all` draws for a resolved config: its loop's, the robot ones for a task
    without a 2-D layout, and ``subjects`` for a study over simulated subjects."""
    from bdi_ppl.envs.registry import TASKS
    from paper_figures.subjects import subject_of

    names = list(FIGURES[cfg["loop"]])
    spec = TASKS.get(cfg["task"])
    if spec is not None and not spec.layout:
        names += ROBOT_FIGURES[cfg["loop"]]
    if cfg["runs"] and all(subject_of(cfg, run) is not None for run in cfg["runs"]):
        names.append("subjects")
    return names


def draw_all(run_folder: str | Path, out: str | Path | None = None) -> list[Path]:
    """Draw the figures of ``run_folder``'s loop into ``out`` (default ``RUN_FOLDER/figures``)."""
    import importlib

    from bdi_ppl.run_folder import read_run_config

    folder = Path(run_folder)
    cfg = read_run_config(folder)
    out_dir = Path(out) if out is not None else folder / "figures"
    paths = []
    for name in figure_names(cfg):
        mod = importlib.import_module(f"paper_figures.{name}")
        data = mod.main(argparse.Namespace(run_folder=str(folder), out=str(out_dir / f"{name}.png")))
        paths.append(Path(data["path"]))
    return paths
