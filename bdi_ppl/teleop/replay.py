"""``bdi-ppl replay FILE``: draw a recording (a ``.npz`` Demonstrations file or a Minari dataset) as a PNG —
the paths by mode (red: the person in control, blue: the robot; Figure 3.3's colours) beside the paths
coloured by speed, with a per-episode table on stdout.

A 2-D task's paths are drawn over its layout. A UR5e task's end-effector paths are drawn as projections:
x–y (top view) and, when the task moves in z, x–z (side view) by mode, and x–y by speed. The positions are
the state's registry ``pos_dims`` on the task's translation axes (m): for ``ur5e_shaft_reach`` the tcp
relative to shaft 0's grasp point ``tcp − G_0``, for the ring-threading tasks the tcp itself, for the table
sweep the tool relative to gear 0 (the axis labels say which)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bdi_ppl.data import Demonstrations

__all__ = ["load_recording", "draw_recording", "episode_table", "arm_positions"]


def load_recording(source: str | Path) -> Demonstrations:
    """A ``.npz`` written by :meth:`Demonstrations.save` (a teleop ``recording.npz``), or a Minari dataset
    (its folder, or its id under ``$MINARI_DATASETS_PATH``) written by :func:`~bdi_ppl.teleop.minari_io.to_minari`."""
    p = Path(source)
    if p.suffix == ".npz":
        return Demonstrations.load(p)
    if p.is_file():
        raise ValueError(f"FILE {source} is neither a .npz recording nor a Minari dataset folder")
    if p.is_dir() or "/" in str(source):
        from bdi_ppl.teleop.minari_io import from_minari

        try:
            return from_minari(source)
        except FileNotFoundError as e:
            raise FileNotFoundError(f"FILE {source}: no such recording (.npz) or Minari dataset") from e
    raise FileNotFoundError(f"FILE {source}: expected a .npz recording or a Minari dataset folder / id")


def episode_table(demos: Demonstrations) -> str:
    """One line per episode: length, success, share of steps in the person's control, termination, phase."""
    entries = demos.metadata.get("teleop", {}).get("episodes", [])
    rows = [f"{'episode':>7} {'steps':>6} {'success':>7} {'person':>7}  termination / phase"]
    for e in range(demos.num_episodes):
        m = demos.episode == e
        info = entries[e] if e < len(entries) else {}
        person = float(demos.expert_mode[m].mean()) if m.any() else float("nan")
        rows.append(f"{e:>7} {int(m.sum()):>6} {str(bool(demos.success[e])):>7} {person:>7.0%}  "
                    f"{info.get('termination')} / {info.get('phase', '')}")
    return "\n".join(rows)


def draw_recording(source: str | Path | Demonstrations, out: str | Path | None = None) -> Path:
    """Draw ``source`` to ``out`` (default: beside an ``.npz``, same name with ``.png``; for a dataset,
    ``replay.png`` in the working directory). Returns the PNG's path."""
    from bdi_ppl.envs.layouts import LAYOUTS, get_layout
    from bdi_ppl.envs.registry import TASKS
    from bdi_ppl.envs.render import new_figure, plot_trajectories, save_figure

    demos = source if isinstance(source, Demonstrations) else load_recording(source)
    task = demos.metadata.get("task")
    who = demos.metadata.get("demonstrator", "?")
    if task in LAYOUTS:
        layout = get_layout(task)
        fig, (a0, a1) = new_figure(2)
        plot_trajectories(layout, demos, color_by="mode", ax=a0, title=f"{task}: {who}, by mode")
        plot_trajectories(layout, demos, color_by="speed", ax=a1, title=f"{demos.num_episodes} episode(s), by speed")
    elif task in TASKS and task.startswith("ur5e_"):
        fig = _draw_arm(demos, task, who)
    else:
        raise ValueError(f"the recording's task {task!r} is neither a 2-D task ({list(LAYOUTS)}) nor a UR5e task; "
                         "nothing to draw on")
    if out is None:
        out = Path(source).with_suffix(".png") if isinstance(source, (str, Path)) and Path(source).suffix == ".npz" \
            else Path("replay.png")
    return save_figure(fig, out)


def arm_positions(demos: Demonstrations, task: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``(positions [N, k], next positions [N, k], axis names)`` of a UR5e recording: the state's registry
    ``pos_dims`` on the task's translation axes (module docstring)."""
    from bdi_ppl.envs.registry import get_task, make_task

    spec = get_task(task)
    env = make_task(task)
    try:
        axes = list(env.unwrapped.translation_axes)
    finally:
        env.close()
    dims = list(spec.pos_dims[:len(axes)])
    if demos.state_dim <= max(dims):
        raise ValueError(f"demos: states have {demos.state_dim} coordinates; task {task!r} needs pos_dims {dims}")
    names = [("x", "y", "z")[a] for a in axes]
    return demos.states[:, dims], demos.next_states[:, dims], names


def _draw_arm(demos: Demonstrations, task: str, who: str):
    """x–y (and x–z) by mode, x–y by speed (m/step)."""
    from bdi_ppl.envs.render import new_figure, plot_trajectories

    p, q, names = arm_positions(demos, task)
    views = [(0, 1)] + ([(0, names.index("z"))] if "z" in names else [])
    what = {"ur5e_shaft_reach": "tcp - G0", "ur5e_table_sweep": "tool - gear 0"}.get(task, "tcp")
    fig, axes = new_figure(len(views) + 1)
    for k, (i, j) in enumerate(views + [(0, 1)]):
        proj = Demonstrations(states=p[:, [i, j]], actions=demos.actions, executed_actions=demos.executed_actions,
                              next_states=q[:, [i, j]], speeds=demos.speeds, expert_mode=demos.expert_mode,
                              episode=demos.episode, success=demos.success)
        by = "speed" if k == len(views) else "mode"
        title = f"{task}: {who}, by mode" if k == 0 else (
            f"{demos.num_episodes} episode(s), by speed" if by == "speed" else "side view, by mode")
        plot_trajectories(None, proj, color_by=by, ax=axes[k], title=title, draw_layout=False, colorbar=False)
        ax = axes[k]
        ax.set_xlabel(f"{names[i]} of {what} (m)")
        ax.set_ylabel(f"{names[j]} of {what} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        if by == "speed":
            fig.colorbar(ax.collections[-1], ax=ax, shrink=0.8, label="speed ||dp|| (m/step)")
    return fig
