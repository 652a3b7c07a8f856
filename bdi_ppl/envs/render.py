"""Drawing the 2-D tasks (matplotlib, Agg): layouts, trajectories by speed or by mode (Figures 3.3,
4.5, 4.6). Figures are built without pyplot (no global figure registry); every function returns the
Figure/Axes so callers can add to them.

>>> from bdi_ppl.envs.layouts import get_layout
>>> fig, ax = plot_layout(get_layout("aperture"))
>>> tuple(float(v) for v in ax.get_xlim())
(0.0, 24.0)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from bdi_ppl.data import Demonstrations  # noqa: E402
from bdi_ppl.envs.layouts import Layout  # noqa: E402

__all__ = ["new_figure", "plot_layout", "plot_path", "plot_agent", "plot_trajectories", "save_figure",
           "figure_to_rgb", "EXPERT_COLOR", "AUTO_COLOR"]

EXPERT_COLOR = "tab:red"  # Figure 3.3: red = expert mode
AUTO_COLOR = "tab:blue"  # blue = auto mode


def new_figure(ncols: int = 1, *, size: float = 4.0) -> tuple[Figure, list[Axes]]:
    """A pyplot-free Figure with ``ncols`` square-ish axes in a row."""
    fig = Figure(figsize=(size * ncols, size), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def plot_layout(layout: Layout, ax: Axes | None = None, *, title: str | None = None,
                show_start_noise: bool = True) -> tuple[Figure, Axes]:
    """Walls (grey), task bounds, apertures (light), start (black ×, with the train start-noise
    square) and goal region (red circle). Axes are in cm."""
    if not isinstance(layout, Layout):
        raise TypeError(f"layout must be a Layout; got {type(layout).__name__}")
    if ax is None:
        fig, (ax,) = new_figure()
    fig = ax.figure
    b = layout.bounds
    ax.add_patch(Rectangle((b.xmin, b.ymin), *b.size, fill=False, edgecolor="black", linewidth=1.2))
    for w in layout.walls:
        ax.add_patch(Rectangle((w.xmin, w.ymin), *w.size, facecolor="0.55", edgecolor="0.35", linewidth=0.5))
    for a in layout.apertures:
        ax.add_patch(Rectangle((a.box.xmin, a.box.ymin), *a.box.size, facecolor="gold", alpha=0.25,
                               edgecolor="none"))
    n = layout.train_noise
    if show_start_noise and n > 0:
        sx, sy = layout.start
        ax.add_patch(Rectangle((sx - n, sy - n), 2 * n, 2 * n, fill=False, edgecolor="black",
                               linestyle=":", linewidth=0.8))
    ax.plot(*layout.start, marker="x", color="black", markersize=8, mew=2, linestyle="none", label="start")
    ax.add_patch(Circle(layout.goal, layout.goal_radius, facecolor="tab:red", alpha=0.35, edgecolor="tab:red"))
    ax.set_xlim(b.xmin, b.xmax)
    ax.set_ylim(b.ymin, b.ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_title(title if title is not None else layout.name, fontsize=10)
    return fig, ax


def plot_agent(ax: Axes, layout: Layout, position: Sequence[float], **kw: Any) -> Any:
    """Draw the agent's footprint (disc or rectangle) centred at ``position`` (cm)."""
    style = {"facecolor": "none", "edgecolor": "black", "linewidth": 0.8, **kw}
    if layout.agent_shape == "disc":
        patch = Circle(tuple(position), layout.radius, **style)
    else:
        hx, hy = layout.half_extents
        patch = Rectangle((position[0] - hx, position[1] - hy), 2 * hx, 2 * hy, **style)
    ax.add_patch(patch)
    return patch


def plot_path(ax: Axes, positions: np.ndarray, **kw: Any) -> Any:
    """A plain polyline through ``positions [T, 2]`` (cm)."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"positions must be [T, 2]; got shape {p.shape}")
    (line,) = ax.plot(p[:, 0], p[:, 1], **{"linewidth": 1.0, **kw})
    return line


def _episodes(trajs: Demonstrations | Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(states, next_states, expert_mode) per episode."""
    if isinstance(trajs, Demonstrations):
        out = []
        for e in np.unique(trajs.episode):
            m = trajs.episode == e
            out.append((trajs.states[m, :2], trajs.next_states[m, :2], trajs.expert_mode[m]))
        return out
    out = []
    for i, t in enumerate(trajs):
        p = np.asarray(t, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] < 2:
            raise ValueError(f"trajs[{i}] must be a [T >= 2, 2] position array; got shape {p.shape}")
        out.append((p[:-1, :2], p[1:, :2], np.ones(len(p) - 1, bool)))
    return out


def plot_trajectories(layout: Layout, trajs: Demonstrations | Sequence[np.ndarray], *, color_by: str = "speed",
                      ax: Axes | None = None, cmap: str = "viridis", vmax: float | None = None,
                      colorbar: bool = True, linewidth: float = 1.5, title: str | None = None,
                      draw_layout: bool = True) -> tuple[Figure, Axes]:
    """Trajectories over the layout.

    :param trajs: a :class:`Demonstrations` (one path per episode id) or a list of ``[T, 2]``
        position arrays.
    :param color_by: ``"speed"`` — segments coloured by step length ``||s_{t+1} − s_t||`` (cm/step)
        with a colour bar; ``"mode"`` — states as circles, red in expert mode, blue in auto mode
        (Figure 3.3).
    """
    if color_by not in ("speed", "mode"):
        raise ValueError(f"color_by must be 'speed' or 'mode'; got {color_by!r}")
    eps = _episodes(trajs)
    if ax is None:
        fig, (ax,) = new_figure()
    fig = ax.figure
    if draw_layout:
        plot_layout(layout, ax, title=title)
    elif title is not None:
        ax.set_title(title)
    if color_by == "speed":
        segs = [np.stack([s, ns], axis=1) for s, ns, _ in eps]
        segs_all = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
        step = np.linalg.norm(segs_all[:, 1] - segs_all[:, 0], axis=1)
        top = vmax if vmax is not None else (float(step.max()) if step.size else 1.0)
        lc = LineCollection(segs_all, cmap=cmap, linewidths=linewidth)
        lc.set_array(step)
        lc.set_clim(0.0, top if top > 0 else 1.0)
        ax.add_collection(lc)
        if colorbar:
            fig.colorbar(lc, ax=ax, shrink=0.8, label="speed ||Δs|| (cm/step)")
    else:
        for s, ns, mode in eps:
            plot_path(ax, np.vstack([s, ns[-1:]]), color="0.6", linewidth=0.6)
            for flag, col in ((True, EXPERT_COLOR), (False, AUTO_COLOR)):
                m = mode == flag
                if m.any():
                    ax.scatter(s[m, 0], s[m, 1], s=9, facecolors="none", edgecolors=col, linewidths=0.7)
        ax.scatter([], [], s=9, facecolors="none", edgecolors=EXPERT_COLOR, label="expert mode")
        ax.scatter([], [], s=9, facecolors="none", edgecolors=AUTO_COLOR, label="auto mode")
        ax.legend(loc="lower left", fontsize=7)
    return fig, ax


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG (parent folders are created); returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        path = path.with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def figure_to_rgb(fig: Figure) -> np.ndarray:
    """Rasterise ``fig`` to an ``[H, W, 3]`` uint8 array."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
