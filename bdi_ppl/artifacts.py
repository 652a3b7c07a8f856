"""What a study keeps beside the metrics so that ``paper_figures/`` can draw the thesis's figures.

:class:`ArtifactSaver` is the loops' callback. Per (method, seed) folder it writes

* disturbance loop: ``iter{k}_demos.npz`` (the demonstrations collected in iteration k) and
  ``iter{k}_injected_variance.npy`` (σ²_k at each of their states, Fig 4.6 d); ``start_prediction.npz``
  (per-component predictive mean/variance/weights of the action at the nominal start state, Fig 4.5 b);
* on-policy loop: ``iter0_demos.npz`` (the initial expert demonstrations), ``maps.npz`` (policy
  uncertainty and precision over a state grid from the initial policy, min–max normalised and
  ``*_raw``, with the demonstrated states and the precision there, Fig 3.3), ``iter{k}_episodes.npz``
  (on-policy episodes with expert/auto modes);
* both: ``test_trajectories.npz`` and ``policy_variance.npz`` (predictive variance along them, Fig 4.6 b),
  ``vector_field.npz`` (the final policy's mean action on the grid, Fig 3.4).

The state grids (``maps.npz``, ``vector_field.npz``) span the 2-D task space, so they are written only
for tasks with a 2-D layout (the registry row's ``layout``); for any other task (metaworld, the UR5e
tasks) they are skipped and ``skipped.md`` in the folder says which and why.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["ArtifactSaver", "state_grid"]


def state_grid(env: gym.Env, n: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An ``n × n`` grid over the observation box's position: ``(xs [n], ys [n], states [n*n, D])``;
    where the state has more than the position (``observe_velocity``) the rest is 0 (at rest)."""
    low, high = env.observation_space.low[:2], env.observation_space.high[:2]
    xs, ys = np.linspace(low[0], high[0], n), np.linspace(low[1], high[1], n)
    X, Y = np.meshgrid(xs, ys)
    pts = np.zeros((n * n, env.observation_space.shape[0]))
    pts[:, 0], pts[:, 1] = X.ravel(), Y.ravel()
    return xs, ys, pts


def _normalise(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, float)
    span = np.ptp(x)
    return (x - x.min()) / span if span > 0 else np.zeros_like(x)


class ArtifactSaver:
    """Loop callback writing figure data into ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | Path | None, env: gym.Env, loop: str) -> None:
        self.folder = None if folder is None else Path(folder)
        self.env, self.loop = env, loop
        from bdi_ppl.envs.registry import task_spec_of

        spec = task_spec_of(env)
        # an unregistered env with a layout (a custom 2-D Layout) keeps its grids
        self.has_layout = spec.layout if spec is not None else hasattr(env.unwrapped, "layout")
        self._skipped: list[str] = []
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)

    def _skip(self, name: str) -> None:
        """Record (once) that the 2-D grid artifact ``name`` does not apply to this task."""
        if self.folder is None or name in self._skipped:
            return
        self._skipped.append(name)
        from bdi_ppl.envs.registry import task_name_of

        lines = [f"- `{n}`: a grid over the 2-D task space; task {task_name_of(self.env)!r} has no 2-D layout"
                 for n in self._skipped]
        (self.folder / "skipped.md").write_text("# artifacts not written\n\n" + "\n".join(lines) + "\n")

    def _start_state(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=0, options={"noise": "none"})
        return np.asarray(obs, float)

    def __call__(self, event: str, payload: dict[str, Any]) -> None:
        if self.folder is None or event not in ("fit", "failed"):
            return
        k = payload["iteration"]
        if self.loop == "disturbance":  # after a fit, and after a learning failure (no policy then)
            payload["new_demos"].save(self.folder / f"iter{k}_demos.npz")
            np.save(self.folder / f"iter{k}_injected_variance.npy", payload["injected_variance"])
        if event == "failed":
            return
        policy = payload["policy"]
        if self.loop == "disturbance":
            mixture = getattr(policy, "mixture", None)  # MHGP policies: every component, not just the selected one
            if mixture is not None:
                pred = mixture(self._start_state()[None, :])
                np.savez(self.folder / "start_prediction.npz", mean=pred.mean[:, 0], var=pred.var[:, 0],
                         weights=pred.weights, iteration=k)
            else:
                mean, var = policy.predict(self._start_state()[None, :])
                np.savez(self.folder / "start_prediction.npz", mean=mean, var=var, weights=np.ones(1),
                         iteration=k)
        else:
            if k == 0:
                payload["demos"].save(self.folder / "iter0_demos.npz")
            if k == 0 and not self.has_layout:
                self._skip("maps.npz")
            elif k == 0:
                xs, ys, pts = state_grid(self.env)
                _, var = policy.predict(pts)
                demo_states = payload["demos"].states
                arrays = {"xs": xs, "ys": ys, "uncertainty": _normalise(var.mean(axis=1)),
                          "uncertainty_raw": var.mean(axis=1), "demo_states": demo_states}
                precision = getattr(payload.get("method"), "precision", None)
                if precision is not None:
                    kind = getattr(payload["method"], "precision_kind", "ucb")
                    raw = precision.precision(pts, kind=kind)
                    arrays.update(precision=_normalise(raw), precision_raw=raw,
                                  demo_precision=precision.precision(demo_states, kind=kind))
                np.savez(self.folder / "maps.npz", **arrays)
            if "episodes" in payload:
                payload["episodes"].save(self.folder / f"iter{k}_episodes.npz")

    def finish(self, result: Any) -> None:
        """Save the final policy's test trajectories, variance along them and vector field."""
        if self.folder is None:
            return
        policy = getattr(result, "policy", None)
        tests = [it.test for it in result.iterations if getattr(it, "test", None) is not None]
        if policy is None or not tests:
            return
        trajs = tests[-1].trajectories
        if trajs:
            np.savez(self.folder / "test_trajectories.npz", *trajs)
            var = [policy.predict(t)[1] for t in trajs]
            np.savez(self.folder / "policy_variance.npz", *var)
        if not self.has_layout:
            self._skip("vector_field.npz")
            return
        xs, ys, pts = state_grid(self.env, 25)
        mean, _ = policy.predict(pts)
        np.savez(self.folder / "vector_field.npz", xs=xs, ys=ys, action=mean)
