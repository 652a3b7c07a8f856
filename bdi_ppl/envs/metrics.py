"""Summary numbers of rolled-out episodes on the 2-D tasks (success, length, the speed ratio), and the registry's
``route`` hook of the chapter-4 UR5e tasks (:func:`nearer_of_two_targets`).

The *speed ratio* measures the speed–accuracy trade-off the risk-sensitive experts exhibit
(section 3.4.1): the mean step length ``||s_{t+1} − s_t||`` (cm/step, not squared) over states whose
centre is within ``margin`` cm of an aperture, divided by the mean over all other states.

>>> import numpy as np
>>> from bdi_ppl.data import Demonstrations
>>> from bdi_ppl.envs.layouts import get_layout
>>> s = np.array([[15.0, 17.0], [7.5, 10.0]]); ns = s + np.array([[0.3, 0.0], [0.0, -0.03]])
>>> d = Demonstrations.from_arrays(s, ns - s, next_states=ns)
>>> round(speed_ratio(d, get_layout("wall_wide")), 3)
0.1
"""

from __future__ import annotations

import numpy as np

from bdi_ppl.data import Demonstrations
from bdi_ppl.envs.layouts import Layout

__all__ = ["step_lengths", "speed_ratio", "episode_stats", "task_speed_ratio", "ROUTE_MARGIN", "nearer_of_two_targets"]


def step_lengths(demos: Demonstrations) -> np.ndarray:
    """``[N]`` step lengths ``||s_{t+1} − s_t||`` over the position coordinates (cm/step)."""
    return np.linalg.norm(demos.next_states[:, :2] - demos.states[:, :2], axis=1)


def speed_ratio(demos: Demonstrations, layout: Layout, margin: float = 1.0) -> float:
    """Mean speed within ``margin`` cm of an aperture / mean speed elsewhere (NaN if either set is
    empty)."""
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be a Demonstrations; got {type(demos).__name__}")
    near = layout.near_aperture(demos.states[:, :2], margin)
    v = step_lengths(demos)
    if not near.any() or near.all():
        return float("nan")
    return float(v[near].mean() / v[~near].mean())


def episode_stats(demos: Demonstrations, layout: Layout) -> dict[str, float]:
    """Success rate, mean episode length (steps), mean speeds near/away from apertures
    (cm/step) and their ratio."""
    lengths = np.bincount(demos.episode, minlength=demos.num_episodes)
    near = layout.near_aperture(demos.states[:, :2])
    v = step_lengths(demos)
    return {
        "episodes": float(demos.num_episodes),
        "success_rate": float(np.mean(demos.success)),
        "mean_length": float(lengths.mean()),
        "speed_near": float(v[near].mean()) if near.any() else float("nan"),
        "speed_open": float(v[~near].mean()) if (~near).any() else float("nan"),
        "speed_ratio": speed_ratio(demos, layout),
    }


def task_speed_ratio(demos: Demonstrations, task: str) -> float:
    """The speed ratio of any registered task with a ``near`` hook (:mod:`bdi_ppl.envs.registry`): the mean
    step length ``||s^pos_{t+1} − s^pos_t||`` over the row's ``pos_dims`` at states the hook calls near a
    clearance, divided by the mean elsewhere (NaN if either set is empty). For the 2-D tasks this is
    :func:`speed_ratio` with its 1 cm margin."""
    from bdi_ppl.envs.registry import get_task, near_clearance

    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be a Demonstrations; got {type(demos).__name__}")
    near = near_clearance(task, demos.states)
    if near is None:
        raise ValueError(f"task {task!r} has no near hook in the registry")
    dims = list(get_task(task).pos_dims)
    v = np.linalg.norm(demos.next_states[:, dims] - demos.states[:, dims], axis=1)
    if not near.any() or near.all():
        return float("nan")
    return float(v[near].mean() / v[~near].mean())


#: how near (m) an episode's last position must be to one of two targets to count as having gone there
ROUTE_MARGIN = 0.03


def nearer_of_two_targets(name: str, states: np.ndarray) -> str:
    """The registry's ``route`` hook of the chapter-4 UR5e tasks whose state is the position relative to two
    targets, ``[p − A_0, p − A_1]`` (shaft reach: the tcp and the grasp points; shaft insertion: the tip and the
    hole mouths): ``"target j"`` for the target the episode's last position is within ``ROUTE_MARGIN`` (3 cm) of,
    else ``"neither"`` (a policy that averages the two ways ends between them).

    :param name: the task's name (unused: the state layout is the same for both tasks).
    :param states: one episode's states ``[T, 6]`` (m).
    """
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 6 or len(s) == 0:
        raise ValueError(f"states must be one episode's states [T, 6] relative to two targets; got shape {s.shape}")
    d = np.linalg.norm(s[-1].reshape(2, 3), axis=1)
    j = int(np.argmin(d))
    return f"target {j}" if d[j] < ROUTE_MARGIN else "neither"
