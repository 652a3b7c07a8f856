"""Demonstration records: frozen, validated arrays with save/load and dataset aggregation.

A :class:`Demonstrations` holds ``N`` transitions from ``E`` episodes. The *label* of a transition is
the intended expert action ``a*`` (``actions``); what was applied to the system after disturbance
injection is ``executed_actions`` (section 2.3: the expert acts ``a* + ε``, the learner imitates
``a*``). Speeds are ``v_t = f_v(s_t, s_{t+1})`` (section 3.4.1), by default the thesis's
``||pos_{t+1} − pos_t||²`` over the position coordinates (section 3.5).

>>> import numpy as np
>>> s = np.zeros((3, 2)); a = np.ones((3, 2))
>>> d = Demonstrations.from_arrays(s, a, next_states=s + a, episode=np.zeros(3, int), success=[True])
>>> d.num_transitions, d.num_episodes, float(d.speeds[0])
(3, 1, 2.0)
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Demonstrations", "position_speed", "SpeedFn", "load_npz"]

SpeedFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

_FORMAT_VERSION = 1


def position_speed(states: np.ndarray, next_states: np.ndarray, pos_dims: Sequence[int] = (0, 1)) -> np.ndarray:
    """The thesis's speed ``f_v(s_t, s_{t+1}) = ||s^pos_{t+1} − s^pos_t||²`` (section 3.5).

    :param states: ``[N, Q]`` states ``s_t``.
    :param next_states: ``[N, Q]`` states ``s_{t+1}``.
    :param pos_dims: indices of the position coordinates within a state.
    :returns: ``[N]`` squared step lengths (units² per step).
    """
    states = np.asarray(states, dtype=np.float64)
    next_states = np.asarray(next_states, dtype=np.float64)
    if states.shape != next_states.shape or states.ndim != 2:
        raise ValueError(
            f"states and next_states must both be [N, Q]; got {states.shape} and {next_states.shape}"
        )
    idx = list(pos_dims)
    d = next_states[:, idx] - states[:, idx]
    return np.sum(d * d, axis=1)


def _as_float2d(name: str, x: Any) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array [N, dim]; got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class Demonstrations:
    """``N`` demonstrated transitions from ``E`` episodes (frozen; arrays are read-only).

    :param states: ``[N, Q]`` states ``s_t``.
    :param actions: ``[N, D]`` intended expert actions ``a*_t`` — the labels.
    :param executed_actions: ``[N, D]`` actions actually applied (``a*_t + ε_t`` under disturbance).
    :param next_states: ``[N, Q]`` states ``s_{t+1}``.
    :param speeds: ``[N]`` demonstrator speeds ``v_t = f_v(s_t, s_{t+1})``.
    :param expert_mode: ``[N]`` bool, True where the expert was in control.
    :param episode: ``[N]`` int episode id in ``[0, E)``.
    :param success: ``[E]`` bool, per-episode task success, indexed by episode id.
    :param metadata: JSON-serialisable extra information (task id, disturbance, ...).
    """

    states: np.ndarray
    actions: np.ndarray
    executed_actions: np.ndarray
    next_states: np.ndarray
    speeds: np.ndarray
    expert_mode: np.ndarray
    episode: np.ndarray
    success: np.ndarray
    metadata: dict = field(default_factory=dict)

    _ARRAYS = ("states", "actions", "executed_actions", "next_states", "speeds", "expert_mode", "episode", "success")

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        for name in ("states", "actions", "executed_actions", "next_states"):
            set_(name, _as_float2d(name, getattr(self, name)))
        set_("speeds", np.asarray(self.speeds, dtype=np.float64))
        set_("expert_mode", np.asarray(self.expert_mode))
        set_("episode", np.asarray(self.episode))
        set_("success", np.asarray(self.success))
        if not isinstance(self.metadata, dict):
            raise TypeError(f"metadata must be a dict; got {type(self.metadata).__name__}")

        n = self.states.shape[0]
        if n == 0:
            raise ValueError("states is empty: a Demonstrations record needs at least one transition")
        for name in ("actions", "executed_actions", "next_states", "speeds", "expert_mode", "episode"):
            arr = getattr(self, name)
            if arr.shape[0] != n:
                raise ValueError(f"{name} has {arr.shape[0]} rows but states has {n}")
        if self.next_states.shape[1] != self.states.shape[1]:
            raise ValueError(
                f"next_states has {self.next_states.shape[1]} columns but states has {self.states.shape[1]}"
            )
        if self.executed_actions.shape[1] != self.actions.shape[1]:
            raise ValueError(
                f"executed_actions has {self.executed_actions.shape[1]} columns but actions has "
                f"{self.actions.shape[1]}"
            )
        for name in ("speeds", "expert_mode", "episode", "success"):
            if getattr(self, name).ndim != 1:
                raise ValueError(f"{name} must be 1-D; got shape {getattr(self, name).shape}")
        for name in ("states", "actions", "executed_actions", "next_states", "speeds"):
            arr = getattr(self, name)
            if not np.all(np.isfinite(arr)):
                bad = int(np.argwhere(~np.isfinite(arr.reshape(n, -1)))[0, 0])
                raise ValueError(f"{name} contains NaN or inf (first at row {bad})")
        if np.any(self.speeds < 0):
            raise ValueError("speeds must be non-negative")
        if self.expert_mode.dtype != np.bool_:
            if not np.all(np.isin(self.expert_mode, (0, 1))):
                raise ValueError("expert_mode must be boolean (or 0/1)")
            set_("expert_mode", self.expert_mode.astype(bool))
        if not np.issubdtype(self.episode.dtype, np.integer):
            if not np.all(np.equal(np.mod(self.episode, 1), 0)):
                raise ValueError("episode must hold integer episode ids")
            set_("episode", self.episode.astype(np.int64))
        if self.success.dtype != np.bool_:
            if self.success.size and not np.all(np.isin(self.success, (0, 1))):
                raise ValueError("success must be boolean (or 0/1), one entry per episode")
            set_("success", self.success.astype(bool))
        e = self.success.shape[0]
        if self.episode.min() < 0 or self.episode.max() >= e:
            raise ValueError(
                f"episode ids must lie in [0, {e}) (len(success) = {e}); got range "
                f"[{self.episode.min()}, {self.episode.max()}]"
            )
        for name in self._ARRAYS:
            getattr(self, name).setflags(write=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        states: np.ndarray,
        actions: np.ndarray,
        *,
        next_states: np.ndarray,
        executed_actions: np.ndarray | None = None,
        speeds: np.ndarray | None = None,
        expert_mode: np.ndarray | None = None,
        episode: np.ndarray | None = None,
        success: Sequence[bool] | np.ndarray | None = None,
        speed_fn: SpeedFn = position_speed,
        metadata: dict | None = None,
    ) -> Demonstrations:
        """Build a record, filling defaults: executed = intended, speeds from ``speed_fn``, all expert
        mode, one episode that succeeded."""
        states = _as_float2d("states", states)
        actions = _as_float2d("actions", actions)
        n = states.shape[0]
        return cls(
            states=states,
            actions=actions,
            executed_actions=actions if executed_actions is None else executed_actions,
            next_states=next_states,
            speeds=speed_fn(states, next_states) if speeds is None else speeds,
            expert_mode=np.ones(n, bool) if expert_mode is None else expert_mode,
            episode=np.zeros(n, np.int64) if episode is None else episode,
            success=np.array([True]) if success is None else np.asarray(success, bool),
            metadata=dict(metadata or {}),
        )

    # ------------------------------------------------------------------ properties
    @property
    def num_transitions(self) -> int:
        return int(self.states.shape[0])

    @property
    def num_episodes(self) -> int:
        return int(self.success.shape[0])

    @property
    def state_dim(self) -> int:
        return int(self.states.shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])

    def __len__(self) -> int:
        return self.num_transitions

    # ------------------------------------------------------------------ aggregation / selection
    def concat(self, *others: Demonstrations) -> Demonstrations:
        """Dataset aggregation ``D ← D ∪ D_k`` (Algorithms 1–4). Episode ids of later records are
        offset so they stay distinct; metadata of ``self`` is kept."""
        return Demonstrations.concatenate([self, *others])

    @staticmethod
    def concatenate(records: Sequence[Demonstrations]) -> Demonstrations:
        records = list(records)
        if not records:
            raise ValueError("records is empty: nothing to concatenate")
        for i, r in enumerate(records):
            if not isinstance(r, Demonstrations):
                raise TypeError(f"records[{i}] is a {type(r).__name__}, expected Demonstrations")
            if (r.state_dim, r.action_dim) != (records[0].state_dim, records[0].action_dim):
                raise ValueError(
                    f"records[{i}] has state/action dims {(r.state_dim, r.action_dim)}, expected "
                    f"{(records[0].state_dim, records[0].action_dim)}"
                )
        offsets = np.cumsum([0] + [r.num_episodes for r in records[:-1]])
        cat = lambda name: np.concatenate([getattr(r, name) for r in records])  # noqa: E731
        return Demonstrations(
            states=cat("states"),
            actions=cat("actions"),
            executed_actions=cat("executed_actions"),
            next_states=cat("next_states"),
            speeds=cat("speeds"),
            expert_mode=cat("expert_mode"),
            episode=np.concatenate([r.episode + o for r, o in zip(records, offsets, strict=True)]),
            success=cat("success"),
            metadata=dict(records[0].metadata),
        )

    def select(self, mask: np.ndarray) -> Demonstrations:
        """The transitions where ``mask`` (bool ``[N]``) is True. Episode ids and ``success`` are
        kept as they are, so an episode's success stays attached to its id."""
        mask = np.asarray(mask)
        if mask.dtype != np.bool_ or mask.shape != (self.num_transitions,):
            raise ValueError(f"mask must be a bool array of shape ({self.num_transitions},); got "
                             f"{mask.dtype} {mask.shape}")
        if not mask.any():
            raise ValueError("mask selects no transitions")
        fields = {name: getattr(self, name)[mask] for name in self._ARRAYS if name != "success"}
        return Demonstrations(**fields, success=self.success, metadata=dict(self.metadata))

    def expert_only(self) -> Demonstrations:
        """The expert-mode transitions (what an on-policy loop trains on)."""
        return self.select(self.expert_mode.copy())

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write ``path`` (``.npz``) holding the arrays and the JSON metadata; exact round trip."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps({"format_version": _FORMAT_VERSION, "metadata": self.metadata})
        np.savez(path, **{k: getattr(self, k) for k in self._ARRAYS}, _meta=np.array(meta))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        """Read a file written by :meth:`save` (without pickle); a file of another kind raises a ``ValueError``."""
        path = Path(path)
        arrays = load_npz(path, name="path", optional=(*cls._ARRAYS, "_meta"))
        missing = [k for k in (*cls._ARRAYS, "_meta") if k not in arrays]
        if missing:
            raise ValueError(f"path {path} is not a Demonstrations file (missing {missing})")
        try:
            meta = json.loads(str(arrays.pop("_meta")))
        except json.JSONDecodeError:
            meta = None
        if not isinstance(meta, dict) or not isinstance(meta.get("metadata"), dict):
            raise ValueError(f"path {path} is not a Demonstrations file (its _meta is not the JSON save() writes)")
        if meta.get("format_version") != _FORMAT_VERSION:
            raise ValueError(f"path {path} has format_version {meta.get('format_version')}, "
                             f"expected {_FORMAT_VERSION}")
        return cls(**arrays, metadata=meta["metadata"])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Demonstrations):
            return NotImplemented
        return self.metadata == other.metadata and all(
            np.array_equal(getattr(self, k), getattr(other, k)) for k in self._ARRAYS
        )

    __hash__ = None  # type: ignore[assignment]


def load_npz(path: str | Path, *, name: str = "path", required: Sequence[str] = (),
             optional: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """The arrays ``required`` (and those of ``optional`` that are present) of the ``.npz`` archive ``path``, read
    without pickle (object arrays are refused). A path that is missing raises ``FileNotFoundError``; a file that is
    not an ``.npz`` archive (a ``.npy`` array, a pickle, text), or lacks a required array, a ``ValueError`` naming
    ``name`` (the argument the path came from, e.g. ``"--data"``).

    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "d.npz"); np.savez(p, S=np.zeros((3, 1)))
    >>> load_npz(p, required=["S"])["S"].shape
    (3, 1)
    """
    import zipfile

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{name} {path} does not exist")
    if path.is_dir() or not zipfile.is_zipfile(path):
        raise ValueError(f"{name} {path} is not an .npz array archive (np.savez writes one)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):  # pragma: no cover - a zip is always read as an archive
                raise ValueError(f"{name} {path} is not an .npz array archive")
            missing = [k for k in required if k not in z.files]
            if missing:
                raise ValueError(f"{name} {path} has no array(s) {missing} (it holds {sorted(z.files)})")
            return {k: z[k].copy() for k in (*required, *optional) if k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise ValueError(f"{name} {path} is not a readable .npz array archive ({e})") from None
    except ValueError as e:
        if "allow_pickle" in str(e) or "pickled" in str(e):
            raise ValueError(f"{name} {path} holds object (pickled) arrays; only numeric arrays are read") from None
        raise
