"""Drawing (bdi_ppl/envs/render.py): functions return Figure/Axes and write PNGs."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection

from bdi_ppl.envs import TASK_NAMES, get_layout, make_task
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.render import new_figure, plot_agent, plot_layout, plot_trajectories, save_figure
from bdi_ppl.envs.rollout import collect


@pytest.mark.parametrize("name", TASK_NAMES)
def test_layout_drawing_has_every_wall(name: str) -> None:
    lay = get_layout(name)
    fig, ax = plot_layout(lay)
    rects = [p for p in ax.patches if p.get_facecolor()[:3] == pytest.approx((0.55, 0.55, 0.55))]
    assert len(rects) == len(lay.walls)
    assert ax.get_xlim() == pytest.approx((lay.bounds.xmin, lay.bounds.xmax))


def test_trajectories_by_speed_and_by_mode(tmp_path) -> None:
    env = make_task("wall_wide")
    demos = collect(env, make_expert(env, np.random.default_rng(0)), 2, np.random.default_rng(0))
    fig, (a1, a2) = new_figure(2)
    plot_trajectories(env.layout, demos, ax=a1, color_by="speed")
    lcs = [c for c in a1.collections if isinstance(c, LineCollection)]
    assert len(lcs) == 1 and len(lcs[0].get_array()) == demos.num_transitions
    plot_trajectories(env.layout, [demos.states[:10]], ax=a2, color_by="mode")
    plot_agent(a2, env.layout, demos.states[0])
    path = save_figure(fig, tmp_path / "sub" / "traj")
    assert path.suffix == ".png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="color_by"):
        plot_trajectories(env.layout, demos, color_by="colour")
    with pytest.raises(TypeError, match="layout"):
        plot_layout("wall_wide")  # type: ignore[arg-type]
