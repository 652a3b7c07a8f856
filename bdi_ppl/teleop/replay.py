"""``bdi-ppl replay FILE``: draw a recording (a ``.npz`` Demonstrations file or a Minari dataset) as a PNG —
the paths by mode (red: the person in control, blue: the robot; Figure 3.3's colours) beside the paths
coloured by speed, with a per-episode table on stdout."""

from __future__ import annotations

from pathlib import Path

from bdi_ppl.data import Demonstrations

__all__ = ["load_recording", "draw_recording", "episode_table"]


def load_recording(source: str | Path) -> Demonstrations:
    """A ``.npz`` written by :meth:`Demonstrations.save` (a teleop ``recording.npz``), or a Minari dataset
    (its folder, or its id under ``$MINARI_DATASETS_PATH``) written by :func:`~bdi_ppl.teleop.minari_io.to_minari`."""
    p = Path(source)
    if p.suffix == ".npz":
        return Demonstrations.load(p)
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
    from bdi_ppl.envs.render import new_figure, plot_trajectories, save_figure

    demos = source if isinstance(source, Demonstrations) else load_recording(source)
    task = demos.metadata.get("task")
    if task not in LAYOUTS:
        raise ValueError(f"the recording's task {task!r} is not a 2-D task ({list(LAYOUTS)}); nothing to draw on")
    layout = get_layout(task)
    who = demos.metadata.get("demonstrator", "?")
    fig, (a0, a1) = new_figure(2)
    plot_trajectories(layout, demos, color_by="mode", ax=a0, title=f"{task}: {who}, by mode")
    plot_trajectories(layout, demos, color_by="speed", ax=a1, title=f"{demos.num_episodes} episode(s), by speed")
    if out is None:
        out = Path(source).with_suffix(".png") if isinstance(source, (str, Path)) and Path(source).suffix == ".npz" \
            else Path("replay.png")
    return save_figure(fig, out)
