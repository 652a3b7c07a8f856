"""Shared helpers of the figure scripts: reading run folders, drawing layouts, saving PNGs."""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as _pyplot  # noqa: E402
import numpy as np  # noqa: E402


class _ConstrainedPyplot:
    """``matplotlib.pyplot`` for the figure scripts (``from paper_figures._common import plt``), whose new figures
    lay themselves out with the constrained engine, so titles, labels and legends never overlap a neighbour. Only the
    scripts' figures: importing ``paper_figures`` leaves matplotlib's global settings (``rcParams``) as they were, so
    figures drawn elsewhere in the same process (the package's own, a user's) keep their layout."""

    def __getattr__(self, name: str) -> Any:
        return getattr(_pyplot, name)

    @staticmethod
    def subplots(*args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("layout", "constrained")
        return _pyplot.subplots(*args, **kwargs)

    @staticmethod
    def figure(*args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("layout", "constrained")
        return _pyplot.figure(*args, **kwargs)


plt = _ConstrainedPyplot()

from bdi_ppl.study import load_results, result_path  # noqa: E402

__all__ = ["RunFolder", "parser", "save", "bootstrap_interval", "panel_letters", "per_seed_points",
           "draw_layout", "has_layout", "plt", "add_near_far_arguments", "far_distance",
           "near_label", "write_table", "legend"]


class RunFolder:
    """A run folder written by ``bdi-ppl run``: config, results grouped by label, artifact paths."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.cfg, results = load_results(self.path)
        self.by_label: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in results:
            self.by_label[r["label"]].append(r)
        self.labels = [r["label"] for r in self.cfg["runs"] if r["label"] in self.by_label]

    def artifact(self, label: str, seed: int, name: str) -> Path:
        return result_path(self.path, label, seed).with_suffix("") / name

    def first_seed_with(self, label: str, name: str) -> int | None:
        for r in sorted(self.by_label.get(label, []), key=lambda r: r["seed"]):
            if self.artifact(label, r["seed"], name).exists():
                return r["seed"]
        return None

    def find(self, *candidates: str) -> str | None:
        """The first label present among ``candidates`` (exact label or method name)."""
        for c in candidates:
            for label in self.labels:
                if label == c or self.by_label[label][0]["method"] == c:
                    return label
        return None


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("run_folder", help="a folder written by `bdi-ppl run`")
    p.add_argument("--out", default=None, help="output PNG (default: RUN_FOLDER/figures/<name>.png)")
    return p


def add_near_far_arguments(p: argparse.ArgumentParser, data: str = "demonstrated positions") -> None:
    """``--margin`` (near an aperture, 2-D tasks) and ``--far`` (from ``data``, the task's units) for a table
    script that judges states against the clearances and against the data (:func:`far_distance`)."""
    p.add_argument("--margin", type=float, default=1.0,
                   help="cm from an aperture box that counts as near it (2-D tasks; others use their near hook)")
    p.add_argument("--far", type=float, default=None,
                   help=f"distance from the {data} that counts as far, in the task's units (default 1 cm / 0.01 m)")


def near_label(task: str, margin: float) -> str:
    """What "near a clearance" means in a table's header for ``task`` (the :func:`near_fn` it is judged by)."""
    return f"≤ {margin:g} cm of an aperture" if has_layout(task) else "near a clearance (the task's near hook)"


def far_distance(args: argparse.Namespace, units: str) -> float:
    """``args.far``, or 1 cm on a task in cm and 0.01 m otherwise; a clear error unless positive and finite."""
    far = getattr(args, "far", None)
    far = (1.0 if units == "cm" else 0.01) if far is None else float(far)
    if not np.isfinite(far) or far <= 0:
        raise ValueError(f"far must be a positive distance in {units}; got {far!r}")
    return far


def write_table(run: RunFolder, name: str, lines: list[str], out: str | Path | None) -> str:
    """Join a markdown table's ``lines``, write it to ``out`` (default ``RUN_FOLDER/figures/<name>.md``), print
    it and return it."""
    table = "\n".join(lines) + "\n"
    path = Path(out) if out else run.path / "figures" / f"{name}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(table)
    print(table)
    return table


def legend(ax: plt.Axes, **kwargs: Any) -> None:
    """``ax.legend(**kwargs)`` if ``ax`` holds a labelled artist; a panel whose methods are not in the run folder
    (or saved no arrays for it) has none, and gets no (empty) legend."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def bootstrap_interval(values: Any, axis: int = 0, level: float = 0.95, num: int = 2000,
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The percentile bootstrap interval of the mean of ``values`` along ``axis`` (NaNs dropped per column).

    Resampled means lie within the data's range, so an interval of success rates never leaves [0, 1] (a mean ± std
    does, e.g. 90 ± 25 % on a bimodal set of seeds). Seeded: a figure redraws identically.

    >>> lo, hi = bootstrap_interval([[1.0], [1.0], [0.0], [1.0]])
    >>> bool(0.0 <= lo[0] <= 0.75 <= hi[0] <= 1.0)
    True
    """
    v = np.moveaxis(np.asarray(values, float), axis, 0)
    if v.ndim == 1:
        v = v[:, None]
    rng = np.random.default_rng(seed)
    lo, hi = np.full(v.shape[1:], np.nan), np.full(v.shape[1:], np.nan)
    for j in np.ndindex(v.shape[1:]):
        col = v[(slice(None), *j)]
        col = col[np.isfinite(col)]
        if col.size:
            means = col[rng.integers(0, col.size, (num, col.size))].mean(1)
            lo[j], hi[j] = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return lo, hi


def per_seed_points(ax: plt.Axes, x: Any, values: Any, **kwargs: Any) -> None:
    """Each seed's value as a small grey point at ``x`` (values ``[seeds, len(x)]``), behind the mean."""
    v = np.asarray(values, float)
    for row in np.atleast_2d(v):
        ax.scatter(x, row, s=6, color=kwargs.get("color", "0.6"), alpha=0.5, zorder=1, linewidths=0)


def panel_letters(axes: Any, start: str = "a") -> None:
    """Label panels (a), (b), ... in their top-left corners, as the thesis's figures do."""
    for i, ax in enumerate(np.ravel(axes)):
        ax.text(-0.02, 1.02, f"({chr(ord(start) + i)})", transform=ax.transAxes, ha="right", va="bottom",
                fontweight="bold", fontsize=10)


def save(fig: plt.Figure, run: RunFolder, name: str, out: str | Path | None) -> Path:
    path = Path(out) if out is not None else run.path / "figures" / f"{name}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def has_layout(task: str) -> bool:
    """Whether ``task`` is a 2-D task with a layout to draw (the registry row's ``layout``)."""
    from bdi_ppl.envs.registry import TASKS

    return task in TASKS and TASKS[task].layout


def draw_layout(ax: plt.Axes, task: str) -> bool:
    """The task's walls, apertures, start and goal (:func:`bdi_ppl.envs.render.plot_layout`). A task with no
    2-D layout (metaworld, the UR5e tasks) gets a note on the axes instead (what is drawn there are the
    first two state coordinates); returns whether a layout was drawn."""
    from bdi_ppl.envs import get_layout
    from bdi_ppl.envs.render import plot_layout

    if not has_layout(task):
        ax.text(0.02, 0.02, f"{task}: no 2-D layout; axes are state dims 0, 1", transform=ax.transAxes,
                fontsize=7, color="0.35")
        return False
    plot_layout(get_layout(task), ax, title=ax.get_title() or None)
    return True


def npz_list(path: Path) -> list[np.ndarray]:
    """Arrays saved positionally by ``np.savez(path, *arrays)``, in order."""
    with np.load(path) as z:
        return [z[f"arr_{i}"] for i in range(len(z.files))]


def near_fn(task: str, margin: float = 1.0):
    """``states [N, Q] -> bool [N]``: near a clearance — within ``margin`` cm of an aperture on a 2-D task, the
    registry's ``near`` hook on another task — or None for a task with neither."""
    from bdi_ppl.envs import get_layout
    from bdi_ppl.envs.registry import TASKS, near_clearance

    spec = TASKS.get(task)
    if spec is not None and spec.layout:
        layout = get_layout(task)
        return lambda states: layout.near_aperture(np.asarray(states)[:, :2], margin=margin)
    if spec is not None and spec.near is not None:
        return lambda states: near_clearance(task, states)
    return None


def injected_demos(run: RunFolder, label: str):
    """``(states [n, Q], injected variance [n, D])`` of every demonstration batch of ``label`` (all seeds) that
    was collected under an injected disturbance (iterations k > 1)."""
    from bdi_ppl.data import Demonstrations

    for r in run.by_label[label]:
        folder = run.artifact(label, r["seed"], "")
        for v in sorted(folder.glob("iter*_injected_variance.npy")):
            k = int(v.stem[4:].split("_")[0])
            demos = folder / f"iter{k}_demos.npz"
            if k > 1 and demos.exists():
                yield Demonstrations.load(demos).states, np.load(v)
