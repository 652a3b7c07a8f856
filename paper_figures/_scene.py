"""Drawing robot tasks (no 2-D layout): the task's rendered scene and trajectories in two views of its position
coordinates (the registry row's ``pos_dims``)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from paper_figures._common import plt

__all__ = ["scene_image", "draw_scene", "position_views", "open_robot_run", "label_axes", "scatter_kw"]


def scene_image(task: str, *, width: int = 360, height: int = 270) -> np.ndarray:
    """The task's fixed camera at the nominal start (episode seed 0, no start noise), ``[H, W, 3]`` uint8. Raises
    a ``ValueError`` for a 2-D task (it has a layout to draw instead)."""
    from bdi_ppl.envs.registry import get_task

    spec = get_task(task)
    if spec.layout:
        raise ValueError(f"task {task!r} is a 2-D task: draw its layout, not a rendered scene")
    os.environ.setdefault("MUJOCO_GL", "egl")
    env = spec.make_env(render_mode="rgb_array", render_width=width, render_height=height)
    try:
        env.reset(seed=0, options={"noise": "none"})
        return np.asarray(env.render())
    finally:
        env.close()


def draw_scene(ax: plt.Axes, task: str) -> np.ndarray:
    """:func:`scene_image` on ``ax``, titled; returns the image."""
    img = scene_image(task)
    ax.imshow(img)
    ax.set_title(f"{task}: rendered scene (nominal start)", fontsize=8)
    ax.set_axis_off()
    return img


def position_views(task: str) -> tuple[list[int], list[tuple[int, int, str]]]:
    """The position dims of ``task``'s state and the two views to draw: ``(dims, [(i, j, title), ...])`` with
    ``i, j`` indices into ``dims`` (top view x–y, side view x–z; a 2-D position gets the x–y view only)."""
    from bdi_ppl.envs.registry import get_task

    dims = list(get_task(task).pos_dims)
    views = [(0, 1, "top view (pos. dims 0, 1)")]
    if len(dims) >= 3:
        views.append((0, 2, "side view (pos. dims 0, 2)"))
    return dims, views


def open_robot_run(run_folder: str, loop: str, figure: str) -> tuple[Any, str, list[int], list[tuple[int, int, str]]]:
    """``(RunFolder, task, dims, views)`` of a run folder of ``loop`` (:func:`position_views`); another loop's
    folder raises a ``ValueError`` naming ``figure``."""
    from paper_figures._common import RunFolder

    run = RunFolder(run_folder)
    if run.cfg["loop"] != loop:
        raise ValueError(f"run_folder {run.path} is a {run.cfg['loop']} study; {figure} needs a {loop} one")
    dims, views = position_views(run.cfg["task"])
    return run, run.cfg["task"], dims, views


def label_axes(ax: plt.Axes, task: str, i: int, j: int) -> None:
    from bdi_ppl.envs.registry import get_task

    spec = get_task(task)
    dims = spec.pos_dims
    ax.set_xlabel(f"state[{dims[i]}] ({spec.units})", fontsize=7)
    ax.set_ylabel(f"state[{dims[j]}] ({spec.units})", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_aspect("equal", adjustable="datalim")


def scatter_kw(**kw: Any) -> dict[str, Any]:
    return {"s": 4, "linewidths": 0, **kw}
