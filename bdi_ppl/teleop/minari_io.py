"""Recordings ↔ Minari datasets (Farama's offline-RL format, ``minari`` 0.5), exact both ways.

One :class:`~bdi_ppl.data.Demonstrations` episode is one Minari episode (``minari.create_dataset_from_buffers``
with one ``EpisodeBuffer`` per episode):

* ``observations`` ``[T+1, Q]`` — the states and the last next state (an episode's transitions must be
  contiguous, ``states[t+1] == next_states[t]``, as a recording's are);
* ``actions`` ``[T, D]`` — the executed actions (what reached the task: ``a* + ε``, or the robot's in auto mode);
* ``rewards`` / ``terminations`` / ``truncations`` — +1 / −1 / 0 and the end flags from the episode's termination;
* ``infos`` — Minari's convention is one entry per observation (the reset, then every step), so entry
  ``t + 1`` describes step ``t``: ``label`` (the intended action ``a*``), ``expert_mode``, ``speed`` and
  ``timestamp`` (s); entry 0 (the reset) holds NaN / False / the first step's time;
* per-episode metadata ``success`` and ``bdi_ppl_episode`` (that episode's ``teleop.episodes`` entry, JSON);
* dataset metadata ``bdi_ppl_metadata``: the record's metadata as JSON (without the per-step timestamps,
  which are in ``infos``).

Datasets live under ``$MINARI_DATASETS_PATH`` (Minari's own variable; default ``~/.minari/datasets``); pass
``datasets_path`` to put them in a run folder instead.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bdi_ppl.data import Demonstrations

__all__ = ["to_minari", "from_minari", "dataset_id_for"]

_REWARD = {"success": 1.0, "collision": -1.0, "out_of_bounds": -1.0}


def dataset_id_for(task: str, demonstrator: str) -> str:
    """``bdi_ppl/<task>-<demonstrator>-v0`` with characters Minari does not allow replaced by ``_``."""
    clean = "".join(c if c.isalnum() or c == "_" else "_" for c in f"{task}-{demonstrator}".replace("-", "_"))
    return f"bdi_ppl/{clean}-v0"


@contextmanager
def _datasets_path(path: str | Path | None) -> Iterator[None]:
    if path is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _episode_slices(demos: Demonstrations) -> list[np.ndarray]:
    out = []
    for e in range(demos.num_episodes):
        idx = np.flatnonzero(demos.episode == e)
        if idx.size == 0:
            raise ValueError(f"demos: episode {e} has no transitions; a Minari episode needs at least one step")
        if np.any(np.diff(idx) != 1) or not np.array_equal(demos.states[idx[1:]], demos.next_states[idx[:-1]]):
            raise ValueError(f"demos: episode {e} is not contiguous (states[t+1] != next_states[t]); Minari stores "
                             "observation sequences, so export whole episodes (a recording, not expert_only())")
        out.append(idx)
    if sum(len(i) for i in out) != demos.num_transitions:
        raise ValueError("demos: some transitions have episode ids outside [0, num_episodes)")
    return out


def to_minari(demos: Demonstrations, dataset_id: str, *, observation_space: gym.Space | None = None,
              action_space: gym.Space | None = None, env_id: str | None = None,
              datasets_path: str | Path | None = None) -> Path:
    """Write ``demos`` as the Minari dataset ``dataset_id`` (``namespace/name-vN``); returns its folder.

    :param observation_space: / :param action_space: the spaces (default: unbounded ``Box`` es of the
        record's dims); :param env_id: a registered Gymnasium id to store as the dataset's env spec
        (``dataset.recover_environment()``), e.g. ``"bdi_ppl/aperture-v0"``.
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be a Demonstrations; got {type(demos).__name__}")
    slices = _episode_slices(demos)
    meta = dict(demos.metadata)
    teleop = dict(meta.get("teleop", {}))
    times = np.asarray(teleop.pop("timestamps", [np.nan] * demos.num_transitions), dtype=np.float64)
    if times.shape != (demos.num_transitions,):
        raise ValueError(f"demos.metadata['teleop']['timestamps'] must have one entry per transition "
                         f"({demos.num_transitions}); got {times.shape}")
    if teleop:
        meta["teleop"] = teleop
    entries = teleop.get("episodes", [{} for _ in slices])
    buffers = []
    for e, idx in enumerate(slices):
        term = entries[e].get("termination") if e < len(entries) else None
        n = len(idx)
        terminated = np.zeros(n, bool)
        truncated = np.zeros(n, bool)
        rewards = np.zeros(n)
        if term in _REWARD:
            terminated[-1], rewards[-1] = True, _REWARD[term]
        else:
            truncated[-1] = True  # timeout, aborted or cut
        pad = lambda x, fill: np.concatenate([np.full((1, *x.shape[1:]), fill, dtype=x.dtype), x])  # noqa: E731
        infos = {"label": pad(demos.actions[idx], np.nan), "expert_mode": pad(demos.expert_mode[idx], False),
                 "speed": pad(demos.speeds[idx], np.nan), "timestamp": pad(times[idx], times[idx][0])}
        buffers.append(EpisodeBuffer(
            id=e, observations=np.concatenate([demos.states[idx], demos.next_states[idx[-1:]]]),
            actions=demos.executed_actions[idx], rewards=list(rewards), terminations=list(terminated),
            truncations=list(truncated), infos=infos))
    q, d = demos.state_dim, demos.action_dim
    obs_space = observation_space or gym.spaces.Box(-np.inf, np.inf, (q,), np.float64)
    act_space = action_space or gym.spaces.Box(-np.inf, np.inf, (d,), np.float64)
    with _datasets_path(datasets_path), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Minari warns about every optional field left empty
        ds = minari.create_dataset_from_buffers(
            dataset_id, buffers, env=gym.spec(env_id) if env_id else None, observation_space=obs_space,
            action_space=act_space, algorithm_name="bdi_ppl teleop",
            author=str(meta.get("demonstrator", "unknown")), description=meta.get("kind", "bdi_ppl demonstrations"))
        ds.storage.update_metadata({"bdi_ppl_metadata": json.dumps(meta)})
        ds.storage.update_episode_metadata(
            [{"success": bool(demos.success[e]), "bdi_ppl_episode": json.dumps(entries[e] if e < len(entries) else {})}
             for e in range(len(slices))], range(len(slices)))
        return Path(ds.storage.data_path).parent


def from_minari(dataset: str | Path, *, datasets_path: str | Path | None = None) -> Demonstrations:
    """Load a dataset written by :func:`to_minari` (a dataset id, or its folder) back as ``Demonstrations``."""
    import minari

    with _datasets_path(datasets_path):
        p = Path(dataset)
        if p.is_dir() and (p / "data").is_dir():
            ds = minari.MinariDataset(p / "data")
        else:
            ds = minari.load_dataset(str(dataset))
        raw = ds.storage.metadata.get("bdi_ppl_metadata")
        if raw is None:
            raise ValueError(f"dataset {dataset} was not written by bdi_ppl (no bdi_ppl_metadata)")
        meta = json.loads(raw)
        episodes = list(ds.iterate_episodes())
        ep_meta = list(ds.storage.get_episode_metadata([ep.id for ep in episodes]))
    cols: dict[str, list[Any]] = {k: [] for k in ("states", "actions", "executed_actions", "next_states", "speeds",
                                                   "expert_mode", "episode")}
    times: list[float] = []
    for e, ep in enumerate(episodes):
        obs, info = np.asarray(ep.observations), ep.infos
        n = len(ep.actions)
        cols["states"].append(obs[:-1])
        cols["next_states"].append(obs[1:])
        cols["executed_actions"].append(np.asarray(ep.actions))
        cols["actions"].append(np.asarray(info["label"])[1:])
        cols["speeds"].append(np.asarray(info["speed"])[1:])
        cols["expert_mode"].append(np.asarray(info["expert_mode"], bool)[1:])
        cols["episode"].append(np.full(n, e, np.int64))
        times.extend(float(t) for t in np.asarray(info["timestamp"])[1:])
    if "teleop" in meta or not np.all(np.isnan(times)):
        meta["teleop"] = {"timestamps": times, **meta.get("teleop", {})}
    return Demonstrations(**{k: np.concatenate(v) for k, v in cols.items()},
                          success=np.array([bool(m["success"]) for m in ep_meta]), metadata=meta)
